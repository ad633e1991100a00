//! Exact-match detection: the step at which a planted loop first fires, and sequences that
//! must never fire.

use hacr_loop_escape::{LoopDetector, LoopEscapeConfig};

use crate::{cycle, noise};

/// Pushes `values` (the action of step `t` is `t`) and returns the first deadlock as
/// `(step, matched_end)`, checking on the way that the loop action is the action of
/// `matched_end` and that `check` agrees with `push`.
fn check<O: PartialEq + Clone>(config: LoopEscapeConfig, values: &[O]) -> Option<(usize, usize)> {
    let mut detector = LoopDetector::<O, usize>::new(config).unwrap();
    for (t, value) in values.iter().enumerate() {
        let pushed = detector.push(value.clone(), t);
        assert_eq!(pushed, detector.check());
        if let Some(deadlock) = pushed {
            assert_eq!(deadlock.step, t);
            assert_eq!(deadlock.loop_action, deadlock.matched_end);
            assert!(deadlock.period() >= config.window);
            return Some((deadlock.step, deadlock.matched_end));
        }
    }
    None
}

/// The default configuration with window `window`.
fn w(window: usize) -> LoopEscapeConfig {
    LoopEscapeConfig::with_window(window)
}

#[test]
fn w10_stuck_period_1_fires_at_step_19() {
    assert_eq!(check(w(10), &cycle(0, 1, 60)), Some((19, 9)));
}

#[test]
fn w10_period_2_fires_at_step_19() {
    assert_eq!(check(w(10), &cycle(0, 2, 60)), Some((19, 9)));
}

#[test]
fn w10_period_3_fires_at_step_21() {
    assert_eq!(check(w(10), &cycle(0, 3, 60)), Some((21, 9)));
}

#[test]
fn w10_period_4_fires_at_step_21() {
    assert_eq!(check(w(10), &cycle(0, 4, 60)), Some((21, 9)));
}

#[test]
fn w10_period_5_fires_at_step_19() {
    assert_eq!(check(w(10), &cycle(0, 5, 60)), Some((19, 9)));
}

#[test]
fn w10_period_7_fires_at_step_23() {
    assert_eq!(check(w(10), &cycle(0, 7, 60)), Some((23, 9)));
}

#[test]
fn w10_period_10_fires_at_step_19() {
    assert_eq!(check(w(10), &cycle(0, 10, 60)), Some((19, 9)));
}

#[test]
fn w10_period_11_fires_at_step_20() {
    assert_eq!(check(w(10), &cycle(0, 11, 60)), Some((20, 9)));
}

#[test]
fn w10_period_15_fires_at_step_24() {
    assert_eq!(check(w(10), &cycle(0, 15, 60)), Some((24, 9)));
}

#[test]
fn w10_period_10_after_5_distinct_fires_at_step_24() {
    assert_eq!(check(w(10), &cycle(5, 10, 60)), Some((24, 14)));
}

#[test]
fn w10_period_25_fires_only_at_step_34() {
    assert_eq!(check(w(10), &cycle(0, 25, 34)), None);
    assert_eq!(check(w(10), &cycle(0, 25, 35)), Some((34, 9)));
}

#[test]
fn w3_stuck_period_1_fires_at_step_5() {
    assert_eq!(check(w(3), &cycle(0, 1, 30)), Some((5, 2)));
}

#[test]
fn w3_period_2_fires_at_step_6() {
    assert_eq!(check(w(3), &cycle(0, 2, 30)), Some((6, 2)));
}

#[test]
fn w3_period_3_fires_at_step_5() {
    assert_eq!(check(w(3), &cycle(0, 3, 30)), Some((5, 2)));
}

#[test]
fn w3_period_4_fires_at_step_6() {
    assert_eq!(check(w(3), &cycle(0, 4, 30)), Some((6, 2)));
}

#[test]
fn w3_period_5_fires_at_step_7() {
    assert_eq!(check(w(3), &cycle(0, 5, 30)), Some((7, 2)));
}

#[test]
fn w3_period_4_after_2_distinct_fires_at_step_8() {
    assert_eq!(check(w(3), &cycle(2, 4, 30)), Some((8, 4)));
}

#[test]
fn w1_repeat_of_a_single_observation_fires_at_step_1() {
    assert_eq!(check(w(1), &[5, 6, 7, 6]), Some((3, 1)));
    assert_eq!(check(w(1), &[5, 5]), Some((1, 0)));
}

#[test]
fn the_newest_match_is_reported_in_a_long_loop() {
    let mut detector = LoopDetector::<i64, usize>::new(w(3)).unwrap();
    for (t, value) in cycle(0, 1, 11).into_iter().enumerate() {
        detector.push(value, t);
    }
    let deadlock = detector.check().unwrap();
    assert_eq!(
        (deadlock.step, deadlock.matched_end, deadlock.period()),
        (10, 7, 3)
    );
}

#[test]
fn every_step_of_a_steady_loop_fires_with_the_same_period() {
    let mut detector = LoopDetector::<i64, usize>::new(w(10)).unwrap();
    for (t, value) in cycle(0, 4, 80).into_iter().enumerate() {
        let found = detector.push(value, t);
        if t >= 21 {
            assert_eq!(found.map(|d| (d.step, d.period())), Some((t, 12)));
        } else {
            assert_eq!(found, None);
        }
    }
}

#[test]
fn strictly_increasing_never_fires() {
    let values: Vec<i64> = (0..300).collect();
    assert_eq!(check(w(10), &values), None);
    assert_eq!(check(w(3), &values), None);
    assert_eq!(check(w(1), &values), None);
}

#[test]
fn random_distinct_floats_never_fire() {
    let values = noise(17, 500);
    assert_eq!(check(w(10), &values), None);
    assert_eq!(check(w(3), &values), None);
}

#[test]
fn w10_partial_repeat_of_9_never_fires() {
    // 0..=9, then 0..=8 again, then fresh values: a repeat one short of the window.
    let mut values: Vec<i64> = (0..10).chain(0..9).collect();
    values.extend(1000..1040);
    assert_eq!(check(w(10), &values), None);
}

#[test]
fn w3_partial_repeat_of_2_never_fires() {
    let mut values: Vec<i64> = (0..3).chain(0..2).collect();
    values.extend(1000..1040);
    assert_eq!(check(w(3), &values), None);
}

#[test]
fn w10_full_repeat_of_10_fires_at_step_19() {
    // The same sequence as the partial repeat, one observation longer: now it fires.
    let mut values: Vec<i64> = (0..10).chain(0..10).collect();
    values.extend(1000..1040);
    assert_eq!(check(w(10), &values), Some((19, 9)));
}

#[test]
fn w10_loop_broken_once_per_lap_never_fires() {
    // A period-10 loop whose fifth observation is new on every lap.
    let values: Vec<i64> = (0..200)
        .map(|i| if i % 10 == 4 { 100 + i } else { i % 10 })
        .collect();
    assert_eq!(check(w(10), &values), None);
}

#[test]
fn w3_stuck_does_not_fire_before_2w_observations() {
    // Steps 3 and 4 already repeat a run of 3 if runs could overlap; the gate waits for 6.
    assert_eq!(check(w(3), &cycle(0, 1, 5)), None);
    assert_eq!(check(w(3), &cycle(0, 1, 6)), Some((5, 2)));
}

#[test]
fn w10_stuck_does_not_fire_before_20_observations() {
    assert_eq!(check(w(10), &cycle(0, 1, 19)), None);
    assert_eq!(check(w(10), &cycle(0, 1, 20)), Some((19, 9)));
}

#[test]
fn a_larger_min_history_delays_the_first_check() {
    let config = LoopEscapeConfig {
        min_history: 25,
        ..w(10)
    };
    assert_eq!(check(config, &cycle(0, 10, 24)), None);
    assert_eq!(check(config, &cycle(0, 10, 60)), Some((24, 14)));
    let config = LoopEscapeConfig {
        min_history: 8,
        ..w(3)
    };
    assert_eq!(check(config, &cycle(0, 1, 30)), Some((7, 4)));
}

#[test]
fn user_struct_observations_work() {
    #[derive(Debug, Clone, PartialEq)]
    struct Pose {
        room: String,
        heading: u8,
    }
    let values: Vec<Pose> = (0..40)
        .map(|t| Pose {
            room: "kitchen".to_string(),
            heading: (t % 4) as u8,
        })
        .collect();
    assert_eq!(check(w(10), &values), Some((21, 9)));
}
