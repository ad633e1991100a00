//! Replaying ALFRED's recorded experts in their replica worlds.
//!
//! Navigation actions run as recorded. An interaction aims at the object of the recorded class
//! (the receptacle's for PutObject) whose rendered instance lies under the recorded `point`, or
//! failing that the one with a pixel nearest to it; the action then runs on that object by id.
//! A failed step is recorded with its reason and the replay goes on, so one miss can cost later
//! steps too. At the end the task's goal conditions are judged.

use hacr_alfred::Trajectory;
use hacr_types::{Action, LowAction, ObjectClass, FRAME_SIZE};

use crate::goals::{goal_progress, GoalProgress};
use crate::render::render_instances;
use crate::rules::Failure;
use crate::visibility::why_hidden;
use crate::replica::{replica_world, FloorPlan};
use crate::world::{ObjectHandle, World};

/// One step of a replay that did not do what the expert's did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayFailure {
    /// Index into the trajectory's low actions.
    pub step: usize,
    /// The recorded action.
    pub action: LowAction,
    /// Why it failed, in words.
    pub reason: String,
}

/// The outcome of replaying one trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// Goal conditions of the final state (`None` without a task type, as in test splits).
    pub goal: Option<GoalProgress>,
    /// Recorded interaction actions.
    pub interactions: usize,
    /// Interactions whose target was found in view and whose action succeeded.
    pub hits: usize,
    /// Every failed step, in order.
    pub failures: Vec<ReplayFailure>,
}

impl Replay {
    /// Whether every goal condition holds at the end.
    pub fn goal_satisfied(&self) -> bool {
        self.goal.is_some_and(GoalProgress::success)
    }
}

/// The object of `class` under `point` in the instance frame at the agent's pose, else the one
/// with a pixel nearest to it; the held object is never chosen.
pub fn object_at_point(world: &World, class: ObjectClass, point: [i32; 2]) -> Option<ObjectHandle> {
    let frame = render_instances(world, world.agent.pose, FRAME_SIZE);
    let (px, py) = (i64::from(point[0]), i64::from(point[1]));
    let mut best: Option<(i64, ObjectHandle)> = None;
    for row in 0..FRAME_SIZE {
        for col in 0..FRAME_SIZE {
            let Some(h) = frame.object_at(row, col) else {
                continue;
            };
            if world.agent.held == Some(h) || world.object(h).class != class {
                continue;
            }
            let d = (col as i64 - px).pow(2) + (row as i64 - py).pow(2);
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, h));
            }
        }
    }
    best.map(|(_, h)| h)
}

/// Replays `t` in its replica world built from `plan`, returning the outcome and the final
/// world.
pub fn replay(plan: &FloorPlan, t: &Trajectory) -> (Replay, World) {
    replay_prefix(plan, t, t.low_actions.len())
}

/// Replays the first `steps` low actions of `t` (all of them if there are fewer); the goal
/// conditions are judged on the world after them.
pub fn replay_prefix(plan: &FloorPlan, t: &Trajectory, steps: usize) -> (Replay, World) {
    let mut world = replica_world(plan, t);
    let mut out = Replay {
        goal: None,
        interactions: 0,
        hits: 0,
        failures: Vec::new(),
    };
    for (i, step) in t.low_actions.iter().take(steps).enumerate() {
        let fail = |reason: String| ReplayFailure {
            step: i,
            action: step.action,
            reason,
        };
        if step.action.is_navigation() {
            if let Err(e) = world.step(&Action::plain(step.action)) {
                out.failures.push(fail(e.to_string()));
            }
            continue;
        }
        out.interactions += 1;
        let Some(id) = step.target_id() else {
            out.failures.push(fail("the recorded step names no object".into()));
            continue;
        };
        let class = match ObjectClass::from_object_id(id) {
            Ok(c) => c,
            Err(e) => {
                out.failures.push(fail(e.to_string()));
                continue;
            }
        };
        let point = step.point.or_else(|| {
            step.bbox
                .map(|[x1, y1, x2, y2]| [(x1 + x2) / 2, (y1 + y2) / 2])
        });
        let Some(point) = point else {
            out.failures.push(fail("the recorded step has no point or bbox".into()));
            continue;
        };
        let Some(target) = object_at_point(&world, class, point) else {
            out.failures
                .push(fail(format!("no {} in view", class.name())));
            continue;
        };
        let target_id = world.object(target).id.clone();
        match world.step(&Action::on_object(step.action, target_id)) {
            Ok(()) => out.hits += 1,
            Err(e @ Failure::NotVisible(_)) => {
                let why = why_hidden(&world, target).map_or(String::new(), |h| format!(": {h}"));
                out.failures.push(fail(format!("{e}{why}")));
            }
            Err(e) => out.failures.push(fail(e.to_string())),
        }
    }
    out.goal = t
        .task_type
        .map(|task_type| goal_progress(&world, task_type, &t.pddl));
    (out, world)
}
