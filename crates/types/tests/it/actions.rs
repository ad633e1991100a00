//! Actions, subgoals, task types, poses, masks and the seeded generator.

use hacr_types::{LowAction, Mask, Pose, SeededRng, SubgoalKind, TaskType};

#[test]
fn every_low_action_round_trips_through_its_alfred_name() {
    for action in LowAction::ALL {
        assert_eq!(
            LowAction::from_alfred(action.alfred_name()).unwrap(),
            action
        );
    }
    assert_eq!(
        LowAction::ALL.iter().filter(|a| a.is_navigation()).count(),
        5
    );
    assert_eq!(
        LowAction::ALL.iter().filter(|a| a.is_interaction()).count(),
        7
    );
    assert!(!LowAction::Stop.is_interaction() && !LowAction::Stop.is_navigation());
}

#[test]
fn unknown_action_name_is_named_in_the_error() {
    let err = LowAction::from_alfred("MoveBack_25")
        .unwrap_err()
        .to_string();
    assert_eq!(err, "unknown low action name \"MoveBack_25\"");
}

#[test]
fn subgoal_indices_are_the_pcc_classes() {
    for (i, kind) in SubgoalKind::PREDICTED.iter().enumerate() {
        assert_eq!(kind.index(), i);
        assert_eq!(SubgoalKind::from_index(i), Some(*kind));
        assert_eq!(SubgoalKind::from_alfred(kind.alfred_name()).unwrap(), *kind);
    }
    assert_eq!(SubgoalKind::from_index(8), None);
    assert_eq!(SubgoalKind::from_alfred("NoOp").unwrap(), SubgoalKind::NoOp);
    assert!(SubgoalKind::INTERACTIONS.iter().all(|k| k.is_interaction()));
    assert!(!SubgoalKind::Goto.is_interaction());
}

#[test]
fn task_types_round_trip() {
    for t in TaskType::ALL {
        assert_eq!(TaskType::from_alfred(t.alfred_name()).unwrap(), t);
    }
    assert!(TaskType::from_alfred("pick_three_obj").is_err());
}

#[test]
fn move_ahead_follows_the_yaw_convention() {
    // 0 faces +z, 90 faces +x (alfred-facts.md section 1).
    let pose = Pose {
        gx: 0,
        gz: 0,
        rotation: 0,
        horizon: 30,
    };
    assert_eq!(pose.after(LowAction::MoveAhead), Pose { gz: 1, ..pose });
    let east = pose.after(LowAction::RotateRight);
    assert_eq!(east.rotation, 90);
    assert_eq!(east.after(LowAction::MoveAhead).gx, 1);
    assert_eq!(pose.after(LowAction::RotateLeft).rotation, 270);
    assert_eq!(pose.after(LowAction::LookDown).horizon, 45);
}

#[test]
fn alfred_mask_runs_decode_and_may_wrap_rows() {
    let mask = Mask::from_alfred_runs(&[[298, 4], [90_000 - 1, 1]]).unwrap();
    assert_eq!(mask.area(), 5);
    assert!(mask.get(0, 299) && mask.get(1, 0) && mask.get(1, 1) && mask.get(299, 299));
    assert!(!mask.get(1, 2));
}

#[test]
fn mask_run_outside_the_frame_is_an_error() {
    let err = Mask::from_alfred_runs(&[[89_999, 2]])
        .unwrap_err()
        .to_string();
    assert!(err.contains("[89999, 2]"), "{err}");
}

#[test]
fn seeded_rng_replays_and_streams_differ() {
    let draw = |seed, stream| {
        let mut rng = SeededRng::derive(seed, stream);
        (0..8).map(|_| rng.below(1000)).collect::<Vec<_>>()
    };
    assert_eq!(draw(1, 2), draw(1, 2));
    assert_ne!(draw(1, 2), draw(1, 3));
    let mut rng = SeededRng::new(9);
    let mut items: Vec<u32> = (0..50).collect();
    rng.shuffle(&mut items);
    let mut sorted = items.clone();
    sorted.sort();
    assert_eq!(sorted, (0..50).collect::<Vec<_>>());
    assert_ne!(items, sorted);
}
