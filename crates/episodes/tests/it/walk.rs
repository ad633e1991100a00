//! Walking episodes state by state, procedural and replayed, and choosing which to walk.

use hacr_episodes::expert::replay_split;
use hacr_episodes::{spread_over, EpisodeError, Silent, Source, State, WalkError};
use hacr_sim::{procedural_episode, run_expert, ReplicaError};
use hacr_types::{InteractionTarget, LowAction, ObjectClass, SubgoalKind};

use crate::{replica_source, replicas};

/// What a test needs of one visited state.
#[derive(Debug, Clone, PartialEq)]
struct Seen {
    step: usize,
    subgoal: usize,
    subgoal_kind: SubgoalKind,
    action: Option<LowAction>,
    navigating: bool,
    /// The interaction's class, and the class of the object it aims at.
    interaction: Option<(ObjectClass, Option<ObjectClass>)>,
    /// The expert's object id of the aimed object, read from the world.
    target_id: Option<String>,
    next_target: Option<ObjectClass>,
}

fn seen(state: &State<'_>) -> Seen {
    let world = state.world;
    Seen {
        step: state.step,
        subgoal: state.subgoal,
        subgoal_kind: state.subgoal_kind,
        action: state.action,
        navigating: state.navigating(),
        interaction: state
            .interaction
            .map(|i| (i.class, i.target.map(|h| world.object(h).class))),
        target_id: state
            .interaction
            .and_then(|i| i.target)
            .map(|h| world.object(h).id.clone()),
        next_target: state.next_target,
    }
}

/// Every state of episode `k` of `source`, and the count the walk returned.
fn walk_all(source: &Source, k: usize) -> (Vec<Seen>, usize) {
    let mut states = Vec::new();
    let count = source
        .walk(k, |state| {
            states.push(seen(state));
            Ok::<(), std::convert::Infallible>(())
        })
        .unwrap();
    (states, count)
}

/// Checks that each navigation state's `next_target` is the class of the next interaction's
/// target at or after it, and that there is none after the last.
fn check_next_targets(states: &[Seen]) {
    for (i, state) in states.iter().enumerate() {
        let next = states[i..]
            .iter()
            .find_map(|s| s.interaction.and_then(|(_, aimed)| aimed));
        assert_eq!(state.next_target, next, "state {i}: {state:?}");
    }
}

#[test]
fn a_procedural_walk_visits_one_state_per_expert_action_and_the_final_one() {
    let episode = procedural_episode(7, 3).expect("episode 3 of series 7 has a room");
    let mut world = episode.world.clone();
    let expert = run_expert(&mut world, &episode.task).unwrap();
    let (states, count) = walk_all(&Source::procedural(7), 3);
    let n = expert.actions.len();
    assert!(n > 0);
    assert_eq!(count, n + 1);
    assert_eq!(states.len(), n + 1);
    let steps: Vec<usize> = states.iter().map(|s| s.step).collect();
    assert_eq!(steps, (0..=n).collect::<Vec<_>>());
    for (state, (subgoal, action)) in states.iter().zip(&expert.actions) {
        assert_eq!(state.action, Some(action.kind), "{state:?}");
        assert_eq!(state.subgoal, *subgoal, "{state:?}");
        assert_eq!(
            state.subgoal_kind,
            episode.task.plan[*subgoal].kind(),
            "{state:?}"
        );
        assert_eq!(state.navigating, action.kind.is_navigation(), "{state:?}");
    }
    let last = states.last().unwrap();
    assert_eq!(last.action, None);
    assert_eq!(last.subgoal_kind, SubgoalKind::NoOp);
    assert_eq!(last.subgoal, episode.task.plan.len());
    assert_eq!(last.interaction, None);
    assert_eq!(last.next_target, None);
}

#[test]
fn procedural_interaction_states_are_the_experts_interactions_aimed_at_their_class() {
    let episode = procedural_episode(7, 3).unwrap();
    let mut world = episode.world.clone();
    let expert = run_expert(&mut world, &episode.task).unwrap();
    let (states, _) = walk_all(&Source::procedural(7), 3);
    let mut interactions = 0;
    for (state, (_, action)) in states.iter().zip(&expert.actions) {
        assert_eq!(
            state.interaction.is_some(),
            action.kind.is_interaction(),
            "{state:?} for {action:?}"
        );
        if let Some((class, aimed)) = state.interaction {
            interactions += 1;
            assert_eq!(aimed, Some(class), "{state:?}");
            let Some(InteractionTarget::ObjectId(id)) = &action.target else {
                panic!("the expert's {action:?} names no object");
            };
            assert_eq!(state.target_id.as_deref(), Some(id.as_str()), "{state:?}");
        }
    }
    assert!(interactions > 0);
    check_next_targets(&states);
    // Navigation states before the first interaction are asked for its target.
    let first = states.iter().position(|s| s.interaction.is_some()).unwrap();
    let target = states[first].interaction.unwrap().1;
    assert!(states[..first]
        .iter()
        .all(|s| s.navigating && s.next_target == target));
}

#[test]
fn a_failing_visitor_stops_the_walk_at_once() {
    let mut visits = 0;
    let result = Source::procedural(7).walk(3, |state| {
        visits += 1;
        if state.step == 2 {
            Err(format!("stopped at {}", state.step))
        } else {
            Ok(())
        }
    });
    match result {
        Err(WalkError::Visit(message)) => assert_eq!(message, "stopped at 2"),
        other => panic!("expected the visitor's error, got {other:?}"),
    }
    assert_eq!(visits, 3);
}

#[test]
fn spread_over_takes_n_of_a_pool_evenly() {
    let pool: Vec<usize> = (10..20).collect();
    assert_eq!(spread_over(&pool, 0), pool);
    assert_eq!(spread_over(&pool, 50), pool);
    assert_eq!(spread_over(&pool, 10), pool);
    assert_eq!(spread_over(&pool, 5), [10, 12, 14, 16, 18]);
    assert_eq!(spread_over(&pool, 3), [10, 13, 16]);
    assert_eq!(spread_over(&pool, 1), [10]);
    assert_eq!(spread_over(&[], 4), Vec::<usize>::new());
}

#[test]
fn a_procedural_series_spreads_from_its_start_and_refuses_all() {
    let source = Source::procedural(1);
    assert_eq!(source.spread(4).unwrap(), [0, 1, 2, 3]);
    assert!(matches!(
        source.spread(0),
        Err(EpisodeError::AllOfProcedural)
    ));
    assert_eq!(source.first(Some(5), 300), [0, 1, 2, 3, 4]);
    assert_eq!(source.first(None, 3), [0, 1, 2]);
    assert_eq!(source.count(), None);
    assert_eq!(source.key(4), "procedural-1-4");
    assert_eq!(source.describe(), "procedural episodes of series 1");
}

#[test]
fn a_replica_source_spreads_over_its_split() {
    let source = replica_source("train");
    let all = source.count().unwrap();
    assert_eq!(all, replicas().trajectories("train").unwrap().len());
    assert!(all >= 5, "{all} trajectories");
    let everything: Vec<usize> = (0..all).collect();
    assert_eq!(source.spread(0).unwrap(), everything);
    assert_eq!(source.spread(3).unwrap(), spread_over(&everything, 3));
    assert_eq!(source.spread(all + 5).unwrap(), everything);
    assert_eq!(source.first(None, 300), everything);
    assert_eq!(source.first(Some(2), 300), [0, 1]);
    assert_eq!(source.first(Some(all + 5), 300), everything);
}

#[test]
fn a_replica_walk_visits_one_state_per_low_action_and_the_final_one() {
    let source = replica_source("train");
    let trajectories = replicas().trajectories("train").unwrap().to_vec();
    for (k, t) in trajectories.iter().enumerate() {
        let (states, count) = walk_all(&source, k);
        let n = t.low_actions.len();
        assert_eq!(count, n + 1, "{}", t.key);
        let steps: Vec<usize> = states.iter().map(|s| s.step).collect();
        assert_eq!(steps, (0..=n).collect::<Vec<_>>(), "{}", t.key);
        let actions: Vec<Option<LowAction>> = states.iter().map(|s| s.action).collect();
        let recorded: Vec<Option<LowAction>> = t
            .low_actions
            .iter()
            .map(|s| Some(s.action))
            .chain([None])
            .collect();
        assert_eq!(actions, recorded, "{}", t.key);
        let last = states.last().unwrap();
        assert_eq!(last.subgoal_kind, SubgoalKind::NoOp, "{}", t.key);
        assert!(
            states.iter().any(|s| s.interaction.is_some()),
            "{}: no interaction",
            t.key
        );
        for state in &states {
            if let Some((class, Some(aimed))) = state.interaction {
                assert_eq!(aimed, class, "{}: {state:?}", t.key);
            }
            assert_eq!(
                state.interaction.is_some(),
                state.action.is_some_and(LowAction::is_interaction),
                "{}: {state:?}",
                t.key
            );
        }
    }
}

#[test]
fn an_unknown_split_is_refused_naming_the_splits_there_are() {
    let err = Source::replicas(replicas(), "valid_unseen").unwrap_err();
    match &err {
        EpisodeError::Replica(ReplicaError::UnknownSplit { split, available }) => {
            assert_eq!(split, "valid_unseen");
            assert_eq!(available, "train, valid_seen");
        }
        other => panic!("expected an unknown split, got {other:?}"),
    }
    assert!(err.to_string().contains("valid_unseen"), "{err}");
    // The same split of another source kind, and the other split of this one.
    let train = replica_source("train");
    assert!(train.other_split("test", 1).is_err());
    assert_eq!(
        train.other_split("valid_seen", 1).unwrap().split(),
        Some("valid_seen")
    );
}

#[test]
fn replica_keys_are_the_trajectory_keys() {
    let source = replica_source("train");
    let replicas = replicas();
    let trajectories = replicas.trajectories("train").unwrap();
    for (k, t) in trajectories.iter().enumerate() {
        assert_eq!(source.key(k), t.key);
    }
    let past = trajectories.len();
    assert_eq!(source.key(past), format!("train#{past}"));
    assert_eq!(source.describe(), "trajectories of train");
    assert!(source.is_alfred());
    // An episode past the split cannot be walked.
    let walked = source.walk(past, |_| Ok::<(), std::convert::Infallible>(()));
    assert!(
        matches!(
            walked,
            Err(WalkError::Episode(EpisodeError::NoEpisode { .. }))
        ),
        "{walked:?}"
    );
}

#[test]
fn the_procedural_experts_replay_as_alfred_trajectories() {
    let replicas = replicas();
    let report = replay_split(&replicas, "train", None, &Silent).unwrap();
    let trajectories = replicas.trajectories("train").unwrap();
    assert_eq!(report.total.episodes, trajectories.len());
    assert!(
        report.total.goal_satisfied_rate() > 0.8,
        "{:?}: {:?}",
        report.total,
        report.failures
    );
    assert!(report.total.interactions > 0);
    let per_type: usize = report.per_type.values().map(|t| t.episodes).sum();
    assert_eq!(per_type, trajectories.len());
    assert_eq!(report.splits, 2);
    assert!(replay_split(&replicas, "valid_unseen", None, &Silent).is_err());
    // A limit replays that many trajectories, spread over the split.
    let limited = replay_split(&replicas, "train", Some(2), &Silent).unwrap();
    assert_eq!(limited.total.episodes, 2);
}
