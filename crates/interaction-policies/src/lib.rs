//! HACR's interaction policies (paper §3.3, hacr-model.md §9): seven policies, Pickup, Put,
//! Cool, Heat, Clean, Slice and Toggle, each with its own weights, that take over from the
//! master at MANIPULATE and act until STOP on the subgoal's own instruction and the ego view.
//!
//! The types that matter:
//! - [`PolicyNet`] and [`PolicyConfig`]: the word encoder (hacr-language's fused BiLSTM), one
//!   stream (`mcr_parity`) or two (`paper`: action and perception modules) of language attention,
//!   VL-Ground over the frozen encoder's `channels x 7 x 7` features and an LSTM cell, an action
//!   head over [`POLICY_ACTIONS`] (the interaction actions and STOP) and a class head over the
//!   119 object classes.
//! - [`PolicyModel`]: weights and vocabulary; [`PolicyModel::train_into`] trains on
//!   [`PolicySample`]s (expert runs, teacher-forced, per-trajectory channel shuffle) into a
//!   resumable checkpoint folder, [`PolicyModel::load`] reads one back, checked.
//! - [`InteractionPolicy`]: what the orchestrator calls (`reset` per invocation, then an
//!   observation in, a [`PolicyStep`] out), implemented by [`LearnedPolicy`] and by
//!   [`ExpertReplay`], the expert's own steps.
//!
//! ```
//! use hacr_interaction_policies::{action_index, PolicyKind, POLICY_ACTIONS, STOP_INDEX};
//! use hacr_types::{LowAction, SubgoalKind};
//!
//! assert_eq!(POLICY_ACTIONS.len(), 8);
//! assert_eq!(action_index(LowAction::Stop), Some(STOP_INDEX));
//! assert_eq!(action_index(LowAction::MoveAhead), None);
//! assert_eq!(PolicyKind::parse("heat"), Some(PolicyKind::One(SubgoalKind::Heat)));
//! assert_eq!(PolicyKind::One(SubgoalKind::Heat).component(), "subgoal-heat");
//! // The flat baseline answers over every low action, STOP last.
//! assert_eq!(PolicyKind::Flat.actions().len(), 13);
//! assert_eq!(PolicyKind::Flat.action_index(LowAction::MoveAhead), Some(7));
//! assert_eq!(PolicyKind::Flat.stop_index(), 12);
//! ```
//!
//! This crate knows nothing of the simulator: frames come in as observations, and the samples
//! are built by hacr-episodes.

mod action;
mod bench;
mod config;
mod error;
mod network;
mod policy;
mod train;

pub use action::{
    action_index, flat_text, PolicyKind, FLAT_ACTIONS, POLICY_ACTIONS, PREVIOUS_ROWS, START_INDEX,
    STOP_INDEX,
};
pub use bench::{bench_policies, resident_bytes, PolicyBench};
pub use config::{PolicyConfig, Preset, Sizes};
pub use error::PolicyError;
pub use network::{DecoderState, Dropout, PolicyNet, StepOutput};
pub use policy::{ExpertReplay, InteractionPolicy, Invocation, LearnedPolicy, PolicyStep};
pub use train::{
    in_hand_after, PolicyEpoch, PolicyModel, PolicySample, PolicyTrainConfig, RunFrames, VOCAB_FILE,
};
