//! Validated trajectories: what the rest of hacr reads instead of the raw JSON.

use std::path::Path;

use hacr_types::{LowAction, PddlParams, SubgoalKind, TaskDescription, TaskType};
use serde::Serialize;

use crate::raw::{RawAnn, RawHigh, RawLow, RawPddl, RawPlan, RawScene, RawTraj};
use crate::Problem;

/// One `traj_data.json`, validated.
#[derive(Debug, Clone, Serialize)]
pub struct Trajectory {
    /// `<task folder>/<trial_id>` relative to the split folder: the `task` of split-file entries.
    pub key: String,
    /// `task_id` (the trial folder name).
    pub task_id: String,
    /// `task_type`; absent in test splits.
    pub task_type: Option<TaskType>,
    /// `pddl_params`; default in test splits.
    pub pddl: PddlParams,
    /// The scene set-up.
    pub scene: Scene,
    /// High-level plan with a final `NoOp` (appended when the file lacks it); empty in test splits.
    pub subgoals: Vec<Subgoal>,
    /// Whether the loader appended the final `NoOp`.
    pub noop_appended: bool,
    /// Expert low-level actions.
    pub low_actions: Vec<LowStep>,
    /// The annotations whose instructions line up with the plan.
    pub annotations: Vec<Annotation>,
    /// Annotations in the file, aligned or not.
    pub n_annotations_in_file: usize,
    /// Frames recorded (`num_images`, or the length of `images`).
    pub n_images: Option<usize>,
}

/// The scene set-up of an episode.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    /// `FloorPlan{scene_num}`.
    pub floor_plan: String,
    /// `scene_num`.
    pub scene_num: i64,
    /// `random_seed`, if recorded.
    pub random_seed: Option<i64>,
    /// `init_action` position and orientation.
    pub init: InitPose,
    /// `object_poses`: movable objects.
    pub object_poses: Vec<ObjectPose>,
    /// `object_toggles`: `(objectType, isOn)`.
    pub object_toggles: Vec<(String, bool)>,
    /// `dirty_and_empty`.
    pub dirty_and_empty: bool,
}

/// `init_action` (a TeleportFull).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct InitPose {
    /// World x in metres.
    pub x: f64,
    /// Agent body height in metres.
    pub y: f64,
    /// World z in metres.
    pub z: f64,
    /// Yaw in degrees.
    pub rotation: f64,
    /// Camera pitch in degrees.
    pub horizon: f64,
}

/// One entry of `object_poses`.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectPose {
    /// `objectName`, e.g. `Mug_2a940808`.
    pub object_name: String,
    /// Position in metres.
    pub position: [f64; 3],
    /// Euler rotation in degrees.
    pub rotation: [f64; 3],
}

/// One high-level subgoal.
#[derive(Debug, Clone, Serialize)]
pub struct Subgoal {
    /// Subgoal type.
    pub kind: SubgoalKind,
    /// Lower-cased class arguments.
    pub args: Vec<String>,
    /// `planner_action.location` of a GotoLocation (`loc|gx|gz|r|h`).
    pub location: Option<String>,
    /// The low actions of this subgoal, as a range into [`Trajectory::low_actions`].
    pub low: std::ops::Range<usize>,
}

/// One expert low-level action.
#[derive(Debug, Clone, Serialize)]
pub struct LowStep {
    /// The action.
    pub action: LowAction,
    /// The subgoal it belongs to.
    pub high_idx: usize,
    /// `api_action.objectId` (for Put: the held object).
    pub object_id: Option<String>,
    /// `api_action.receptacleObjectId` (Put only).
    pub receptacle_id: Option<String>,
    /// `args.bbox` = [x1, y1, x2, y2].
    pub bbox: Option<[i32; 4]>,
    /// `args.point` = [x, y].
    pub point: Option<[i32; 2]>,
    /// `args.mask` runs; `None` in the light copy.
    pub mask_runs: Option<Vec<[usize; 2]>>,
}

impl LowStep {
    /// The object an interaction acts on: the receptacle for Put, the object otherwise.
    pub fn target_id(&self) -> Option<&str> {
        match self.action {
            LowAction::Put => self.receptacle_id.as_deref(),
            _ => self.object_id.as_deref(),
        }
    }
}

/// One annotation whose instructions line up with the plan's non-NoOp subgoals.
#[derive(Debug, Clone, Serialize)]
pub struct Annotation {
    /// Index in `turk_annotations.anns` (the split file's `repeat_idx`).
    pub repeat_idx: usize,
    /// Goal and instructions.
    pub text: TaskDescription,
    /// Instruction `i` describes subgoal `subgoal_of[i]`.
    pub subgoal_of: Vec<usize>,
    /// True for the annotations with one instruction fewer than non-NoOp subgoals: following
    /// ALFRED's baseline, the last non-NoOp subgoal is merged into the one before it.
    pub merged_last: bool,
}

impl Trajectory {
    /// Subgoals other than the final NoOp.
    pub fn n_steps(&self) -> usize {
        self.subgoals
            .iter()
            .filter(|s| s.kind != SubgoalKind::NoOp)
            .count()
    }

    /// The first interaction action of subgoal `index`, if it is an interaction subgoal.
    pub fn first_interaction(&self, index: usize) -> Option<&LowStep> {
        let subgoal = self.subgoals.get(index)?;
        self.low_actions[subgoal.low.clone()]
            .iter()
            .find(|s| s.action.is_interaction())
    }
}

/// Builds a [`Trajectory`] from the raw file, or reports the first problem that makes the file
/// unusable. Problems that only exclude an annotation are pushed to `problems`.
pub(crate) fn validate(
    raw: RawTraj,
    key: String,
    path: &Path,
    problems: &mut Vec<Problem>,
    plan_required: bool,
) -> Result<Trajectory, Problem> {
    let problem = |field: String, message: String| Problem::new(path, field, message);
    if plan_required && raw.plan.is_none() {
        return Err(problem(
            "plan".into(),
            "missing field `plan` (only test splits may omit it)".into(),
        ));
    }
    let task_type = match &raw.task_type {
        Some(name) => Some(
            TaskType::from_alfred(name).map_err(|e| problem("task_type".into(), e.to_string()))?,
        ),
        None => None,
    };
    let pddl = raw.pddl_params.map(pddl_params).unwrap_or_default();
    let (subgoals, low_actions, noop_appended) = match raw.plan {
        Some(plan) => validate_plan(plan, path)?,
        None => (Vec::new(), Vec::new(), false),
    };
    let n_steps = subgoals
        .iter()
        .filter(|s| s.kind != SubgoalKind::NoOp)
        .count();
    let n_annotations_in_file = raw.turk_annotations.anns.len();
    let mut annotations = Vec::new();
    for (a, ann) in raw.turk_annotations.anns.into_iter().enumerate() {
        match align(ann, a, n_steps, subgoals.is_empty()) {
            Ok(annotation) => annotations.push(annotation),
            Err((field, message)) => problems.push(Problem {
                file_skipped: false,
                ..problem(field, message)
            }),
        }
    }
    Ok(Trajectory {
        key,
        task_id: raw.task_id,
        task_type,
        pddl,
        scene: scene(raw.scene),
        subgoals,
        noop_appended,
        low_actions,
        annotations,
        n_annotations_in_file,
        n_images: raw.num_images.or(raw.images.map(|v| v.len())),
    })
}

/// `pddl_params` with empty names as `None`.
fn pddl_params(p: RawPddl) -> PddlParams {
    let opt = |s: String| (!s.is_empty()).then_some(s);
    PddlParams {
        object_target: opt(p.object_target),
        object_sliced: p.object_sliced,
        parent_target: opt(p.parent_target),
        mrecep_target: opt(p.mrecep_target),
        toggle_target: opt(p.toggle_target),
    }
}

/// The plan's subgoals, each with its range of low actions and a final `NoOp` (appended when
/// the file lacks it, which the third value says), and its low actions; or the first problem.
fn validate_plan(
    plan: RawPlan,
    path: &Path,
) -> Result<(Vec<Subgoal>, Vec<LowStep>, bool), Problem> {
    let mut subgoals = high_subgoals(&plan.high_pddl, path)?;
    let mut low_actions = Vec::new();
    let mut previous_high = 0;
    for (j, low) in plan.low_actions.into_iter().enumerate() {
        let step = low_step(low, j, subgoals.len(), previous_high, path)?;
        previous_high = step.high_idx;
        low_actions.push(step);
    }
    assign_low_actions(&mut subgoals, &low_actions, path)?;
    let noop_appended = end_with_noop(&mut subgoals, low_actions.len(), path)?;
    Ok((subgoals, low_actions, noop_appended))
}

/// The subgoals of `high_pddl`, their low actions not assigned yet.
fn high_subgoals(high_pddl: &[RawHigh], path: &Path) -> Result<Vec<Subgoal>, Problem> {
    let problem = |field: String, message: String| Problem::new(path, field, message);
    let mut subgoals = Vec::new();
    for (i, high) in high_pddl.iter().enumerate() {
        if high.high_idx != i {
            return Err(problem(
                format!("plan.high_pddl[{i}].high_idx"),
                format!(
                    "is {}, expected {i}: high_idx must run 0..n-1 without gaps",
                    high.high_idx
                ),
            ));
        }
        let kind = SubgoalKind::from_alfred(&high.discrete_action.action).map_err(|e| {
            problem(
                format!("plan.high_pddl[{i}].discrete_action.action"),
                e.to_string(),
            )
        })?;
        subgoals.push(Subgoal {
            kind,
            args: high.discrete_action.args.clone(),
            location: high
                .planner_action
                .as_ref()
                .and_then(|p| p.location.clone()),
            low: 0..0,
        });
    }
    if subgoals.is_empty() {
        return Err(problem("plan.high_pddl".into(), "is empty".into()));
    }
    Ok(subgoals)
}

/// Gives each subgoal its range of `low_actions` (which follow subgoal order); a NoOp must own
/// none and every other subgoal some.
fn assign_low_actions(
    subgoals: &mut [Subgoal],
    low_actions: &[LowStep],
    path: &Path,
) -> Result<(), Problem> {
    let problem = |field: String, message: String| Problem::new(path, field, message);
    for (i, subgoal) in subgoals.iter_mut().enumerate() {
        let start = low_actions.partition_point(|s| s.high_idx < i);
        let end = low_actions.partition_point(|s| s.high_idx <= i);
        subgoal.low = start..end;
        match subgoal.kind {
            SubgoalKind::NoOp if start != end => {
                return Err(problem(
                    format!("plan.low_actions[{start}].high_idx"),
                    format!("is {i}, a NoOp subgoal, which owns no low actions"),
                ))
            }
            SubgoalKind::NoOp => {}
            _ if start == end => {
                return Err(problem(
                    format!("plan.high_pddl[{i}]"),
                    format!("{} subgoal owns no low actions", subgoal.kind.alfred_name()),
                ))
            }
            _ => {}
        }
    }
    Ok(())
}

/// Checks that a NoOp can only end the plan, and appends one (owning no low action, after the
/// `n_low` there are) when the plan has none; returns whether it appended one.
fn end_with_noop(subgoals: &mut Vec<Subgoal>, n_low: usize, path: &Path) -> Result<bool, Problem> {
    if let Some(pos) = subgoals.iter().position(|s| s.kind == SubgoalKind::NoOp) {
        if pos + 1 != subgoals.len() {
            return Err(Problem::new(
                path,
                format!("plan.high_pddl[{pos}].discrete_action.action"),
                "NoOp before the end of the plan".into(),
            ));
        }
        return Ok(false);
    }
    subgoals.push(Subgoal {
        kind: SubgoalKind::NoOp,
        args: vec![],
        location: None,
        low: n_low..n_low,
    });
    Ok(true)
}

/// The scene set-up of the raw file.
fn scene(scene: RawScene) -> Scene {
    Scene {
        floor_plan: scene.floor_plan,
        scene_num: scene.scene_num,
        random_seed: scene.random_seed,
        init: InitPose {
            x: scene.init_action.x,
            y: scene.init_action.y,
            z: scene.init_action.z,
            rotation: scene.init_action.rotation,
            horizon: scene.init_action.horizon,
        },
        object_poses: scene
            .object_poses
            .into_iter()
            .map(|p| ObjectPose {
                object_name: p.object_name,
                position: [p.position.x, p.position.y, p.position.z],
                rotation: [p.rotation.x, p.rotation.y, p.rotation.z],
            })
            .collect(),
        object_toggles: scene
            .object_toggles
            .into_iter()
            .map(|t| (t.object_type, t.is_on))
            .collect(),
        dirty_and_empty: scene.dirty_and_empty.unwrap_or(false),
    }
}

fn low_step(
    low: RawLow,
    j: usize,
    n_subgoals: usize,
    previous_high: usize,
    path: &Path,
) -> Result<LowStep, Problem> {
    let problem = |field: String, message: String| Problem::new(path, field, message);
    let action = LowAction::from_alfred(&low.discrete_action.action)
        .ok()
        .filter(|&a| a != LowAction::Stop)
        .ok_or_else(|| {
            problem(
                format!("plan.low_actions[{j}].discrete_action.action"),
                format!("unknown low action name {:?}", low.discrete_action.action),
            )
        })?;
    if low.high_idx >= n_subgoals {
        return Err(problem(
            format!("plan.low_actions[{j}].high_idx"),
            format!(
                "is {}, but the plan has {n_subgoals} subgoals",
                low.high_idx
            ),
        ));
    }
    if low.high_idx < previous_high {
        return Err(problem(
            format!("plan.low_actions[{j}].high_idx"),
            format!(
                "is {}, after {previous_high}: low actions must follow subgoal order",
                low.high_idx
            ),
        ));
    }
    if action.is_interaction() && low.api_action.object_id.is_none() {
        return Err(problem(
            format!("plan.low_actions[{j}].api_action.objectId"),
            format!("is missing for interaction {}", action.alfred_name()),
        ));
    }
    if action == LowAction::Put && low.api_action.receptacle_object_id.is_none() {
        return Err(problem(
            format!("plan.low_actions[{j}].api_action.receptacleObjectId"),
            "is missing for PutObject".into(),
        ));
    }
    Ok(LowStep {
        action,
        high_idx: low.high_idx,
        object_id: low.api_action.object_id,
        receptacle_id: low.api_action.receptacle_object_id,
        bbox: low.discrete_action.args.bbox,
        point: low.discrete_action.args.point,
        mask_runs: low.discrete_action.args.mask,
    })
}

fn align(
    ann: RawAnn,
    a: usize,
    n_steps: usize,
    no_plan: bool,
) -> Result<Annotation, (String, String)> {
    let n = ann.high_descs.len();
    let text = TaskDescription {
        goal: ann.task_desc,
        instructions: ann.high_descs,
    };
    if no_plan {
        return Ok(Annotation {
            repeat_idx: a,
            text,
            subgoal_of: vec![],
            merged_last: false,
        });
    }
    if n == n_steps {
        Ok(Annotation {
            repeat_idx: a,
            text,
            subgoal_of: (0..n).collect(),
            merged_last: false,
        })
    } else if n + 1 == n_steps && n >= 1 {
        Ok(Annotation {
            repeat_idx: a,
            text,
            subgoal_of: (0..n).collect(),
            merged_last: true,
        })
    } else {
        Err((
            format!("turk_annotations.anns[{a}].high_descs"),
            format!("has {n} instructions for {n_steps} non-NoOp subgoals; annotation excluded"),
        ))
    }
}
