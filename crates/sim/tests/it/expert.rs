//! The expert planner on procedural episodes: it solves every task type, its trajectories replay,
//! and unreachable targets are reported, not panicked on.

use hacr_sim::{goal_progress, procedural_episode, run_expert, ExpertError, Subgoal, Target, Task};
use hacr_types::{PddlParams, TaskType};

use crate::fixtures::{add, add_on, room};

#[test]
fn the_expert_solves_every_task_type_and_its_actions_replay() {
    let mut sliced = 0;
    for index in 0..140 {
        let episode = procedural_episode(7, index).expect("a room hosts the task");
        assert_eq!(
            Some(&episode),
            procedural_episode(7, index).as_ref(),
            "episodes are seeded"
        );
        assert_eq!(episode.task.task_type, TaskType::ALL[index % 7]);
        sliced += usize::from(episode.task.params.object_sliced);
        let mut world = episode.world.clone();
        let trajectory = run_expert(&mut world, &episode.task).unwrap();
        assert!(
            trajectory.success,
            "episode {index}: {}/{}",
            trajectory.satisfied, trajectory.total
        );
        // Replaying the recorded actions from the start reaches the same final state.
        let mut replay = episode.world.clone();
        for (_, action) in &trajectory.actions {
            replay.step(action).unwrap();
        }
        assert_eq!(replay, world);
        // Subgoal indices are non-decreasing and every subgoal but a trailing Goto owns actions.
        let indices: Vec<usize> = trajectory.actions.iter().map(|(i, _)| *i).collect();
        assert!(indices.windows(2).all(|w| w[0] <= w[1]));
        for (k, sg) in episode.task.plan.iter().enumerate() {
            if !matches!(sg, Subgoal::Goto(_)) {
                assert!(
                    indices.contains(&k),
                    "episode {index}: subgoal {k} {sg:?} has no action"
                );
            }
        }
    }
    assert!(sliced >= 5, "{sliced} sliced episodes in 140");
}

#[test]
fn an_unreachable_target_is_an_error_with_the_subgoal() {
    let mut world = room();
    let table = add(&mut world, "SideTable", [0.75, 0.4, 0.75], [0.1, 0.4, 0.1]);
    let apple = add_on(&mut world, "Apple", table, 0.0);
    // Wall the agent into its cell, facing away.
    for (x, z) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
        world
            .grid
            .set(x, z, hacr_sim::Cell::Obstacle { height: 2.5 });
    }
    world.agent.pose.rotation = 180;
    let task = Task {
        task_type: TaskType::PickAndPlaceSimple,
        params: PddlParams {
            object_target: Some("Apple".into()),
            parent_target: Some("SideTable".into()),
            ..PddlParams::default()
        },
        plan: vec![
            Subgoal::Goto(Target::Object(apple)),
            Subgoal::Pickup(Target::Object(apple)),
        ],
    };
    match run_expert(&mut world, &task) {
        Err(ExpertError::Unreachable { subgoal: 0, .. }) => {}
        other => panic!("expected an unreachable error, got {other:?}"),
    }
    let _ = goal_progress;
}

#[test]
fn the_environment_shows_frames_and_reports_failures_and_progress() {
    use hacr_sim::SimEnvironment;
    use hacr_types::{Action, Environment, LowAction};
    let episode = procedural_episode(7, 3).unwrap();
    let mut env = SimEnvironment::new(32);
    let first = env.reset(&hacr_sim::SimEpisode::from(&episode)).unwrap();
    assert_eq!(
        (first.rgb.size, first.rgb.pixels.len(), first.failure),
        (32, 32 * 32, None)
    );
    let (_, total) = env.goal_progress();
    let mut world = episode.world.clone();
    let trajectory = run_expert(&mut world, &episode.task).unwrap();
    for (_, action) in &trajectory.actions {
        assert_eq!(env.step(action).failure, None);
    }
    assert_eq!(env.goal_progress(), (total, total));
    assert_eq!(env.oracle(), &world);
    // A refused action is reported, not an error.
    let refused = env.step(&Action::on_object(LowAction::Pickup, "Nothing|+0|+0|+0"));
    assert!(refused.failure.unwrap().contains("no object"));
    assert_eq!(env.panorama().len(), 5);
}
