//! Shared vocabulary of hacr: ALFRED's actions, subgoals, object classes and tasks.
//!
//! The types that matter most:
//! - [`LowAction`]: the 12 ALFRED low-level actions plus the model-only `Stop`.
//! - [`SubgoalKind`]: the 8 subgoal types plus `NoOp`.
//! - [`ObjectClass`] and [`ObjectVocab`]: the one 119-class object vocabulary shared by the OEM,
//!   the interaction policies and the detector, with each class's ALFRED properties.
//! - [`Manifest`]: the metadata written beside every checkpoint.
//! - [`Environment`] and [`ObjectMasker`]: the traits a world and a detector implement, with the
//!   [`Observation`] a policy receives (an RGB frame, a typed [`ActionFailure`], and the
//!   ground-truth [`InstanceFrame`] only when asked for), the five-view [`Panorama`] in one
//!   [`View`] order, and the episode [`Budget`] an environment counts.
//!
//! ```
//! use hacr_types::{LowAction, ObjectClass, SubgoalKind};
//!
//! let action = LowAction::from_alfred("MoveAhead_25").unwrap();
//! assert!(action.is_navigation());
//! let mug = ObjectClass::from_name("Mug").unwrap();
//! assert!(mug.props().pickupable && mug.props().receptacle);
//! assert_eq!(SubgoalKind::from_alfred("HeatObject").unwrap(), SubgoalKind::Heat);
//! assert_eq!(hacr_types::object_id_class("Sink|-01.99|+01.14|-00.98|SinkBasin"), "SinkBasin");
//! ```
//!
//! This crate knows nothing of tensors, files or simulators.

mod action;
mod env;
mod error;
mod failure;
mod manifest;
mod mask;
mod masker;
mod object;
mod rng;
mod settings;
mod subgoal;
mod table;
mod task;

pub use action::{Action, InteractionTarget, LowAction, Pose};
pub use env::{
    false_colour, Budget, Environment, EpisodeBudget, EpisodeStatus, GoalProgress, InstanceFrame,
    Observation, Panorama, Picture, RgbFrame, Step, View, NO_INSTANCE,
};
pub use error::TypesError;
pub use failure::ActionFailure;
pub use manifest::{fnv1a_64, Manifest, MANIFEST_FORMAT_VERSION};
pub use mask::{Mask, FRAME_SIZE};
pub use masker::{ObjectMasker, ScoredMask};
pub use object::{
    object_id_class, ObjectClass, ObjectProps, ObjectVocab, MOVABLE_RECEPTACLES, N_OBJECT_CLASSES,
};
pub use rng::SeededRng;
pub use settings::with_settings;
pub use subgoal::SubgoalKind;
pub use table::{percent, Table};
pub use task::{PddlParams, TaskDescription, TaskType};
