//! High-level subgoal types.

use serde::{Deserialize, Serialize};

use crate::TypesError;

/// One of ALFRED's 8 subgoal types, or `NoOp`, which only marks the end of a plan.
///
/// The discriminant is the class index used by the PCC's 8-way head (`NoOp` is 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum SubgoalKind {
    /// `GotoLocation`: navigation.
    Goto,
    /// `PickupObject`.
    Pickup,
    /// `PutObject`.
    Put,
    /// `CoolObject` (fridge).
    Cool,
    /// `HeatObject` (microwave).
    Heat,
    /// `CleanObject` (sink and faucet).
    Clean,
    /// `SliceObject`.
    Slice,
    /// `ToggleObject` (lamp).
    Toggle,
    /// `NoOp`: end of plan, no instruction and no low actions.
    NoOp,
}

impl SubgoalKind {
    /// The 8 subgoal types a PCC predicts, in class-index order.
    pub const PREDICTED: [SubgoalKind; 8] = [
        SubgoalKind::Goto,
        SubgoalKind::Pickup,
        SubgoalKind::Put,
        SubgoalKind::Cool,
        SubgoalKind::Heat,
        SubgoalKind::Clean,
        SubgoalKind::Slice,
        SubgoalKind::Toggle,
    ];

    /// The seven interaction subgoals, one per interaction policy.
    pub const INTERACTIONS: [SubgoalKind; 7] = [
        SubgoalKind::Pickup,
        SubgoalKind::Put,
        SubgoalKind::Cool,
        SubgoalKind::Heat,
        SubgoalKind::Clean,
        SubgoalKind::Slice,
        SubgoalKind::Toggle,
    ];

    /// The name in `plan.high_pddl[*].discrete_action.action`.
    pub fn alfred_name(self) -> &'static str {
        match self {
            SubgoalKind::Goto => "GotoLocation",
            SubgoalKind::Pickup => "PickupObject",
            SubgoalKind::Put => "PutObject",
            SubgoalKind::Cool => "CoolObject",
            SubgoalKind::Heat => "HeatObject",
            SubgoalKind::Clean => "CleanObject",
            SubgoalKind::Slice => "SliceObject",
            SubgoalKind::Toggle => "ToggleObject",
            SubgoalKind::NoOp => "NoOp",
        }
    }

    /// The short name hacr's tables and command lines use: `Goto`, `Pickup`, ..., `NoOp`.
    pub fn short_name(self) -> &'static str {
        match self {
            SubgoalKind::Goto => "Goto",
            SubgoalKind::Pickup => "Pickup",
            SubgoalKind::Put => "Put",
            SubgoalKind::Cool => "Cool",
            SubgoalKind::Heat => "Heat",
            SubgoalKind::Clean => "Clean",
            SubgoalKind::Slice => "Slice",
            SubgoalKind::Toggle => "Toggle",
            SubgoalKind::NoOp => "NoOp",
        }
    }

    /// Parses a high-level action name.
    pub fn from_alfred(name: &str) -> Result<SubgoalKind, TypesError> {
        SubgoalKind::PREDICTED
            .into_iter()
            .chain([SubgoalKind::NoOp])
            .find(|k| k.alfred_name() == name)
            .ok_or_else(|| TypesError::UnknownName {
                vocabulary: "subgoal",
                name: name.to_string(),
            })
    }

    /// The class index (0..8 for the predicted types, 8 for `NoOp`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The subgoal of a class index of the 8-way head.
    pub fn from_index(index: usize) -> Option<SubgoalKind> {
        SubgoalKind::PREDICTED.get(index).copied()
    }

    /// True for the seven interaction subgoals.
    pub fn is_interaction(self) -> bool {
        !matches!(self, SubgoalKind::Goto | SubgoalKind::NoOp)
    }
}
