//! The escape draw: never the loop action, uniform over the rest, seeded and replayable.

use std::collections::HashMap;

use hacr_loop_escape::{episode_seed, Deadlock, LoopDetector, LoopEscapeConfig};

/// The navigation actions of the tests.
const SET: [char; 5] = ['a', 'b', 'c', 'd', 'e'];

/// A window-3 detector with the given exclusion and seed.
fn detector(exclude_loop_action: bool, rng_seed: u64) -> LoopDetector<u8, char> {
    let config = LoopEscapeConfig {
        exclude_loop_action,
        rng_seed,
        ..LoopEscapeConfig::with_window(3)
    };
    LoopDetector::new(config).unwrap()
}

/// Draws `draws` escapes for a deadlock whose loop action is `loop_action` and returns how often
/// each action came out.
fn check(
    mut detector: LoopDetector<u8, char>,
    loop_action: char,
    set: &[char],
    draws: usize,
) -> HashMap<Option<char>, usize> {
    let deadlock = Deadlock {
        step: 5,
        matched_end: 2,
        loop_action,
    };
    let mut counts = HashMap::new();
    for _ in 0..draws {
        *counts.entry(detector.escape(deadlock, set)).or_insert(0) += 1;
    }
    counts
}

/// The actions executed over a stuck run of `steps` steps that always proposes `'a'`.
fn stuck_run(detector: &mut LoopDetector<u8, char>, steps: usize) -> Vec<char> {
    (0..steps)
        .map(|_| detector.step(0, 'a', &SET).action)
        .collect()
}

#[test]
fn the_loop_action_is_never_drawn_and_the_others_are_uniform() {
    let counts = check(detector(true, 1), 'c', &SET, 20_000);
    assert_eq!(counts.get(&Some('c')), None);
    assert_eq!(counts.len(), 4);
    for action in ['a', 'b', 'd', 'e'] {
        let n = counts[&Some(action)];
        assert!(
            (4_500..5_500).contains(&n),
            "{action} drawn {n} times of 20000"
        );
    }
}

#[test]
fn without_exclusion_every_action_is_drawn() {
    let counts = check(detector(false, 1), 'c', &SET, 20_000);
    assert_eq!(counts.len(), 5);
    assert!(
        counts.values().all(|&n| (3_500..4_500).contains(&n)),
        "{counts:?}"
    );
}

#[test]
fn a_set_of_only_the_loop_action_falls_back_to_it() {
    let mut lem = detector(true, 1);
    let deadlock = Deadlock {
        step: 0,
        matched_end: 0,
        loop_action: 'a',
    };
    assert_eq!(lem.escape(deadlock, &['a']), Some('a'));
    assert_eq!(lem.escape(deadlock, &['a', 'a']), Some('a'));
    assert_eq!((lem.stats().escapes, lem.stats().fallbacks), (2, 2));
}

#[test]
fn a_loop_action_outside_the_set_leaves_the_whole_set() {
    let counts = check(detector(true, 4), 'z', &SET, 5_000);
    assert_eq!(counts.len(), 5);
}

#[test]
fn an_empty_set_draws_nothing() {
    let mut lem = detector(true, 1);
    assert_eq!(
        lem.escape(
            Deadlock {
                step: 0,
                matched_end: 0,
                loop_action: 'a'
            },
            &[]
        ),
        None
    );
    assert_eq!(lem.stats().escapes, 0);
}

#[test]
fn step_escapes_exactly_on_deadlocks_and_records_the_executed_action() {
    let mut lem = detector(true, 9);
    for t in 0..40 {
        let decision = lem.step(0, 'a', &SET);
        assert_eq!(decision.deadlock.is_some(), t >= 5, "step {t}");
        if decision.deadlock.is_none() {
            assert_eq!(decision.action, 'a');
        }
        assert_eq!(lem.action_at(t), Some(decision.action));
    }
    assert_eq!((lem.stats().detections, lem.stats().escapes), (35, 35));
}

#[test]
fn the_loop_action_is_the_executed_action_at_the_matched_end() {
    // Stuck, window 3, escape set {'a', 'b'}: the escape at step 5 avoids 'a' and so is 'b';
    // the deadlock at step 8 matches the run ending at step 5, whose executed action was 'b'.
    let mut lem = detector(true, 3);
    let decisions: Vec<_> = (0..9).map(|_| lem.step(0, 'a', &['a', 'b'])).collect();
    assert_eq!(
        decisions[5]
            .deadlock
            .map(|d| (d.matched_end, d.loop_action)),
        Some((2, 'a'))
    );
    assert_eq!(decisions[5].action, 'b');
    assert_eq!(
        decisions[8]
            .deadlock
            .map(|d| (d.matched_end, d.loop_action)),
        Some((5, 'b'))
    );
    assert_eq!(decisions[8].action, 'a');
}

#[test]
fn an_empty_set_keeps_the_proposed_action_but_reports_the_deadlock() {
    let mut lem = detector(true, 1);
    let decisions: Vec<_> = (0..7).map(|_| lem.step(0, 'a', &[])).collect();
    assert_eq!(decisions[6].action, 'a');
    assert!(decisions[6].deadlock.is_some());
}

#[test]
fn the_same_seed_replays_the_same_escapes() {
    assert_eq!(
        stuck_run(&mut detector(true, 77), 200),
        stuck_run(&mut detector(true, 77), 200)
    );
}

#[test]
fn different_seeds_give_different_escapes() {
    assert_ne!(
        stuck_run(&mut detector(true, 77), 200),
        stuck_run(&mut detector(true, 78), 200)
    );
}

#[test]
fn reseed_matches_a_fresh_detector_with_that_seed() {
    let mut reused = detector(true, 1);
    stuck_run(&mut reused, 50);
    reused.reset();
    reused.reseed(123);
    assert_eq!(
        stuck_run(&mut reused, 100),
        stuck_run(&mut detector(true, 123), 100)
    );
}

#[test]
fn begin_episode_replays_each_episode_on_its_own_seed() {
    let mut first = detector(true, 5);
    let mut second = detector(true, 5);
    stuck_run(&mut second, 30);
    first.begin_episode(3);
    second.begin_episode(3);
    let episode_3 = stuck_run(&mut first, 100);
    assert_eq!(episode_3, stuck_run(&mut second, 100));
    assert_eq!(
        episode_3,
        stuck_run(&mut detector(true, episode_seed(5, 3)), 100)
    );
    first.begin_episode(4);
    assert_ne!(episode_3, stuck_run(&mut first, 100));
}

#[test]
fn episode_seeds_are_deterministic_and_distinct() {
    assert_eq!(episode_seed(0, 0), episode_seed(0, 0));
    let mut seen = std::collections::HashSet::new();
    for global in [0, 1, 2, 42, u64::MAX] {
        for episode in 0..1000 {
            assert!(
                seen.insert(episode_seed(global, episode)),
                "collision at ({global}, {episode})"
            );
        }
    }
}
