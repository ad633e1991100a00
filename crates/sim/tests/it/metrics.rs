//! SR, GC and the path-length-weighted metrics on hand-computed episodes.

use hacr_sim::{EpisodeResult, Metrics};
use hacr_types::TaskType;

fn episode(
    task_type: TaskType,
    satisfied: usize,
    total: usize,
    expert: usize,
    steps: usize,
) -> EpisodeResult {
    EpisodeResult {
        task_type,
        satisfied,
        total,
        expert_steps: expert,
        steps,
    }
}

#[test]
fn metrics_match_alfreds_formulas() {
    let episodes = [
        // Success in twice the expert's steps: path weight 0.5.
        episode(TaskType::PickAndPlaceSimple, 1, 1, 10, 20),
        // Failure with 2 of 3 conditions, faster than the expert: weight 1.
        episode(TaskType::PickHeatThenPlace, 2, 3, 30, 25),
        // Stopped at once: T = 0 still counts, as a failure.
        episode(TaskType::PickHeatThenPlace, 0, 4, 20, 0),
    ];
    let m = Metrics::of(&episodes);
    assert_eq!(m.episodes, 3);
    assert!((m.success_rate - 1.0 / 3.0).abs() < 1e-12);
    // Micro-average: (1 + 2 + 0) / (1 + 3 + 4), not the mean of 1, 2/3 and 0.
    assert!((m.goal_condition_rate - 3.0 / 8.0).abs() < 1e-12);
    // PLW SR = (1 * 0.5 * 10) / 60; PLW GC = (1 * 0.5 * 10 + 2/3 * 1 * 30 + 0) / 60.
    assert!((m.plw_success_rate - 5.0 / 60.0).abs() < 1e-12);
    assert!((m.plw_goal_condition_rate - 25.0 / 60.0).abs() < 1e-12);
    assert_eq!((m.total_conditions, m.total_expert_steps), (8, 60));
    let per = Metrics::per_task_type(&episodes);
    assert_eq!(per.len(), 2);
    assert_eq!(per[&TaskType::PickHeatThenPlace].episodes, 2);
    assert_eq!(per[&TaskType::PickAndPlaceSimple].success_rate, 1.0);
}

#[test]
fn no_episodes_give_zero_metrics_not_nan() {
    let m = Metrics::of(&[]);
    assert_eq!(m.episodes, 0);
    assert_eq!(m.success_rate, 0.0);
    assert_eq!(m.plw_goal_condition_rate, 0.0);
}
