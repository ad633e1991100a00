//! Tolerance-based detection: noise below the tolerance still matches, noise above does not.

use hacr_loop_escape::{LoopDetector, LoopEscapeConfig, ObservationDistance, Similarity};

use crate::noise;

/// A window-3 configuration with the given similarity.
fn config(similarity: Similarity) -> LoopEscapeConfig {
    LoopEscapeConfig {
        similarity,
        ..LoopEscapeConfig::with_window(3)
    }
}

/// Pushes `values` into a detector built by `make` and returns the step of the first deadlock.
fn check<O>(
    detector: Result<LoopDetector<O, u8>, hacr_loop_escape::ConfigError>,
    values: Vec<O>,
) -> Option<usize> {
    let mut detector = detector.unwrap();
    values
        .into_iter()
        .find_map(|value| detector.push(value, 0))
        .map(|d| d.step)
}

/// A scalar distance closure.
fn abs(a: &f64, b: &f64) -> f64 {
    (a - b).abs()
}

/// A stuck view of two features with per-step noise of amplitude `amplitude`.
fn noisy_view(amplitude: f64, len: usize) -> Vec<Vec<f32>> {
    noise(5, 2 * len)
        .chunks(2)
        .map(|n| {
            vec![
                (0.5 + amplitude * (2.0 * n[0] - 1.0)) as f32,
                (0.25 + amplitude * (2.0 * n[1] - 1.0)) as f32,
            ]
        })
        .collect()
}

#[test]
fn noise_below_the_tolerance_detects_a_stuck_view() {
    // Each coordinate moves by at most 0.02, so two views are at most 0.04 * sqrt(2) apart.
    let values = noisy_view(0.02, 30);
    assert_eq!(
        check(
            LoopDetector::with_metric(config(Similarity::Distance { tolerance: 0.06 })),
            values
        ),
        Some(5)
    );
}

#[test]
fn noise_above_the_tolerance_does_not_detect() {
    let values = noisy_view(0.02, 30);
    assert_eq!(
        check(
            LoopDetector::with_metric(config(Similarity::Distance { tolerance: 1e-4 })),
            values
        ),
        None
    );
}

#[test]
fn exact_similarity_on_noisy_views_does_not_detect() {
    let values = noisy_view(0.02, 30);
    assert_eq!(
        check(LoopDetector::with_metric(config(Similarity::Exact)), values),
        None
    );
}

#[test]
fn the_tolerance_is_inclusive() {
    // Alternating 0.0 and 0.5: at tolerance 0.5 every pair matches (stuck, step 5); just below,
    // only even lags match (period 2, step 6).
    let values: Vec<f64> = (0..30)
        .map(|t| if t % 2 == 0 { 0.0 } else { 0.5 })
        .collect();
    let at = config(Similarity::Distance { tolerance: 0.5 });
    let below = config(Similarity::Distance { tolerance: 0.49 });
    assert_eq!(
        check(LoopDetector::with_distance(at, abs), values.clone()),
        Some(5)
    );
    assert_eq!(
        check(LoopDetector::with_distance(below, abs), values),
        Some(6)
    );
}

#[test]
fn exact_with_a_distance_means_distance_zero() {
    let values: Vec<f64> = (0..30)
        .map(|t| if t % 2 == 0 { 0.0 } else { 1e-9 })
        .collect();
    assert_eq!(
        check(
            LoopDetector::with_distance(config(Similarity::Exact), abs),
            values
        ),
        Some(6)
    );
}

#[test]
fn a_nan_distance_never_matches() {
    let values = vec![0.0_f64; 30];
    let nan = |_: &f64, _: &f64| f64::NAN;
    assert_eq!(
        check(
            LoopDetector::with_distance(config(Similarity::Distance { tolerance: 1.0 }), nan),
            values
        ),
        None
    );
}

#[test]
fn a_capturing_closure_can_compare_a_user_type() {
    #[derive(Debug)]
    struct Frame {
        features: [f64; 3],
    }
    let scale = 2.0;
    let distance = move |a: &Frame, b: &Frame| scale * a.features.distance(&b.features);
    let values: Vec<Frame> = (0..20)
        .map(|t| Frame {
            features: [1.0, 2.0, 3.0 + 0.01 * (t % 2) as f64],
        })
        .collect();
    let tolerance = config(Similarity::Distance { tolerance: 0.021 });
    assert_eq!(
        check(LoopDetector::with_distance(tolerance, distance), values),
        Some(5)
    );
}

#[test]
fn euclidean_distances_of_the_float_implementations() {
    assert_eq!(vec![0.0_f32, 0.0].distance(&vec![3.0, 4.0]), 5.0);
    assert_eq!([0.0_f64, 0.0].distance(&[3.0, 4.0]), 5.0);
    assert_eq!([1.0_f64, 2.0][..].distance(&[1.0, 2.0][..]), 0.0);
    let boxed: Box<[f32]> = vec![1.0, 1.0].into_boxed_slice();
    assert_eq!(boxed.distance(&boxed.clone()), 0.0);
    assert_eq!(vec![1.0_f64].distance(&vec![1.0, 0.0]), f64::INFINITY);
}
