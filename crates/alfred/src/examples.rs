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

/// One example per GotoLocation of every aligned annotation whose next subgoal has an
/// interaction target with a class in the shared vocabulary.
///
/// Returns the examples and the number of subtasks left out because their target's class is
/// not in the vocabulary (or the plan has no subgoal after the GotoLocation).
pub fn oem_examples(trajectories: &[Trajectory]) -> (Vec<OemExample>, usize) {
    let mut out = Vec::new();
    let mut left_out = 0;
    for t in trajectories {
        let gotos: Vec<usize> = (0..t.subgoals.len())
            .filter(|&i| t.subgoals[i].kind == SubgoalKind::Goto)
            .collect();
        for ann in &t.annotations {
            // Instructions grouped by the subgoal they describe.
            for (j, &goto) in gotos.iter().enumerate() {
                let end = gotos.get(j + 1).copied().unwrap_or(t.subgoals.len());
                let text: Vec<&str> = ann
                    .subgoal_of
                    .iter()
                    .zip(&ann.text.instructions)
                    .filter(|(&s, _)| s >= goto && s < end)
                    .map(|(_, text)| text.trim())
                    .collect();
                let label = t
                    .first_interaction(goto + 1)
                    .and_then(|step| step.target_id())
                    .and_then(|id| ObjectClass::from_object_id(id).ok());
                match label {
                    Some(label) if !text.is_empty() => out.push(OemExample {
                        text: text.join(" "),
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
