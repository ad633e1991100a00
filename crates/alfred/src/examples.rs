//! Per-level training examples drawn from validated trajectories.

use hacr_types::{LowAction, ObjectClass, SubgoalKind};
use serde::Serialize;

use crate::Trajectory;

/// Where an example comes from: trajectory key, annotation and instruction (or subtask) index.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Source {
    /// [`Trajectory::key`].
    pub key: String,
    /// Annotation index (`repeat_idx`).
    pub repeat_idx: usize,
    /// Instruction index for PCC examples, subtask index for OEM examples.
    pub index: usize,
}

/// PCC example: one step-by-step instruction and the type of the subgoal it describes.
#[derive(Debug, Clone, Serialize)]
pub struct PccExample {
    /// The instruction text as written.
    pub text: String,
    /// The subgoal type (never `NoOp`).
    pub label: SubgoalKind,
    /// Where it comes from.
    pub source: Source,
}

/// OEM example: the language of one subtask and the class of its first interaction target.
#[derive(Debug, Clone, Serialize)]
pub struct OemExample {
    /// The instructions of the subtask joined by spaces: the GotoLocation instruction and the
    /// interaction instructions up to the next GotoLocation.
    pub text: String,
    /// Class of the first interaction target of the subgoal after the GotoLocation; for
    /// PutObject the receptacle.
    pub label: ObjectClass,
    /// Where it comes from (`index` = subtask index = GotoLocation count before it).
    pub source: Source,
}

/// Contiguous low actions of one subgoal, for the navigation and interaction levels.
#[derive(Debug, Clone, Serialize)]
pub struct Segment {
    /// [`Trajectory::key`].
    pub key: String,
    /// Subgoal index in the plan.
    pub subgoal: usize,
    /// Subgoal type.
    pub kind: SubgoalKind,
    /// The expert's actions.
    pub actions: Vec<LowAction>,
    /// Target class of each action (background for navigation actions).
    pub targets: Vec<ObjectClass>,
}

/// Every (instruction, subgoal type) pair of every aligned annotation.
pub fn pcc_examples(trajectories: &[Trajectory]) -> Vec<PccExample> {
    let mut out = Vec::new();
    for t in trajectories {
        for ann in &t.annotations {
            for (i, text) in ann.text.instructions.iter().enumerate() {
                let label = t.subgoals[ann.subgoal_of[i]].kind;
                out.push(PccExample {
                    text: text.clone(),
                    label,
                    source: Source {
                        key: t.key.clone(),
                        repeat_idx: ann.repeat_idx,
                        index: i,
                    },
                });
            }
        }
    }
    out
}

/// One subtask of a plan (hacr-model.md §4): a GotoLocation instruction and the interaction
/// instructions after it up to the next GotoLocation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subtask {
    /// The instructions it joins, as indices into the annotation's instructions.
    pub instructions: std::ops::Range<usize>,
    /// Whether it starts with a GotoLocation instruction; only a plan whose first instruction
    /// is not one has a subtask that does not, its first.
    pub navigates: bool,
    /// The instructions joined by spaces, each trimmed: what the OEM and the master read.
    pub text: String,
}

/// Cuts a plan's instructions into subtasks at each GotoLocation, given each instruction's
/// subgoal type: the ground truth in training, the PCC's prediction at inference. The one
/// definition both use, so a plan predicted right gives exactly the training texts.
pub fn subtasks(instructions: &[String], kinds: &[SubgoalKind]) -> Vec<Subtask> {
    let mut starts: Vec<usize> = (0..instructions.len().min(kinds.len()))
        .filter(|&i| kinds[i] == SubgoalKind::Goto)
        .collect();
    if starts.first() != Some(&0) && !instructions.is_empty() {
        starts.insert(0, 0);
    }
    starts
        .iter()
        .enumerate()
        .map(|(j, &start)| {
            let end = starts.get(j + 1).copied().unwrap_or(instructions.len());
            let text: Vec<&str> = instructions[start..end].iter().map(|t| t.trim()).collect();
            Subtask {
                instructions: start..end,
                navigates: kinds.get(start) == Some(&SubgoalKind::Goto),
                text: text.join(" "),
            }
        })
        .collect()
}

/// One example per GotoLocation instruction of every aligned annotation, its text the
/// [`subtasks`] of the annotation under the ground-truth plan, whose next subgoal has an
/// interaction target with a class in the shared vocabulary.
///
/// Returns the examples and the number of subtasks left out because their target's class is
/// not in the vocabulary (or the plan has no subgoal after the GotoLocation).
pub fn oem_examples(trajectories: &[Trajectory]) -> (Vec<OemExample>, usize) {
    let mut out = Vec::new();
    let mut left_out = 0;
    for t in trajectories {
        for ann in &t.annotations {
            let kinds: Vec<SubgoalKind> =
                ann.subgoal_of.iter().map(|&s| t.subgoals[s].kind).collect();
            let cuts = subtasks(&ann.text.instructions, &kinds);
            for (j, subtask) in cuts.iter().filter(|s| s.navigates).enumerate() {
                let goto = ann.subgoal_of[subtask.instructions.start];
                let label = t
                    .first_interaction(goto + 1)
                    .and_then(|step| step.target_id())
                    .and_then(|id| ObjectClass::from_object_id(id).ok());
                match label {
                    Some(label) if !subtask.text.is_empty() => out.push(OemExample {
                        text: subtask.text.clone(),
                        label,
                        source: Source {
                            key: t.key.clone(),
                            repeat_idx: ann.repeat_idx,
                            index: j,
                        },
                    }),
                    _ => left_out += 1,
                }
            }
        }
    }
    (out, left_out)
}

/// The low-action segment of every non-NoOp subgoal of a trajectory.
pub fn segments(t: &Trajectory) -> Vec<Segment> {
    t.subgoals
        .iter()
        .enumerate()
        .filter(|(_, s)| s.kind != SubgoalKind::NoOp)
        .map(|(i, s)| {
            let steps = &t.low_actions[s.low.clone()];
            Segment {
                key: t.key.clone(),
                subgoal: i,
                kind: s.kind,
                actions: steps.iter().map(|a| a.action).collect(),
                targets: steps
                    .iter()
                    .map(|a| {
                        a.target_id()
                            .and_then(|id| ObjectClass::from_object_id(id).ok())
                            .unwrap_or(ObjectClass::BACKGROUND)
                    })
                    .collect(),
            }
        })
        .collect()
}
