//! Low-level actions, interaction targets and the agent pose.

use serde::{Deserialize, Serialize};

use crate::{Mask, TypesError};

/// One of ALFRED's 12 low-level actions, or the model-only `Stop` token.
///
/// The discriminants are hacr's own fixed order (ALFRED builds its vocabulary in first-seen order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LowAction {
    /// `MoveAhead_25`: 0.25 m along the facing direction.
    MoveAhead,
    /// `RotateLeft_90`.
    RotateLeft,
    /// `RotateRight_90`.
    RotateRight,
    /// `LookUp_15`: horizon -15 degrees.
    LookUp,
    /// `LookDown_15`: horizon +15 degrees.
    LookDown,
    /// `PickupObject`.
    Pickup,
    /// `PutObject`: puts the held object into the masked receptacle.
    Put,
    /// `OpenObject`.
    Open,
    /// `CloseObject`.
    Close,
    /// `ToggleObjectOn`.
    ToggleOn,
    /// `ToggleObjectOff`.
    ToggleOff,
    /// `SliceObject`: needs a held knife.
    Slice,
    /// `<<stop>>`: ends the episode (or a subgoal policy) without reaching the simulator.
    Stop,
}

impl LowAction {
    /// All 13 values in index order.
    pub const ALL: [LowAction; 13] = [
        LowAction::MoveAhead,
        LowAction::RotateLeft,
        LowAction::RotateRight,
        LowAction::LookUp,
        LowAction::LookDown,
        LowAction::Pickup,
        LowAction::Put,
        LowAction::Open,
        LowAction::Close,
        LowAction::ToggleOn,
        LowAction::ToggleOff,
        LowAction::Slice,
        LowAction::Stop,
    ];

    /// The five navigation actions (ALFRED's `A_n`).
    pub const NAVIGATION: [LowAction; 5] = [
        LowAction::MoveAhead,
        LowAction::RotateLeft,
        LowAction::RotateRight,
        LowAction::LookUp,
        LowAction::LookDown,
    ];

    /// The name ALFRED records in `discrete_action.action` (`<<stop>>` for `Stop`).
    pub fn alfred_name(self) -> &'static str {
        match self {
            LowAction::MoveAhead => "MoveAhead_25",
            LowAction::RotateLeft => "RotateLeft_90",
            LowAction::RotateRight => "RotateRight_90",
            LowAction::LookUp => "LookUp_15",
            LowAction::LookDown => "LookDown_15",
            LowAction::Pickup => "PickupObject",
            LowAction::Put => "PutObject",
            LowAction::Open => "OpenObject",
            LowAction::Close => "CloseObject",
            LowAction::ToggleOn => "ToggleObjectOn",
            LowAction::ToggleOff => "ToggleObjectOff",
            LowAction::Slice => "SliceObject",
            LowAction::Stop => "<<stop>>",
        }
    }

    /// Parses a `discrete_action.action` name.
    pub fn from_alfred(name: &str) -> Result<LowAction, TypesError> {
        LowAction::ALL
            .into_iter()
            .find(|a| a.alfred_name() == name)
            .ok_or_else(|| TypesError::UnknownName {
                vocabulary: "low action",
                name: name.to_string(),
            })
    }

    /// The index of this action in [`LowAction::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// True for the five navigation actions.
    pub fn is_navigation(self) -> bool {
        self.index() <= LowAction::LookDown.index()
    }

    /// True for the seven interaction actions; these carry a mask or an objectId.
    pub fn is_interaction(self) -> bool {
        !self.is_navigation() && self != LowAction::Stop
    }
}

/// What an interaction action is aimed at.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum InteractionTarget {
    /// A 300x300 mask, resolved to an object by ALFRED's IoU rule.
    Mask(Mask),
    /// An explicit ALFRED objectId, for experts and tests.
    ObjectId(String),
}

/// An action as sent to an environment: navigation actions have no target.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Action {
    /// Which action.
    pub kind: LowAction,
    /// The target of an interaction; `None` for navigation and `Stop`.
    pub target: Option<InteractionTarget>,
}

impl Action {
    /// A navigation action or `Stop`.
    pub fn plain(kind: LowAction) -> Action {
        Action { kind, target: None }
    }

    /// An interaction aimed at an explicit objectId.
    pub fn on_object(kind: LowAction, object_id: impl Into<String>) -> Action {
        Action {
            kind,
            target: Some(InteractionTarget::ObjectId(object_id.into())),
        }
    }
}

/// The agent's pose on ALFRED's 0.25 m grid.
///
/// `rotation` is the yaw in degrees (0, 90, 180 or 270; 0 faces +z, 90 faces +x) and `horizon`
/// the camera pitch in degrees (positive looks down, valid range -30..=60).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Pose {
    /// Grid column: x = 0.25 * gx metres.
    pub gx: i32,
    /// Grid row: z = 0.25 * gz metres.
    pub gz: i32,
    /// Yaw in degrees.
    pub rotation: i32,
    /// Camera pitch in degrees.
    pub horizon: i32,
}

impl Pose {
    /// Grid step in metres.
    pub const GRID: f64 = 0.25;

    /// The pose after one navigation action, ignoring obstacles and the horizon limits.
    pub fn after(self, action: LowAction) -> Pose {
        let mut pose = self;
        match action {
            LowAction::MoveAhead => match self.rotation.rem_euclid(360) {
                0 => pose.gz += 1,
                90 => pose.gx += 1,
                180 => pose.gz -= 1,
                _ => pose.gx -= 1,
            },
            LowAction::RotateLeft => pose.rotation = (self.rotation + 270) % 360,
            LowAction::RotateRight => pose.rotation = (self.rotation + 90) % 360,
            LowAction::LookUp => pose.horizon -= 15,
            LowAction::LookDown => pose.horizon += 15,
            _ => {}
        }
        pose
    }
}
