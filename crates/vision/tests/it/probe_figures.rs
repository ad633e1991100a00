//! The probe's figures: the area under the ROC curve and the figures at a threshold of 0.5.

use hacr_vision::{auc, threshold_figures};

fn check_auc(scored: &[(f32, bool)], expected: f64) {
    let got = auc(scored);
    assert!(
        (got - expected).abs() < 1e-12,
        "auc of {scored:?} is {got}, expected {expected}"
    );
}

fn check_figures(scored: &[(f32, bool)], (accuracy, balanced, positive_share): (f64, f64, f64)) {
    let got = threshold_figures(scored);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(
        close(got.0, accuracy) && close(got.1, balanced) && close(got.2, positive_share),
        "figures of {scored:?} are {got:?}, expected {:?}",
        (accuracy, balanced, positive_share)
    );
}

#[test]
fn a_perfect_ranking_has_an_auc_of_one() {
    check_auc(&[(0.1, false), (0.2, false), (0.7, true), (0.9, true)], 1.0);
    // The order of the list does not matter.
    check_auc(&[(0.9, true), (0.1, false), (0.7, true), (0.2, false)], 1.0);
}

#[test]
fn a_reversed_ranking_has_an_auc_of_zero() {
    check_auc(&[(0.1, true), (0.2, true), (0.7, false), (0.9, false)], 0.0);
}

#[test]
fn all_ties_give_an_auc_of_one_half() {
    check_auc(&[(0.3, true), (0.3, false), (0.3, false), (0.3, true)], 0.5);
}

#[test]
fn one_class_absent_gives_an_auc_of_one_half() {
    check_auc(&[(0.1, true), (0.9, true)], 0.5);
    check_auc(&[(0.1, false), (0.9, false), (0.4, false)], 0.5);
    check_auc(&[], 0.5);
}

#[test]
fn a_tie_between_a_positive_and_a_negative_counts_half() {
    // Of the four (positive, negative) pairs, three are ordered right and one is tied: 3.5 / 4.
    check_auc(
        &[(0.1, false), (0.4, true), (0.4, false), (0.8, true)],
        0.875,
    );
    // One positive above two of three negatives and below the third: 2 / 3.
    check_auc(
        &[(0.2, false), (0.3, false), (0.5, true), (0.6, false)],
        2.0 / 3.0,
    );
}

#[test]
fn threshold_figures_count_right_answers_and_positives() {
    // Yes for 0.9 (right) and 0.7 (wrong); no for 0.5 (wrong), 0.2 and 0.1 (right).
    let scored = [
        (0.9, true),
        (0.5, true),
        (0.2, false),
        (0.7, false),
        (0.1, false),
    ];
    check_figures(&scored, (0.6, 0.5 * (1.0 / 2.0 + 2.0 / 3.0), 0.4));
}

#[test]
fn a_score_of_exactly_one_half_says_no() {
    check_figures(&[(0.5, true), (0.75, true)], (0.5, 0.25, 1.0));
    check_figures(&[(0.5, false), (0.25, true)], (0.5, 0.5, 0.5));
}

#[test]
fn a_perfect_classifier_scores_one_everywhere() {
    check_figures(
        &[(0.51, true), (0.99, true), (0.49, false), (0.0, false)],
        (1.0, 1.0, 0.5),
    );
}
