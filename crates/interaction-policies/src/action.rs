//! The interaction policies' own output set: ALFRED's seven interaction actions and STOP, so no
//! navigation action or special token ever needs masking.

use hacr_types::{LowAction, SubgoalKind};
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

/// The previous-action input at an invocation's first step, when no action precedes it.
pub const START_INDEX: usize = POLICY_ACTIONS.len();

/// Rows of the previous-action embedding: every output and the start.
pub const PREVIOUS_ROWS: usize = POLICY_ACTIONS.len() + 1;

/// The head index of `action`; `None` for navigation actions.
pub fn action_index(action: LowAction) -> Option<usize> {
    POLICY_ACTIONS.iter().position(|&a| a == action)
}

/// Which subgoals a policy is trained on and answers for: one interaction type, or all seven
/// with one network (the paper's Table 2c comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PolicyKind {
    /// The policy of one interaction subgoal type.
    One(SubgoalKind),
    /// One policy for all seven types.
    Shared,
}

impl PolicyKind {
    /// The seven policies, in hacr's subgoal order.
    pub fn seven() -> Vec<PolicyKind> {
        SubgoalKind::INTERACTIONS
            .iter()
            .map(|&k| PolicyKind::One(k))
            .collect()
    }

    /// Whether this policy answers for subgoals of `kind`.
    pub fn covers(self, kind: SubgoalKind) -> bool {
        match self {
            PolicyKind::One(k) => k == kind,
            PolicyKind::Shared => SubgoalKind::INTERACTIONS.contains(&kind),
        }
    }

    /// The name used on the command line and in folder names: `pickup`, ..., `shared`.
    pub fn name(self) -> String {
        match self {
            PolicyKind::One(k) => k.short_name().to_ascii_lowercase(),
            PolicyKind::Shared => "shared".to_string(),
        }
    }

    /// The component name of its checkpoint folder: `subgoal-pickup`, ..., `subgoal-shared`.
    pub fn component(self) -> String {
        format!("subgoal-{}", self.name())
    }

    /// Parses a [`PolicyKind::name`] (any case).
    pub fn parse(name: &str) -> Option<PolicyKind> {
        let lower = name.to_ascii_lowercase();
        if lower == "shared" {
            return Some(PolicyKind::Shared);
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
        }
    }
}
