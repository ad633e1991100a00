//! Why an action did nothing: the typed outcome every environment reports for a refused action.
//!
//! A failed action is a normal outcome, never an error: ALFRED counts it against the episode's
//! failure budget and the agent goes on. The reasons follow ALFRED's rules (alfred-facts.md §3);
//! each names the object it concerns by its ALFRED objectId.

use crate::LowAction;

/// Why an action did nothing.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ActionFailure {
    /// MoveAhead into a wall, furniture or outside the floor plan.
    #[error("blocked")]
    Blocked,
    /// LookUp or LookDown past the camera's range (-30..=60 degrees).
    #[error("camera pitch limit")]
    HorizonLimit,
    /// An interaction without a target, or a target on a navigation action.
    #[error("{0:?} needs an object target")]
    NoTarget(LowAction),
    /// A mask whose size is not the frame size the simulator renders for masks (300).
    #[error("a {0}x{0} mask; interaction masks are 300x300")]
    MaskSize(usize),
    /// The mask selects no interactable object (an empty mask included).
    #[error("the mask covers no interactable object")]
    MaskSelectsNothing,
    /// `Stop` is a model token, not a simulator action.
    #[error("Stop is not a simulator action")]
    Stop,
    /// No existing object has this id.
    #[error("no object {0}")]
    UnknownObject(String),
    /// Out of view, occluded, farther than 1.5 m or inside a closed receptacle.
    #[error("{0} is not visible")]
    NotVisible(String),
    /// The target is the object in hand.
    #[error("{0} is in hand")]
    TargetHeld(String),
    /// PickupObject on something that cannot be picked up.
    #[error("{0} cannot be picked up")]
    NotPickupable(String),
    /// PickupObject with something already in hand.
    #[error("the hand is full")]
    HandFull,
    /// PutObject or SliceObject with nothing in hand.
    #[error("the hand is empty")]
    HandEmpty,
    /// PutObject onto something that is not a receptacle.
    #[error("{0} is not a receptacle")]
    NotReceptacle(String),
    /// PutObject or PickupObject inside a closed openable receptacle.
    #[error("{0} is closed")]
    ReceptacleClosed(String),
    /// PutObject into something the held object itself holds.
    #[error("{0} is inside the held object")]
    InsideHeld(String),
    /// OpenObject or CloseObject on something that does not open.
    #[error("{0} does not open")]
    NotOpenable(String),
    /// OpenObject on an open object.
    #[error("{0} is already open")]
    AlreadyOpen(String),
    /// CloseObject on a closed object.
    #[error("{0} is already closed")]
    AlreadyClosed(String),
    /// A toggle on something without a switch.
    #[error("{0} has no switch")]
    NotToggleable(String),
    /// ToggleObjectOn on something already on.
    #[error("{0} is already on")]
    AlreadyOn(String),
    /// ToggleObjectOff on something already off.
    #[error("{0} is already off")]
    AlreadyOff(String),
    /// SliceObject on something that does not slice (slices included).
    #[error("{0} cannot be sliced")]
    NotSliceable(String),
    /// SliceObject without a knife (any class containing `Knife`) in hand.
    #[error("slicing needs a knife in hand")]
    NeedsKnife,
    /// A faucet turned on with no sink basin in view.
    #[error("no sink basin in view of {0}")]
    NoBasinInView(String),
}
