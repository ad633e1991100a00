//! Replica scenes rebuilt from trajectory files, and the recorded experts replayed in them.

use hacr_alfred::{AlfredRoot, LoadOptions, Trajectory};
use hacr_sim::ObjectHandle;
use hacr_sim::{
    export_episode, floor_plans, procedural_episode, replay, run_expert, write_episodes,
    ExportedEpisode, ProceduralEpisode, RoomType, Subgoal, Target, Task,
};
use hacr_types::{PddlParams, TaskType};

use crate::fixtures::kitchen;

/// A pick-and-place task in the hand-built kitchen: `object` into `receptacle`.
pub fn place_task(world: &hacr_sim::World, object: ObjectHandle, receptacle: ObjectHandle) -> Task {
    let name = |h: ObjectHandle| world.object(h).class.name().to_string();
    Task {
        task_type: TaskType::PickAndPlaceSimple,
        params: PddlParams {
            object_target: Some(name(object)),
            parent_target: Some(name(receptacle)),
            ..PddlParams::default()
        },
        plan: vec![
            Subgoal::Goto(Target::Object(object)),
            Subgoal::Pickup(Target::Object(object)),
            Subgoal::Goto(Target::Object(receptacle)),
            Subgoal::Put(Target::Object(receptacle)),
        ],
    }
}

/// The expert's episode of `task` in the hand-built kitchen, exported as episode `index` of
/// floor plan 7 (every episode of this fixture shares it).
pub fn kitchen_episode(index: usize, task: impl Fn(&hacr_sim::World) -> Task) -> ExportedEpisode {
    let (world, _) = kitchen();
    let task = task(&world);
    let episode = ProceduralEpisode {
        room: RoomType::Kitchen,
        room_seed: 0,
        world: world.clone(),
        task,
    };
    let mut played = world;
    let t = run_expert(&mut played, &episode.task).unwrap();
    assert!(t.success, "the fixture's expert solves its task");
    let mut exported = export_episode(&episode, &t, 0, index, 1);
    exported.json["scene"]["scene_num"] = 7.into();
    exported.json["scene"]["floor_plan"] = "FloorPlan7".into();
    exported
}

/// Loads the train split of an ALFRED root holding `episodes`.
pub fn load(episodes: &[ExportedEpisode]) -> (tempfile::TempDir, Vec<Trajectory>) {
    let dir = tempfile::tempdir().unwrap();
    write_episodes(dir.path(), episodes).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    let train = root
        .load_split("train", LoadOptions { strict: true })
        .unwrap();
    (dir, train.trajectories)
}

#[test]
fn a_hand_built_floor_plan_is_rebuilt_and_its_experts_replay() {
    let (_, k) = kitchen();
    let apple_to_basin = kitchen_episode(0, |w| place_task(w, k.apple, k.basin));
    let mug_to_fridge = kitchen_episode(1, |w| place_task(w, k.mug, k.fridge));
    // The third episode's file says the expert picked up an egg where the apple is: the kitchen
    // has no egg, so its replay must fail at that step.
    let mut egg = kitchen_episode(2, |w| place_task(w, k.apple, k.basin));
    let low = egg.json["plan"]["low_actions"].as_array_mut().unwrap();
    let pickup = low
        .iter()
        .position(|a| a["api_action"]["action"] == "PickupObject")
        .unwrap();
    let id = low[pickup]["api_action"]["objectId"].as_str().unwrap();
    let egg_id = id.replacen("Apple", "Egg", 1);
    low[pickup]["api_action"]["objectId"] = egg_id.into();

    let (_dir, trajectories) = load(&[apple_to_basin, mug_to_fridge, egg]);
    assert_eq!(trajectories.len(), 3);
    let plans = floor_plans(&trajectories);
    assert_eq!(plans.len(), 1, "the three episodes share one floor plan");
    let plan = &plans[&7];
    let (world, _) = kitchen();
    // Every fixed object a plan acted on is rebuilt at its id's position, with a box whose
    // sightings come from the recorded bboxes; the start cell is free.
    for class in ["SinkBasin", "Fridge"] {
        let (id, b) = plan
            .fixed
            .iter()
            .find(|(id, _)| id.starts_with(class))
            .unwrap_or_else(|| panic!("{class} was not rebuilt"));
        let original = world.objects.iter().find(|o| &o.id == id).unwrap();
        assert_eq!(
            b.id_position,
            original.position.map(|v| (v * 100.0).round() / 100.0)
        );
        assert!(b.sightings > 0, "{id} has no sighting");
    }
    assert!(plan
        .free
        .contains(&(world.agent.pose.gx, world.agent.pose.gz)));

    let by_index = |i: usize| {
        trajectories
            .iter()
            .find(|t| t.task_id.ends_with(&format!("_{i:06}")))
            .unwrap()
    };
    for t in [by_index(0), by_index(1)] {
        let (r, end) = replay(plan, t);
        assert!(r.failures.is_empty(), "{}: {:?}", t.key, r.failures);
        assert_eq!(r.hits, r.interactions);
        assert!(r.goal_satisfied(), "{}", t.key);
        end.check_invariants().unwrap();
    }
    let (r, _) = replay(plan, by_index(2));
    assert_eq!(r.failures[0].step, pickup);
    assert_eq!(r.failures[0].reason, "no Egg in view");
    assert!(!r.goal_satisfied());
    // The put that follows finds the basin but has nothing to put.
    assert!(r.failures.iter().any(|f| f.reason == "the hand is empty"));
}

/// The replica knows a procedural room only through its files, as it knows ALFRED's: the floors
/// are the expert's cells, the furniture boxes come from bboxes. These bounds (75% of goals, 85%
/// of interactions; 11 of 13 and 83 of 95 when written) guard the reconstruction against getting
/// worse; they are below the ALFRED replay's own figures because a single episode per room
/// shows little of it.
#[test]
fn exported_procedural_experts_replay_in_scenes_rebuilt_from_their_files() {
    let mut exported = Vec::new();
    for index in 0..14 {
        let episode = procedural_episode(21, index).unwrap();
        let mut world = episode.world.clone();
        let Ok(t) = run_expert(&mut world, &episode.task) else {
            continue;
        };
        if t.success {
            exported.push(export_episode(&episode, &t, 21, index, 1));
        }
    }
    let (_dir, trajectories) = load(&exported);
    assert!(trajectories.len() >= 10);
    let plans = floor_plans(&trajectories);
    let (mut satisfied, mut hits, mut interactions) = (0, 0, 0);
    let mut failures = Vec::new();
    for t in &trajectories {
        let (r, _) = replay(&plans[&t.scene.scene_num], t);
        if !r.goal_satisfied() {
            failures.push((t.key.clone(), r.failures.clone()));
        }
        satisfied += usize::from(r.goal_satisfied());
        hits += r.hits;
        interactions += r.interactions;
    }
    let n = trajectories.len();
    assert!(
        satisfied * 4 >= n * 3,
        "{satisfied} of {n} replays meet their goals: {failures:#?}"
    );
    assert!(
        hits * 100 >= interactions * 85,
        "{hits} of {interactions} interactions found their target"
    );
}

#[test]
fn replica_episodes_run_through_the_environment_by_split_and_task_id() {
    use hacr_sim::{ReplicaError, Replicas, SimEnvironment};
    use hacr_types::{Action, ActionFailure, Environment, LowAction};
    let (_, k) = kitchen();
    let episode = kitchen_episode(0, |w| place_task(w, k.apple, k.basin));
    let (_dir, trajectories) = load(&[episode]);
    let task_id = trajectories[0].task_id.clone();
    let goal = trajectories[0].annotations[0].text.goal.clone();
    let trajectories_low_actions = trajectories[0].low_actions.len();
    let replicas = Replicas::new([("train".to_string(), trajectories)]);
    let e = replicas.episode("train", &task_id).unwrap();
    assert_eq!(e.annotations.len(), 1);
    assert_eq!(e.annotations[0].goal, goal);
    assert_eq!(e.task_id, task_id);
    let expert = e.expert.as_ref().unwrap();
    assert_eq!(expert.path_length(), trajectories_low_actions);
    let mut env = SimEnvironment::new(32);
    let first = env.reset(&e).unwrap();
    assert_eq!((first.rgb.size, first.failure), (32, None));
    let progress = env.goal_progress().unwrap();
    assert!(progress.total > 0 && progress.satisfied < progress.total);
    // A refused action comes back as a typed failure in the observation.
    let mut refused = None;
    for _ in 0..8 {
        refused = env
            .step(&Action::plain(LowAction::MoveAhead))
            .unwrap()
            .observation
            .failure;
        if refused.is_some() {
            break;
        }
    }
    assert_eq!(refused, Some(ActionFailure::Blocked));
    assert_eq!(
        replicas.episode("valid_seen", &task_id).unwrap_err(),
        ReplicaError::UnknownSplit {
            split: "valid_seen".into(),
            available: "train".into()
        }
    );
    let missing = replicas.episode("train", "trial_nope").unwrap_err();
    assert_eq!(
        missing.to_string(),
        "split train has no trajectory trial_nope"
    );
}

#[test]
fn replica_movables_take_their_quarter_turns_and_shrink_where_they_would_overlap() {
    use hacr_sim::{movable_half_size, replica_world};
    let (world, k) = kitchen();
    let mut episode = kitchen_episode(0, |w| place_task(w, k.apple, k.basin));
    // Three more movables on the counter: a knife turned a quarter, and two tomatoes 5 cm apart,
    // closer than the class table's boxes allow.
    let top = world.object(k.counter).position[1] + world.object(k.counter).half_size[1];
    let pose = |name: &str, x: f64, yaw: f64| {
        serde_json::json!({
            "objectName": name,
            "position": {"x": x, "y": top + 0.04, "z": 0.45},
            "rotation": {"x": 0.0, "y": yaw, "z": 0.0},
        })
    };
    let poses = episode.json["scene"]["object_poses"]
        .as_array_mut()
        .unwrap();
    poses.push(pose("ButterKnife_00000001", -0.3, 90.0));
    poses.push(pose("Tomato_00000002", 0.25, 0.0));
    poses.push(pose("Tomato_00000003", 0.30, 0.0));
    let (_dir, trajectories) = load(&[episode]);
    let plans = floor_plans(&trajectories);
    let built = replica_world(&plans[&7], &trajectories[0]);
    let find = |prefix: &str| {
        built
            .handles()
            .find(|&h| built.object(h).id.starts_with(prefix))
            .map(|h| built.object(h).clone())
            .unwrap_or_else(|| panic!("no {prefix}"))
    };
    let table = movable_half_size("ButterKnife");
    let knife = find("ButterKnife|-00.30");
    assert_eq!(knife.half_size, [table[2], table[1], table[0]]);
    let (a, b) = (find("Tomato|+00.25"), find("Tomato|+00.30"));
    // They keep their recorded centres and now just touch along x.
    assert_eq!((a.position[0], b.position[0]), (0.25, 0.30));
    let reach = a.half_size[0] + b.half_size[0];
    assert!((reach - 0.05).abs() < 1e-9, "half widths add to {reach}");
    assert!(a.half_size[0] < movable_half_size("Tomato")[0]);
    assert_eq!(a.half_size[2], movable_half_size("Tomato")[2]);
}

#[test]
fn a_replay_visitor_sees_every_state_once_in_order_and_can_stop_it() {
    use hacr_sim::{replay_with, ReplayStep};
    use std::ops::ControlFlow;
    let (_, k) = kitchen();
    let episode = kitchen_episode(0, |w| place_task(w, k.apple, k.basin));
    let (_dir, trajectories) = load(&[episode]);
    let t = &trajectories[0];
    let plans = floor_plans(&trajectories);
    let plan = &plans[&t.scene.scene_num];
    let n = t.low_actions.len();
    let mut seen = Vec::new();
    let mut poses = Vec::new();
    let (observed, last) = replay_with(plan, t, n, |world, step| {
        seen.push(step);
        poses.push(world.agent.pose);
        ControlFlow::Continue(())
    });
    let index = |s: &ReplayStep| match *s {
        ReplayStep::Navigate { step, .. }
        | ReplayStep::Interact { step, .. }
        | ReplayStep::Unaimable { step, .. } => step,
        ReplayStep::End { steps } => steps,
    };
    assert_eq!(
        seen.iter().map(index).collect::<Vec<_>>(),
        (0..=n).collect::<Vec<_>>()
    );
    assert_eq!(seen[n], ReplayStep::End { steps: n });
    // Every recorded interaction is aimed at an object of its class.
    for (s, recorded) in seen.iter().zip(&t.low_actions) {
        match *s {
            ReplayStep::Navigate { action, .. } => assert!(action.is_navigation()),
            ReplayStep::Interact { action, aimed, .. } => {
                assert_eq!(action, recorded.action);
                assert!(aimed.is_some(), "{action:?} aimed at nothing");
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(poses[n], last.agent.pose);
    // The same replay without a visitor ends in the same state with the same outcome.
    let (plain, world) = replay(plan, t);
    assert_eq!(observed, plain);
    assert_eq!(world, last);
    // A navigation step moves or turns the agent between two visits.
    let first_nav = t
        .low_actions
        .iter()
        .position(|s| s.action.is_navigation())
        .unwrap();
    assert_ne!(poses[first_nav], poses[first_nav + 1]);
    // A visitor that breaks off ends the replay there, without judging the goal.
    let mut visits = 0;
    let (cut, _) = replay_with(plan, t, n, |_, _| {
        visits += 1;
        if visits == 3 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    assert_eq!((visits, cut.goal), (3, None));
}
