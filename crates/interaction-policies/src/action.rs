//! The interaction policies' own output set: ALFRED's seven interaction actions and STOP, so no
//! navigation action or special token ever needs masking. The flat baseline's network answers
//! over every low action instead ([`FLAT_ACTIONS`]).

use hacr_types::{LowAction, SubgoalKind, TaskDescription};
use serde::{Deserialize, Serialize};

/// The action head's classes in index order: the interaction actions (`A_m`, Slice included)
/// and STOP last.
pub const POLICY_ACTIONS: [LowAction; 8] = [
    LowAction::Open,
    LowAction::Close,
    LowAction::Pickup,
    LowAction::Put,
    LowAction::ToggleOn,
    LowAction::ToggleOff,
    LowAction::Slice,
    LowAction::Stop,
];

/// Index of STOP in [`POLICY_ACTIONS`].
pub const STOP_INDEX: usize = 7;

/// The flat baseline's action head (the paper's Table 2b): the interaction actions in
/// [`POLICY_ACTIONS`]' order, then ALFRED's five navigation actions, STOP last.
pub const FLAT_ACTIONS: [LowAction; 13] = [
    LowAction::Open,
    LowAction::Close,
    LowAction::Pickup,
    LowAction::Put,
    LowAction::ToggleOn,
    LowAction::ToggleOff,
    LowAction::Slice,
    LowAction::MoveAhead,
    LowAction::RotateLeft,
    LowAction::RotateRight,
    LowAction::LookUp,
    LowAction::LookDown,
    LowAction::Stop,
];

/// The text the flat baseline reads: the goal sentence, then every step-by-step instruction in
/// order, as one sequence ("all instructions concatenated", hacr-model.md §15).
pub fn flat_text(description: &TaskDescription) -> String {
    let mut text = description.goal.trim().to_string();
    for instruction in &description.instructions {
        if !text.is_empty() {
            text.push(' ');
        }
        text.push_str(instruction.trim());
    }
    text
}

/// The previous-action input at an invocation's first step, when no action precedes it.
pub const START_INDEX: usize = POLICY_ACTIONS.len();

/// Rows of the previous-action embedding: every output and the start.
pub const PREVIOUS_ROWS: usize = POLICY_ACTIONS.len() + 1;

/// The head index of `action`; `None` for navigation actions.
pub fn action_index(action: LowAction) -> Option<usize> {
    POLICY_ACTIONS.iter().position(|&a| a == action)
}

/// Which subgoals a policy is trained on and answers for: one interaction type, all seven with
/// one network (the paper's Table 2c comparison), or the whole episode, navigation included
/// (the flat baseline of Table 2b).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PolicyKind {
    /// The policy of one interaction subgoal type.
    One(SubgoalKind),
    /// One policy for all seven types.
    Shared,
    /// One network that acts the whole episode from the concatenated instructions, over
    /// [`FLAT_ACTIONS`]: no PCC, no master, no subtasks.
    Flat,
}

impl PolicyKind {
    /// The seven policies, in hacr's subgoal order.
    pub fn seven() -> Vec<PolicyKind> {
        SubgoalKind::INTERACTIONS
            .iter()
            .map(|&k| PolicyKind::One(k))
            .collect()
    }

    /// Whether this policy answers for interaction subgoals of `kind` (the flat policy answers
    /// for none: it runs whole episodes).
    pub fn covers(self, kind: SubgoalKind) -> bool {
        match self {
            PolicyKind::One(k) => k == kind,
            PolicyKind::Shared => SubgoalKind::INTERACTIONS.contains(&kind),
            PolicyKind::Flat => false,
        }
    }

    /// The action head's classes in index order, STOP last.
    pub fn actions(self) -> &'static [LowAction] {
        match self {
            PolicyKind::Flat => &FLAT_ACTIONS,
            _ => &POLICY_ACTIONS,
        }
    }

    /// The head index of `action`; `None` for an action outside [`PolicyKind::actions`].
    pub fn action_index(self, action: LowAction) -> Option<usize> {
        self.actions().iter().position(|&a| a == action)
    }

    /// Index of STOP in [`PolicyKind::actions`].
    pub fn stop_index(self) -> usize {
        self.actions().len() - 1
    }

    /// The previous-action input at the first step, when no action precedes it.
    pub fn start_index(self) -> usize {
        self.actions().len()
    }

    /// The name used on the command line and in folder names: `pickup`, ..., `shared`, `flat`.
    pub fn name(self) -> String {
        match self {
            PolicyKind::One(k) => k.short_name().to_ascii_lowercase(),
            PolicyKind::Shared => "shared".to_string(),
            PolicyKind::Flat => "flat".to_string(),
        }
    }

    /// The component name of its checkpoint folder: `subgoal-pickup`, ..., `subgoal-shared`.
    pub fn component(self) -> String {
        format!("subgoal-{}", self.name())
    }

    /// Parses a [`PolicyKind::name`] (any case).
    pub fn parse(name: &str) -> Option<PolicyKind> {
        let lower = name.to_ascii_lowercase();
        match lower.as_str() {
            "shared" => return Some(PolicyKind::Shared),
            "flat" => return Some(PolicyKind::Flat),
            _ => {}
        }
        SubgoalKind::INTERACTIONS
            .iter()
            .find(|k| k.short_name().eq_ignore_ascii_case(&lower))
            .map(|&k| PolicyKind::One(k))
    }
}

impl std::fmt::Display for PolicyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolicyKind::One(k) => write!(f, "{}", k.short_name()),
            PolicyKind::Shared => write!(f, "Shared"),
            PolicyKind::Flat => write!(f, "Flat"),
        }
    }
}
