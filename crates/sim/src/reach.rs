//! ALFRED's reach test for GotoLocation subgoals (`env/reward.py`, `min_reach_distance`): the
//! length of the shortest path of navigation actions between two discrete poses.

use std::collections::{HashSet, VecDeque};

use hacr_types::{LowAction, Pose};

use crate::world::{World, HORIZON_RANGE};

/// ALFRED's `min_reach_distance`: a GotoLocation is done when the agent is fewer than this many
/// navigation actions from the expert's end pose.
pub const MIN_REACH_DISTANCE: usize = 3;

/// The fewest navigation actions (MoveAhead onto free cells, turns, looks within the horizon
/// range) from `from` to `to` in `world`'s grid, searching at most `limit` actions deep;
/// `None` when `to` is farther (or unreachable).
pub fn navigation_distance(world: &World, from: Pose, to: Pose, limit: usize) -> Option<usize> {
    shortest_path(world, from, to, limit).map(|path| path.len())
}

/// Whether `pose` is within ALFRED's reach of `goal` (fewer than [`MIN_REACH_DISTANCE`]
/// actions).
pub fn within_reach(world: &World, pose: Pose, goal: Pose) -> bool {
    navigation_distance(world, pose, goal, MIN_REACH_DISTANCE - 1).is_some()
}

/// The navigation actions of one shortest path from `from` to `to` in `world`'s grid (the same
/// moves as [`navigation_distance`]), searching at most `limit` actions deep; empty when the
/// poses are equal, `None` when `to` is farther (or unreachable). Ties go to the first action of
/// [`LowAction::NAVIGATION`], so the path is the same on every run: the planner behind the
/// oracle navigator.
pub fn shortest_path(world: &World, from: Pose, to: Pose, limit: usize) -> Option<Vec<LowAction>> {
    shortest_path_to(world, from, |pose| pose == to, limit)
}

/// The navigation actions of one shortest path from `from` to the nearest pose `is_goal`
/// accepts (asked of each pose in order of distance, ties as in [`shortest_path`]), searching
/// at most `limit` actions deep; empty when `from` is one, `None` when none is that near.
pub fn shortest_path_to(
    world: &World,
    from: Pose,
    mut is_goal: impl FnMut(Pose) -> bool,
    limit: usize,
) -> Option<Vec<LowAction>> {
    let mut parent: std::collections::HashMap<Pose, (Pose, LowAction)> =
        std::collections::HashMap::new();
    let mut seen = HashSet::from([from]);
    let mut queue = VecDeque::from([(from, 0usize)]);
    while let Some((pose, d)) = queue.pop_front() {
        if is_goal(pose) {
            let mut path = Vec::with_capacity(d);
            let mut at = pose;
            while let Some(&(before, action)) = parent.get(&at) {
                path.push(action);
                at = before;
            }
            path.reverse();
            return Some(path);
        }
        if d == limit {
            continue;
        }
        for kind in LowAction::NAVIGATION {
            let next = pose.after(kind);
            let ok = match kind {
                LowAction::MoveAhead => world.grid.is_free(next.gx, next.gz),
                LowAction::LookUp | LowAction::LookDown => {
                    (HORIZON_RANGE.0..=HORIZON_RANGE.1).contains(&next.horizon)
                }
                _ => true,
            };
            if ok && seen.insert(next) {
                parent.insert(next, (pose, kind));
                queue.push_back((next, d + 1));
            }
        }
    }
    None
}
