//! Floor plans as a split of their own: keeping or leaving out some scenes, and a score per
//! scene. Training without some floor plans and scoring only them is the stand-in for ALFRED's
//! unseen rooms, which the light copy lacks.

use std::collections::BTreeSet;

use serde::Serialize;

use crate::Trajectory;

/// A score on the trajectories of one floor plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SceneScore {
    /// The floor plan's `scene_num`.
    pub scene: i64,
    /// What was scored there (instructions, subtasks, ...).
    pub count: usize,
    /// The share right.
    pub accuracy: f64,
}

/// The trajectories on the floor plans `scenes` (all of them when `scenes` is empty).
pub fn on_scenes(trajectories: Vec<Trajectory>, scenes: &[i64]) -> Vec<Trajectory> {
    let keep: BTreeSet<i64> = scenes.iter().copied().collect();
    trajectories
        .into_iter()
        .filter(|t| keep.is_empty() || keep.contains(&t.scene.scene_num))
        .collect()
}

/// The trajectories on floor plans other than `scenes`.
pub fn off_scenes(trajectories: Vec<Trajectory>, scenes: &[i64]) -> Vec<Trajectory> {
    let leave: BTreeSet<i64> = scenes.iter().copied().collect();
    trajectories
        .into_iter()
        .filter(|t| !leave.contains(&t.scene.scene_num))
        .collect()
}

/// Scores each floor plan's trajectories alone with `score` (count and accuracy), in the order
/// of the scene numbers.
pub fn scores_by_scene<E>(
    trajectories: &[Trajectory],
    score: impl Fn(&[Trajectory]) -> Result<(usize, f64), E>,
) -> Result<Vec<SceneScore>, E> {
    let scenes: BTreeSet<i64> = trajectories.iter().map(|t| t.scene.scene_num).collect();
    scenes
        .into_iter()
        .map(|scene| {
            let subset: Vec<Trajectory> = trajectories
                .iter()
                .filter(|t| t.scene.scene_num == scene)
                .cloned()
                .collect();
            let (count, accuracy) = score(&subset)?;
            Ok(SceneScore {
                scene,
                count,
                accuracy,
            })
        })
        .collect()
}
