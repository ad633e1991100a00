//! Counts over a loaded split, as `cargo xtask data-stats` prints them.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::SplitData;

/// Counts of one split.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SplitStats {
    /// Usable trajectories.
    pub trajectories: usize,
    /// Annotations in the usable files.
    pub annotations: usize,
    /// Annotations whose instructions line up with the plan (the others are problems).
    pub aligned_annotations: usize,
    /// Instructions of aligned annotations.
    pub instructions: usize,
    /// Annotations with one instruction fewer than subgoals, handled by merging the last subgoal.
    pub merged_annotations: usize,
    /// Subgoals per type as written in the files (appended NoOps not counted).
    pub subgoals: BTreeMap<String, usize>,
    /// Plans that lacked the final NoOp (the loader appended it).
    pub noop_appended: usize,
    /// Expert low actions.
    pub low_actions: usize,
    /// Trajectories per task type.
    pub task_types: BTreeMap<String, usize>,
    /// Distinct floor plans.
    pub floor_plans: usize,
    /// Files that were skipped because of a problem.
    pub files_with_problems: usize,
    /// Annotations excluded because of a problem.
    pub annotations_excluded: usize,
}

impl SplitStats {
    /// Counts a loaded split.
    pub fn of(data: &SplitData) -> SplitStats {
        let mut stats = SplitStats::default();
        let mut floor_plans = std::collections::BTreeSet::new();
        for t in &data.trajectories {
            stats.trajectories += 1;
            stats.annotations += t.n_annotations_in_file;
            stats.aligned_annotations += t.annotations.len();
            stats.instructions += t
                .annotations
                .iter()
                .map(|a| a.text.instructions.len())
                .sum::<usize>();
            stats.merged_annotations += t.annotations.iter().filter(|a| a.merged_last).count();
            let n_written = t.subgoals.len() - usize::from(t.noop_appended);
            for s in &t.subgoals[..n_written] {
                *stats
                    .subgoals
                    .entry(s.kind.alfred_name().to_string())
                    .or_default() += 1;
            }
            stats.noop_appended += usize::from(t.noop_appended);
            stats.low_actions += t.low_actions.len();
            let task_type = t.task_type.map(|tt| tt.alfred_name()).unwrap_or("(none)");
            *stats.task_types.entry(task_type.to_string()).or_default() += 1;
            floor_plans.insert(t.scene.scene_num);
        }
        stats.floor_plans = floor_plans.len();
        stats.files_with_problems = data.problems.iter().filter(|p| p.file_skipped).count();
        stats.annotations_excluded = data.problems.iter().filter(|p| !p.file_skipped).count();
        stats
    }
}
