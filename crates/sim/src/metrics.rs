//! ALFRED's episode metrics (alfred-facts.md §4): SR, GC (micro-averaged), PLW-SR and PLW-GC,
//! overall and per task type, with every episode counted.

use std::collections::BTreeMap;

use hacr_types::TaskType;
use serde::{Deserialize, Serialize};

/// How one episode went. Crashed episodes are recorded too, with `satisfied = 0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// The task's type.
    pub task_type: TaskType,
    /// Goal conditions met in the final state (`s`).
    pub satisfied: usize,
    /// Goal conditions of the task (`ts`).
    pub total: usize,
    /// Expert actions (`L*`, STOP excluded).
    pub expert_steps: usize,
    /// Actions the agent attempted, failed ones included, STOP excluded (`T`).
    pub steps: usize,
}

impl EpisodeResult {
    /// Whether every goal condition is met.
    pub fn success(&self) -> bool {
        self.total > 0 && self.satisfied == self.total
    }

    /// ALFRED's path weight `min(1, L* / T)`, with `T` taken as at least 1 so an episode that
    /// stops at once still counts (ALFRED divides by zero and drops it).
    pub fn path_weight(&self) -> f64 {
        (self.expert_steps as f64 / self.steps.max(1) as f64).min(1.0)
    }
}

/// The four metrics over a set of episodes, and the denominators they came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Episodes (`N`).
    pub episodes: usize,
    /// Success rate: successes / N.
    pub success_rate: f64,
    /// Goal-condition rate: sum of s / sum of ts (micro-average).
    pub goal_condition_rate: f64,
    /// Path-length-weighted SR: sum(success * p * L*) / sum(L*).
    pub plw_success_rate: f64,
    /// Path-length-weighted GC: sum((s / ts) * p * L*) / sum(L*).
    pub plw_goal_condition_rate: f64,
    /// Sum of ts.
    pub total_conditions: usize,
    /// Sum of L*.
    pub total_expert_steps: usize,
}

impl Metrics {
    /// The metrics of `episodes` (all zero for none).
    pub fn of<'a>(episodes: impl IntoIterator<Item = &'a EpisodeResult>) -> Metrics {
        let (mut n, mut wins, mut s, mut ts, mut l, mut plw_sr, mut plw_gc) =
            (0usize, 0usize, 0usize, 0usize, 0usize, 0f64, 0f64);
        for e in episodes {
            n += 1;
            wins += usize::from(e.success());
            s += e.satisfied;
            ts += e.total;
            l += e.expert_steps;
            let weight = e.path_weight() * e.expert_steps as f64;
            plw_sr += f64::from(u8::from(e.success())) * weight;
            if e.total > 0 {
                plw_gc += e.satisfied as f64 / e.total as f64 * weight;
            }
        }
        let ratio = |a: f64, b: usize| if b == 0 { 0.0 } else { a / b as f64 };
        Metrics {
            episodes: n,
            success_rate: ratio(wins as f64, n),
            goal_condition_rate: ratio(s as f64, ts),
            plw_success_rate: ratio(plw_sr, l),
            plw_goal_condition_rate: ratio(plw_gc, l),
            total_conditions: ts,
            total_expert_steps: l,
        }
    }

    /// The metrics of every task type present in `episodes`.
    pub fn per_task_type(episodes: &[EpisodeResult]) -> BTreeMap<TaskType, Metrics> {
        let mut by_type: BTreeMap<TaskType, Vec<&EpisodeResult>> = BTreeMap::new();
        for e in episodes {
            by_type.entry(e.task_type).or_default().push(e);
        }
        by_type
            .into_iter()
            .map(|(t, es)| (t, Metrics::of(es)))
            .collect()
    }
}
