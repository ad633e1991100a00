//! Replaying ALFRED's recorded experts in their replica worlds.
//!
//! Navigation actions run as recorded. An interaction aims at the object of the recorded class
//! (the receptacle's for PutObject) whose rendered instance lies under the recorded `point`, or
//! failing that the one with a pixel nearest to it (see [`object_at_point`] for ties between
//! neighbouring instances); the action then runs on that object by id.
//! A failed step is recorded with its reason and the replay goes on, so one miss can cost later
//! steps too. At the end the task's goal conditions are judged.

use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::Path;

use hacr_alfred::Trajectory;
use hacr_types::{
    Action, ActionFailure, GoalProgress, LowAction, ObjectClass, SubgoalKind, FRAME_SIZE,
};

use crate::env::{ExpertPlan, SimEpisode};
use crate::goals::goal_progress;
use crate::render::render_sight;
use crate::replica::{replica_world, FloorPlan};
use crate::visibility::why_hidden;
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

/// How close to the recorded point, in pixels, an instance must come to be a candidate target
/// when several of the recorded class show there.
pub const POINT_TOLERANCE_PX: i64 = 10;

/// The object of `class` that `action` aims at through `point`, in the instance frame at the
/// agent's pose: of the instances of the class with a pixel within [`POINT_TOLERANCE_PX`] of the
/// point (any in view for CloseObject, and for PutObject into an openable class), one in a state
/// the action can work on (closed for OpenObject, open for CloseObject, an open receptacle for
/// PutObject, ...), nearest first; failing that the nearest instance in the frame. The held object is never chosen. Replica furniture is estimated, so neighbouring
/// doors and drawers of one class can overlap by a few pixels where ALFRED's do not.
pub fn object_at_point(
    world: &World,
    class: ObjectClass,
    action: LowAction,
    point: [i32; 2],
) -> Option<ObjectHandle> {
    let frame = render_sight(world, world.agent.pose, FRAME_SIZE);
    let (px, py) = (i64::from(point[0]), i64::from(point[1]));
    let mut nearest: BTreeMap<ObjectHandle, i64> = BTreeMap::new();
    for row in 0..FRAME_SIZE {
        for col in 0..FRAME_SIZE {
            let Some(h) = frame.object_at(row, col) else {
                continue;
            };
            if world.agent.held == Some(h) || world.object(h).class != class {
                continue;
            }
            let d = (col as i64 - px).pow(2) + (row as i64 - py).pow(2);
            let e = nearest.entry(h).or_insert(d);
            *e = (*e).min(d);
        }
    }
    let by_distance = |a: &(&ObjectHandle, &i64), b: &(&ObjectHandle, &i64)| a.1.cmp(b.1);
    // A door swings open in AI2-THOR and the expert closes it, or puts into what is behind it,
    // where the door now is: there the open one of the class counts wherever it shows.
    let anywhere = action == LowAction::Close || action == LowAction::Put && class.props().openable;
    let close = nearest
        .iter()
        .filter(|(_, &d)| anywhere || d <= POINT_TOLERANCE_PX.pow(2))
        .filter(|(&h, _)| workable(world, h, action))
        .min_by(by_distance);
    close
        .or_else(|| nearest.iter().min_by(by_distance))
        .map(|(&h, _)| h)
}

/// Whether `action` can work on `h` as far as its own state goes.
fn workable(world: &World, h: ObjectHandle, action: LowAction) -> bool {
    let o = world.object(h);
    let closed_inside = world.ancestors(h).iter().any(|&a| {
        let a = world.object(a);
        a.class.props().openable && !a.state.open
    });
    match action {
        LowAction::Open => !o.state.open,
        LowAction::Close => o.state.open,
        LowAction::Put => !o.class.props().openable || o.state.open,
        LowAction::ToggleOn => !o.state.on,
        LowAction::ToggleOff => o.state.on,
        _ => !closed_inside,
    }
}

/// Replays `t` in its replica world built from `plan`, returning the outcome and the final
/// world.
pub fn replay(plan: &FloorPlan, t: &Trajectory) -> (Replay, World) {
    replay_prefix(plan, t, t.low_actions.len())
}

/// Replays the first `steps` low actions of `t` (all of them if there are fewer); the goal
/// conditions are judged on the world after them.
pub fn replay_prefix(plan: &FloorPlan, t: &Trajectory, steps: usize) -> (Replay, World) {
    replay_with(plan, t, steps, |_, _| ControlFlow::Continue(()))
}

/// What a replay is about to do, as its visitor sees it before each recorded step and once at
/// the end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayStep {
    /// Recorded step `step` is a navigation action.
    Navigate {
        /// Index into the trajectory's low actions.
        step: usize,
        /// The recorded action.
        action: LowAction,
    },
    /// Recorded step `step` is an interaction with an object of `class`, which the replay aims
    /// at `aimed` ([`object_at_point`]; `None` when no instance of the class shows).
    Interact {
        /// Index into the trajectory's low actions.
        step: usize,
        /// The recorded action.
        action: LowAction,
        /// The recorded target's class.
        class: ObjectClass,
        /// The object the replay aims at.
        aimed: Option<ObjectHandle>,
    },
    /// Recorded step `step` is an interaction whose record names no usable target (no object,
    /// an unknown class, no point): the replay counts it failed.
    Unaimable {
        /// Index into the trajectory's low actions.
        step: usize,
        /// The recorded action.
        action: LowAction,
    },
    /// The state after the `steps` replayed steps.
    End {
        /// How many steps were replayed.
        steps: usize,
    },
}

/// The interaction target a recorded step names: its class and the point to aim through (the
/// recorded point, else the centre of the recorded box), or why there is none.
fn recorded_target(step: &hacr_alfred::LowStep) -> Result<(ObjectClass, [i32; 2]), String> {
    let id = step
        .target_id()
        .ok_or_else(|| "the recorded step names no object".to_string())?;
    let class = ObjectClass::from_object_id(id).map_err(|e| e.to_string())?;
    let point = step.point.or_else(|| {
        step.bbox
            .map(|[x1, y1, x2, y2]| [(x1 + x2) / 2, (y1 + y2) / 2])
    });
    let point = point.ok_or_else(|| "the recorded step has no point or bbox".to_string())?;
    Ok((class, point))
}

/// Replays the first `steps` low actions of `t` like [`replay_prefix`], calling
/// `visit(world, step)` before each of them runs (the world as the expert saw it) and once at
/// the end (unless a visit broke off). A visit that returns `Break` ends the replay there; the
/// outcome then covers the steps done, without goal conditions.
pub fn replay_with(
    plan: &FloorPlan,
    t: &Trajectory,
    steps: usize,
    mut visit: impl FnMut(&World, ReplayStep) -> ControlFlow<()>,
) -> (Replay, World) {
    let mut world = replica_world(plan, t);
    let mut out = Replay {
        goal: None,
        interactions: 0,
        hits: 0,
        failures: Vec::new(),
    };
    let steps = steps.min(t.low_actions.len());
    for (i, step) in t.low_actions.iter().take(steps).enumerate() {
        let fail = |reason: String| ReplayFailure {
            step: i,
            action: step.action,
            reason,
        };
        if step.action.is_navigation() {
            let next = ReplayStep::Navigate {
                step: i,
                action: step.action,
            };
            if visit(&world, next).is_break() {
                return (out, world);
            }
            if let Err(e) = world.step(&Action::plain(step.action)) {
                out.failures.push(fail(e.to_string()));
            }
            continue;
        }
        out.interactions += 1;
        let (class, point) = match recorded_target(step) {
            Ok(target) => target,
            Err(reason) => {
                let next = ReplayStep::Unaimable {
                    step: i,
                    action: step.action,
                };
                if visit(&world, next).is_break() {
                    return (out, world);
                }
                out.failures.push(fail(reason));
                continue;
            }
        };
        let aimed = object_at_point(&world, class, step.action, point);
        let next = ReplayStep::Interact {
            step: i,
            action: step.action,
            class,
            aimed,
        };
        if visit(&world, next).is_break() {
            return (out, world);
        }
        let Some(target) = aimed else {
            out.failures
                .push(fail(format!("no {} in view", class.name())));
            continue;
        };
        let target_id = world.object(target).id.clone();
        match world.step(&Action::on_object(step.action, target_id)) {
            Ok(()) => out.hits += 1,
            Err(e @ ActionFailure::NotVisible(_)) => {
                let why = why_hidden(&world, target).map_or(String::new(), |h| format!(": {h}"));
                out.failures.push(fail(format!("{e}{why}")));
            }
            Err(e) => out.failures.push(fail(e.to_string())),
        }
    }
    if visit(&world, ReplayStep::End { steps }).is_break() {
        return (out, world);
    }
    out.goal = t
        .task_type
        .map(|task_type| goal_progress(&world, task_type, &t.pddl));
    (out, world)
}

/// Why a replica episode could not be had.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplicaError {
    /// The set has no such split.
    #[error("no split {split} (the set has: {available})")]
    UnknownSplit {
        /// The split asked for.
        split: String,
        /// The splits there are, comma-separated.
        available: String,
    },
    /// The split has no trajectory with this task id (or key).
    #[error("split {split} has no trajectory {task}")]
    UnknownTask {
        /// The split.
        split: String,
        /// The task id or key asked for.
        task: String,
    },
    /// No split has a trajectory with this task id (or key).
    #[error("no trajectory with task id or key {0}")]
    NoTask(String),
    /// A step past a trajectory's last low action.
    #[error("step {step} is past the end: {key} has {steps} low actions")]
    PastTheEnd {
        /// The trajectory's key.
        key: String,
        /// The step asked for.
        step: usize,
        /// Its low actions.
        steps: usize,
    },
    /// A trajectory whose floor plan was not rebuilt.
    #[error("no floor plan {0} was rebuilt")]
    NoFloorPlan(i64),
}

/// ALFRED's episodes as simulator episodes: the trajectories of some splits and the floor
/// plans rebuilt from all of them, so every later level reaches a replica by split and task id
/// through the same [`crate::SimEnvironment`] as a procedural episode.
#[derive(Debug, Clone)]
pub struct Replicas {
    plans: BTreeMap<i64, FloorPlan>,
    splits: BTreeMap<String, Vec<Trajectory>>,
}

impl Replicas {
    /// The replicas of `splits` (name, trajectories), floor plans rebuilt from all of them, their
    /// free cells the ones some expert stood on.
    pub fn new(splits: impl IntoIterator<Item = (String, Vec<Trajectory>)>) -> Replicas {
        let splits: BTreeMap<String, Vec<Trajectory>> = splits.into_iter().collect();
        let plans = crate::replica::floor_plans(splits.values().flatten());
        Replicas { plans, splits }
    }

    /// The replicas of `splits` like [`Replicas::new`], each floor plan's free cells also
    /// holding its layout's cells where the folder `layouts` has its file
    /// ([`crate::floor_plans_with_layouts`]).
    pub fn with_layouts(
        splits: impl IntoIterator<Item = (String, Vec<Trajectory>)>,
        layouts: &Path,
    ) -> Replicas {
        let splits: BTreeMap<String, Vec<Trajectory>> = splits.into_iter().collect();
        let plans = crate::replica::floor_plans_with_layouts(splits.values().flatten(), layouts);
        Replicas { plans, splits }
    }

    /// One line on where the floor plans' free cells come from ([`crate::free_cells_line`]).
    pub fn free_cells_line(&self) -> String {
        crate::replica::free_cells_line(self.plans.values())
    }

    /// The trajectories of `split`.
    pub fn trajectories(&self, split: &str) -> Result<&[Trajectory], ReplicaError> {
        self.splits
            .get(split)
            .map(Vec::as_slice)
            .ok_or_else(|| ReplicaError::UnknownSplit {
                split: split.to_string(),
                available: self.splits.keys().cloned().collect::<Vec<_>>().join(", "),
            })
    }

    /// The split names, in order.
    pub fn splits(&self) -> impl Iterator<Item = &str> {
        self.splits.keys().map(String::as_str)
    }

    /// Floor plans rebuilt.
    pub fn plan_count(&self) -> usize {
        self.plans.len()
    }

    /// The trajectory with this task id or key in any split, with its split.
    pub fn find(&self, task: &str) -> Option<(&str, &Trajectory)> {
        self.splits.iter().find_map(|(split, ts)| {
            ts.iter()
                .find(|t| t.task_id == task || t.key == task)
                .map(|t| (split.as_str(), t))
        })
    }

    /// The view of the replayed expert of `task` (task id or key, in any split) before its low
    /// action `step`, rendered at `size` pixels ([`crate::step_view`]).
    pub fn step_view(
        &self,
        task: &str,
        step: usize,
        size: usize,
    ) -> Result<crate::StepView, ReplicaError> {
        let (_, t) = self
            .find(task)
            .ok_or_else(|| ReplicaError::NoTask(task.to_string()))?;
        let (key, steps) = (t.key.clone(), t.low_actions.len());
        if step > steps {
            return Err(ReplicaError::PastTheEnd { key, step, steps });
        }
        let scene = t.scene.scene_num;
        let plan = self.plan(scene).ok_or(ReplicaError::NoFloorPlan(scene))?;
        Ok(crate::step_view(plan, t, step, size))
    }

    /// The rebuilt floor plan of `scene_num`.
    pub fn plan(&self, scene_num: i64) -> Option<&FloorPlan> {
        self.plans.get(&scene_num)
    }

    /// The trajectory of `split` with this task id or key.
    pub fn trajectory(&self, split: &str, task: &str) -> Result<&Trajectory, ReplicaError> {
        self.trajectories(split)?
            .iter()
            .find(|t| t.task_id == task || t.key == task)
            .ok_or_else(|| ReplicaError::UnknownTask {
                split: split.to_string(),
                task: task.to_string(),
            })
    }

    /// Episode `task` (task id or key) of `split`: its replica world, goal conditions and
    /// human annotations.
    pub fn episode(&self, split: &str, task: &str) -> Result<SimEpisode, ReplicaError> {
        let t = self.trajectory(split, task)?;
        let plan = &self.plans[&t.scene.scene_num];
        let expert = (!t.subgoals.is_empty()).then(|| ExpertPlan {
            subgoals: t
                .subgoals
                .iter()
                .map(|s| s.kind)
                .filter(|&k| k != SubgoalKind::NoOp)
                .collect(),
            actions: t
                .low_actions
                .iter()
                .map(|s| (s.high_idx, s.action))
                .collect(),
        });
        Ok(SimEpisode {
            task_id: t.task_id.clone(),
            world: replica_world(plan, t),
            task: t.task_type.map(|k| (k, t.pddl.clone())),
            annotations: t.annotations.iter().map(|a| a.text.clone()).collect(),
            expert,
        })
    }
}
