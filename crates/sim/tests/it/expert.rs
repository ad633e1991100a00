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
    use hacr_sim::{EnvError, SimEnvironment};
    use hacr_types::{Action, ActionFailure, Environment, EpisodeStatus, LowAction};
    let episode = procedural_episode(7, 3).unwrap();
    let mut env = SimEnvironment::new(32);
    // Nothing runs before a reset: every call says so instead of panicking.
    assert_eq!(env.goal_progress().unwrap_err(), EnvError::NotStarted);
    assert_eq!(
        env.step(&Action::plain(LowAction::MoveAhead)).unwrap_err(),
        EnvError::NotStarted
    );
    assert_eq!(env.panorama().unwrap_err(), EnvError::NotStarted);
    let first = env.reset(&hacr_sim::SimEpisode::from(&episode)).unwrap();
    assert_eq!(
        (
            first.rgb.size,
            first.rgb.pixels.len(),
            &first.failure,
            &first.instances
        ),
        (32, 32 * 32, &None, &None)
    );
    let total = env.goal_progress().unwrap().total;
    let mut world = episode.world.clone();
    let trajectory = run_expert(&mut world, &episode.task).unwrap();
    let mut last = first;
    for (_, action) in &trajectory.actions {
        let step = env.step(action).unwrap();
        assert_eq!(
            (step.observation.failure.as_ref(), step.status),
            (None, EpisodeStatus::Running)
        );
        last = step.observation;
    }
    assert_eq!(env.goal_progress().unwrap().satisfied, total);
    assert_eq!(env.oracle().unwrap(), &world);
    // The panorama's ego view is the frame the last step returned.
    assert_eq!(env.panorama().unwrap().ego, last.rgb);
    // A refused action is a typed failure in the observation, not an error, and counts.
    let refused = env
        .step(&Action::on_object(LowAction::Pickup, "Nothing|+0|+0|+0"))
        .unwrap();
    assert_eq!(
        refused.observation.failure,
        Some(ActionFailure::UnknownObject("Nothing|+0|+0|+0".into()))
    );
    let bookkeeping = env.bookkeeping().unwrap();
    assert_eq!(
        (bookkeeping.steps(), bookkeeping.failures()),
        (trajectory.actions.len() + 1, 1)
    );
    // Stop ends the episode without being a failure; a later step is refused.
    let stopped = env.step(&Action::plain(LowAction::Stop)).unwrap();
    assert_eq!(
        (stopped.observation.failure, stopped.status),
        (None, EpisodeStatus::Stopped)
    );
    assert_eq!(
        env.bookkeeping().unwrap().steps(),
        trajectory.actions.len() + 1
    );
    assert_eq!(
        env.step(&Action::plain(LowAction::MoveAhead)).unwrap_err(),
        EnvError::EpisodeOver(EpisodeStatus::Stopped)
    );
}

#[test]
fn the_budget_ends_an_episode_at_its_last_step_or_failure() {
    use hacr_sim::{SimEnvironment, SimEpisode};
    use hacr_types::{Action, Budget, Environment, EpisodeStatus, LowAction};
    let episode = SimEpisode::from(&procedural_episode(7, 3).unwrap());
    let budget = Budget {
        max_steps: 5,
        max_failures: 3,
    };
    let mut env = SimEnvironment::new(16).with_budget(budget);
    env.reset(&episode).unwrap();
    // Turning never fails: the fifth step spends the step budget.
    let statuses: Vec<EpisodeStatus> = (0..5)
        .map(|_| {
            env.step(&Action::plain(LowAction::RotateLeft))
                .unwrap()
                .status
        })
        .collect();
    assert_eq!(statuses[..4], [EpisodeStatus::Running; 4]);
    assert_eq!(statuses[4], EpisodeStatus::OutOfSteps);
    // Looking up past the limit fails: the third failure ends the episode.
    let mut env = SimEnvironment::new(16).with_budget(Budget {
        max_steps: 100,
        max_failures: 3,
    });
    env.reset(&episode).unwrap();
    let mut statuses = Vec::new();
    for _ in 0..20 {
        let step = env.step(&Action::plain(LowAction::LookUp)).unwrap();
        statuses.push((step.observation.failure.is_some(), step.status));
        if step.status.is_over() {
            break;
        }
    }
    let failures = statuses.iter().filter(|(failed, _)| *failed).count();
    assert_eq!(failures, 3, "{statuses:?}");
    assert_eq!(statuses.last().unwrap().1, EpisodeStatus::TooManyFailures);
}

#[test]
fn an_environment_asked_for_instances_gives_those_of_its_frame() {
    use hacr_sim::{render, SimEnvironment, SimEpisode};
    use hacr_types::Environment;
    let episode = SimEpisode::from(&procedural_episode(7, 3).unwrap());
    let mut env = SimEnvironment::new(40).with_instances();
    let first = env.reset(&episode).unwrap();
    let instances = first.instances.expect("asked for instances");
    let world = &episode.world;
    let frame = render(world, world.agent.pose, 40, &world.palette());
    assert_eq!(instances.ids, frame.instance);
    for (&id, &class) in &instances.classes {
        let h = hacr_sim::ObjectHandle::from_instance_id(id).unwrap();
        assert_eq!(world.object(h).class, class);
    }
    assert!(!instances.classes.is_empty());
}

#[test]
fn a_procedural_episode_carries_its_language_and_expert() {
    use hacr_sim::SimEpisode;
    let episode = SimEpisode::procedural(7, 3, 2).unwrap();
    let procedural = procedural_episode(7, 3).unwrap();
    let mut world = procedural.world.clone();
    let trajectory = run_expert(&mut world, &procedural.task).unwrap();
    assert_eq!(episode.task_id, "trial_P000007_000003");
    assert_eq!(episode.annotations.len(), 2);
    let expert = episode.expert.unwrap();
    assert_eq!(expert.path_length(), trajectory.actions.len());
    assert_eq!(expert.subgoals.len(), procedural.task.plan.len());
    // One instruction per subgoal of the plan.
    for a in &episode.annotations {
        assert_eq!(a.instructions.len(), expert.subgoals.len());
        assert!(!a.goal.is_empty());
    }
}
