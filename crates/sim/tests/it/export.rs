//! Procedural episodes exported as traj_data.json read back through hacr-alfred like ALFRED's.

use hacr_alfred::{pcc_examples, AlfredRoot, LoadOptions, SplitData};
use hacr_sim::{
    export_episode, procedural_episode, run_expert, write_episodes, ExpertTrajectory,
    ExportedEpisode, ProceduralEpisode,
};

/// Episode `index` of series `seed` with the expert's trajectory, or `None` if the expert fails.
fn solved(
    seed: u64,
    index: usize,
) -> Option<(ProceduralEpisode, ExpertTrajectory, hacr_sim::World)> {
    let episode = procedural_episode(seed, index).unwrap();
    let mut world = episode.world.clone();
    let t = run_expert(&mut world, &episode.task).ok()?;
    Some((episode, t, world))
}

/// Writes `exported` as an ALFRED root and loads `splits` of it strictly.
fn written(exported: &[ExportedEpisode], splits: &[&str]) -> (tempfile::TempDir, Vec<SplitData>) {
    let dir = tempfile::tempdir().unwrap();
    write_episodes(dir.path(), exported).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    let loaded = splits
        .iter()
        .map(|s| root.load_split(s, LoadOptions { strict: true }).unwrap())
        .collect();
    (dir, loaded)
}

#[test]
fn exported_episodes_load_strictly_and_match_the_expert() {
    let mut exported = Vec::new();
    let mut lengths = Vec::new();
    for index in 0..20 {
        let (episode, t, _) = solved(3, index).unwrap();
        lengths.push((episode.task.plan.len(), t.actions.len()));
        exported.push(export_episode(&episode, &t, 3, index, 2));
    }
    let (episode, t, _) = solved(3, 4).unwrap();
    assert_eq!(
        exported[4],
        export_episode(&episode, &t, 3, 4, 2),
        "export is deterministic"
    );
    let (_dir, mut loaded) = written(&exported, &["train", "valid_seen"]);
    let (valid, train) = (loaded.pop().unwrap(), loaded.pop().unwrap());
    assert!(train.problems.is_empty() && valid.problems.is_empty());
    assert_eq!(train.trajectories.len() + valid.trajectories.len(), 20);
    assert_eq!(
        valid.trajectories.len(),
        2,
        "indices 9 and 19 go to valid_seen"
    );
    for t in train.trajectories.iter().chain(&valid.trajectories) {
        let index: usize = t.task_id.rsplit('_').next().unwrap().parse().unwrap();
        let (plan, actions) = lengths[index];
        // The plan plus the final NoOp, and every expert action.
        assert_eq!(t.subgoals.len(), plan + 1, "{}", t.task_id);
        assert_eq!(t.low_actions.len(), actions, "{}", t.task_id);
        assert_eq!(t.annotations.len(), 2);
        // Interactions carry a box and a point inside it.
        for step in t.low_actions.iter().filter(|s| s.action.is_interaction()) {
            let (b, p) = (step.bbox.unwrap(), step.point.unwrap());
            assert!(
                b[0] <= p[0] && p[0] <= b[2] && b[1] <= p[1] && p[1] <= b[3],
                "{b:?} {p:?}"
            );
        }
    }
    assert!(!pcc_examples(&train.trajectories).is_empty());
}

#[test]
fn the_camera_check_finds_exported_pickups_where_they_were_rendered() {
    // The expert's rare failures (a target no pose shows) are simply not exported.
    let exported: Vec<_> = (0..14)
        .filter_map(|index| {
            let (episode, t, _) = solved(5, index)?;
            Some(export_episode(&episode, &t, 5, index, 1))
        })
        .collect();
    let (_dir, loaded) = written(&exported, &["train"]);
    let train = &loaded[0];
    let check = hacr_sim::camera_check(&train.trajectories);
    assert!(check.count >= 10, "{} pickups", check.count);
    // Recorded points are centroids of the rendered pixels; projections are box centres.
    assert!(check.median_px < 6.0, "median {} px", check.median_px);
    assert!(check.p90_px >= check.median_px);
}

#[test]
fn replica_worlds_rebuild_the_exported_rooms_from_the_files_alone() {
    let (episode, t, world) = solved(11, 0).unwrap();
    let (_dir, loaded) = written(&[export_episode(&episode, &t, 11, 0, 1)], &["train"]);
    let train = &loaded[0];
    let traj = &train.trajectories[0];
    let plans = hacr_sim::floor_plans(&train.trajectories);
    let plan = &plans[&traj.scene.scene_num];
    let replica = hacr_sim::replica_world(plan, traj);
    replica.check_invariants().unwrap();
    // The start pose, and every cell the expert walked, are free.
    assert_eq!(replica.agent.pose, episode.world.agent.pose);
    let mut pose = episode.world.agent.pose;
    for (_, a) in &t.actions {
        if a.kind.is_navigation() {
            pose = pose.after(a.kind);
            assert!(replica.grid.is_free(pose.gx, pose.gz));
        }
    }
    // Every receptacle the plan acted on is a fixed object; every movable is back, by class.
    for (_, a) in &t.actions {
        if let Some(hacr_types::InteractionTarget::ObjectId(id)) = &a.target {
            // The final world lists every object ever made, sliced-away ones included.
            let class = world.objects.iter().find(|o| &o.id == id).unwrap().class;
            if !class.props().pickupable && !id.contains("Sliced") {
                assert!(plan.fixed.contains_key(id), "{id} missing");
            }
        }
    }
    let movables = |w: &hacr_sim::World| {
        let mut c: Vec<&str> = w
            .handles()
            .filter(|&h| w.object(h).class.props().pickupable)
            .map(|h| w.object(h).class.name())
            .collect();
        c.sort();
        c
    };
    assert_eq!(movables(&replica), movables(&episode.world));
}
