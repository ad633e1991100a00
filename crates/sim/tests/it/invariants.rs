//! Random actions on many seeds: no panic, and the world's invariants hold after every step.

use hacr_sim::World;
use hacr_types::{Action, LowAction, SeededRng};

use crate::fixtures::kitchen;

fn random_action(world: &World, rng: &mut SeededRng) -> Action {
    // Every action but Stop, which the simulator refuses.
    let kinds = &LowAction::ALL[..12];
    let kind = kinds[rng.below(kinds.len())];
    if kind.is_navigation() {
        return Action::plain(kind);
    }
    // Mostly existing objects (slices included), sometimes a gone or unknown id.
    let ids: Vec<&str> = world.objects.iter().map(|o| o.id.as_str()).collect();
    if rng.below(20) == 0 {
        return Action::on_object(kind, "Ghost|+00.00|+00.00|+00.00");
    }
    Action::on_object(kind, ids[rng.below(ids.len())])
}

#[test]
fn random_actions_keep_the_world_consistent() {
    let mut steps = 0;
    let mut successes = 0;
    for seed in 0..200u64 {
        let (mut world, _) = kitchen();
        let mut rng = SeededRng::new(seed);
        for _ in 0..500 {
            let action = random_action(&world, &mut rng);
            let before = world.clone();
            match world.step(&action) {
                Ok(()) => successes += 1,
                Err(failure) => assert_eq!(
                    world, before,
                    "failed {action:?} ({failure}) changed the world"
                ),
            }
            if let Err(broken) = world.check_invariants() {
                panic!("seed {seed}, after {action:?}: {broken}");
            }
            steps += 1;
        }
    }
    assert_eq!(steps, 100_000);
    // The walk must exercise the rules, not only fail.
    assert!(successes > 20_000, "{successes} successful actions");
}

#[test]
fn the_same_seed_and_actions_replay_exactly() {
    let run = |seed: u64| {
        let (mut world, _) = kitchen();
        let mut rng = SeededRng::new(seed);
        let mut outcomes = Vec::new();
        for _ in 0..300 {
            let action = random_action(&world, &mut rng);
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
            let action = random_action(&world, &mut rng);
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
