//! Episode handling: reset, the history cap, counters and accessors.

use hacr_loop_escape::{LoopDetector, LoopEscapeConfig};

use crate::cycle;

/// Pushes `values` into `detector` (the action of each step is its index in `values`) and
/// returns the steps at which a deadlock fired.
fn check(detector: &mut LoopDetector<i64, usize>, values: &[i64]) -> Vec<usize> {
    values
        .iter()
        .enumerate()
        .filter_map(|(t, &value)| detector.push(value, t).map(|d| d.step))
        .collect()
}

/// A window-3 detector with the given history cap.
fn detector(max_history: Option<usize>) -> LoopDetector<i64, usize> {
    LoopDetector::new(LoopEscapeConfig {
        max_history,
        ..LoopEscapeConfig::with_window(3)
    })
    .unwrap()
}

#[test]
fn reset_clears_the_history_and_restarts_the_steps() {
    let mut lem = detector(None);
    assert_eq!(check(&mut lem, &cycle(0, 1, 6)), vec![5]);
    lem.reset();
    assert_eq!((lem.len(), lem.steps(), lem.is_empty()), (0, 0, true));
    assert_eq!(lem.check(), None);
    assert_eq!(lem.observation_at(0), None);
    // A fresh episode needs its own 2W observations again.
    assert_eq!(check(&mut lem, &cycle(0, 1, 5)), Vec::<usize>::new());
    assert_eq!(
        lem.push(0, 5).map(|d| (d.step, d.matched_end)),
        Some((5, 2))
    );
}

#[test]
fn reset_keeps_the_lifetime_counters() {
    let mut lem = detector(None);
    check(&mut lem, &cycle(0, 1, 8));
    lem.reset();
    check(&mut lem, &cycle(0, 1, 6));
    let stats = lem.stats();
    assert_eq!(
        (
            stats.observations,
            stats.detections,
            stats.escapes,
            stats.fallbacks
        ),
        (14, 4, 0, 0)
    );
}

#[test]
fn check_changes_nothing() {
    let mut lem = detector(None);
    check(&mut lem, &cycle(0, 1, 6));
    let before = lem.stats();
    assert!(lem.check().is_some());
    assert!(lem.check().is_some());
    assert_eq!(lem.stats(), before);
}

#[test]
fn a_cap_shorter_than_the_loop_never_matches_it() {
    // Period 5 with window 3 needs the run ending 5 steps back, which a cap of 6 has dropped.
    assert_eq!(
        check(&mut detector(Some(6)), &cycle(0, 5, 100)),
        Vec::<usize>::new()
    );
}

#[test]
fn a_cap_that_holds_the_loop_matches_like_no_cap() {
    let uncapped = check(&mut detector(None), &cycle(0, 5, 100));
    assert_eq!(uncapped.first(), Some(&7));
    assert_eq!(check(&mut detector(Some(8)), &cycle(0, 5, 100)), uncapped);
}

#[test]
fn the_cap_bounds_memory_but_steps_keep_counting() {
    let mut lem = detector(Some(8));
    let fired = check(&mut lem, &cycle(0, 5, 100));
    assert_eq!((lem.len(), lem.steps()), (8, 100));
    assert_eq!(lem.observation_at(91), None);
    assert_eq!(lem.observation_at(92), Some(&2));
    assert_eq!(lem.action_at(99), Some(99));
    assert_eq!(lem.check().map(|d| (d.step, d.matched_end)), Some((99, 94)));
    assert_eq!(fired.last(), Some(&99));
}

#[test]
fn accessors_report_the_config_and_history() {
    let mut lem = detector(None);
    check(&mut lem, &[4, 5, 6]);
    assert_eq!(lem.config().window, 3);
    assert_eq!((lem.len(), lem.steps()), (3, 3));
    assert_eq!(lem.observation_at(1), Some(&5));
    assert_eq!(lem.action_at(2), Some(2));
    assert_eq!(lem.action_at(3), None);
}

#[test]
fn debug_output_names_the_detector_and_its_comparison() {
    let lem = detector(None);
    let text = format!("{lem:?}");
    assert!(text.starts_with("LoopDetector {"), "{text}");
    assert!(text.contains("equality"), "{text}");
}
