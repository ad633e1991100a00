//! Random actions on many seeds: no panic, and the world's invariants hold after every step.

use hacr_sim::{render_instances, World};
use hacr_types::{
    Action, ActionFailure, InteractionTarget, LowAction, Mask, SeededRng, FRAME_SIZE,
};

use crate::fixtures::kitchen;

/// How a random action was aimed, and so what its outcome may be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Aim {
    /// A navigation action or an interaction by objectId.
    Plain,
    /// A mask of exactly the pixels an object shows in the frame.
    VisibleMask,
    /// The empty mask of an object that shows no pixel.
    HiddenMask,
}

fn random_action(world: &World, rng: &mut SeededRng) -> (Action, Aim) {
    // Every action but Stop, which the simulator refuses.
    let kinds = &LowAction::ALL[..12];
    let kind = kinds[rng.below(kinds.len())];
    if kind.is_navigation() {
        return (Action::plain(kind), Aim::Plain);
    }
    // Mostly existing objects (slices included) by id, sometimes a gone or unknown id, and one
    // time in ten the mask of what an object shows.
    let i = rng.below(world.objects.len());
    match rng.below(20) {
        0 => (
            Action::on_object(kind, "Ghost|+00.00|+00.00|+00.00"),
            Aim::Plain,
        ),
        1..=2 => {
            let h = world
                .handles()
                .nth(rng.below(world.handles().count()))
                .unwrap();
            let frame = render_instances(world, world.agent.pose, FRAME_SIZE);
            let mut mask = Mask::empty(FRAME_SIZE);
            for (p, &id) in frame.instance.iter().enumerate() {
                if id == h.instance_id() {
                    mask.set(p / FRAME_SIZE, p % FRAME_SIZE, true);
                }
            }
            let aim = if mask.area() > 0 {
                Aim::VisibleMask
            } else {
                Aim::HiddenMask
            };
            let action = Action {
                kind,
                target: Some(InteractionTarget::Mask(mask)),
            };
            (action, aim)
        }
        _ => (
            Action::on_object(kind, world.objects[i].id.clone()),
            Aim::Plain,
        ),
    }
}

#[test]
fn random_actions_keep_the_world_consistent() {
    let mut successes = 0;
    let mut masked = [0usize; 2];
    for seed in 0..200u64 {
        let (mut world, _) = kitchen();
        let mut rng = SeededRng::new(seed);
        for _ in 0..500 {
            let (action, aim) = random_action(&world, &mut rng);
            let before = world.clone();
            let outcome = world.step(&action);
            match &outcome {
                Ok(()) => successes += 1,
                Err(failure) => assert_eq!(
                    world, before,
                    "failed {:?} ({failure}) changed the world",
                    action.kind
                ),
            }
            match aim {
                Aim::Plain => {}
                // An object's own pixels select it (unless it is in hand or not interactable,
                // when nothing else can be selected either).
                Aim::VisibleMask => {
                    masked[0] += 1;
                    if let Err(ActionFailure::NotVisible(id)) = &outcome {
                        let selected = before.find(id).unwrap();
                        let frame = render_instances(&before, before.agent.pose, FRAME_SIZE);
                        assert!(frame.instance.contains(&selected.instance_id()));
                    }
                }
                // A mask of nothing selects nothing.
                Aim::HiddenMask => {
                    masked[1] += 1;
                    assert_eq!(
                        outcome,
                        Err(ActionFailure::MaskSelectsNothing),
                        "{:?}",
                        action.kind
                    );
                }
            }
            if let Err(broken) = world.check_invariants() {
                panic!("seed {seed}, after {:?}: {broken}", action.kind);
            }
        }
    }
    // The walk must exercise the rules, not only fail, and aim by mask at objects in view and
    // out of it.
    assert!(successes > 20_000, "{successes} successful actions");
    assert!(
        masked[0] > 500 && masked[1] > 500,
        "masks aimed: {masked:?}"
    );
}

#[test]
fn the_same_seed_and_actions_replay_exactly() {
    let run = |seed: u64| {
        let (mut world, _) = kitchen();
        let mut rng = SeededRng::new(seed);
        let mut outcomes = Vec::new();
        for _ in 0..300 {
            let (action, _) = random_action(&world, &mut rng);
            outcomes.push(world.step(&action).err());
        }
        (world, outcomes)
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9).1, run(10).1);
}

#[test]
fn replays_give_identical_frames_and_metrics() {
    use hacr_sim::{goal_progress, render, RoomType};
    use hacr_types::{fnv1a_64, PddlParams, TaskType};
    let run = |seed: u64| {
        let mut world = hacr_sim::generate_room(RoomType::Kitchen, seed).world;
        let mut rng = SeededRng::new(seed);
        let mut hashes = Vec::new();
        for _ in 0..150 {
            let (action, _) = random_action(&world, &mut rng);
            let _ = world.step(&action);
            let frame = render(&world, world.agent.pose, 48, &world.palette());
            let mut bytes = Vec::new();
            for (rgb, (d, id)) in frame
                .rgb
                .iter()
                .zip(frame.depth.iter().zip(&frame.instance))
            {
                bytes.extend_from_slice(rgb);
                bytes.extend_from_slice(&d.to_bits().to_le_bytes());
                bytes.extend_from_slice(&id.to_le_bytes());
            }
            hashes.push(fnv1a_64(&bytes));
        }
        let params = PddlParams {
            object_target: Some("Mug".into()),
            parent_target: Some("CounterTop".into()),
            ..PddlParams::default()
        };
        let progress = goal_progress(&world, TaskType::PickAndPlaceSimple, &params);
        (hashes, progress)
    };
    let (a, b) = (run(4), run(4));
    assert_eq!(a, b);
    assert_ne!(a.0, run(5).0);
}
