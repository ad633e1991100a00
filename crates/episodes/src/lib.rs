//! Expert episodes as data: ALFRED's recorded experts replayed in their rebuilt floor plans, or
//! the expert planner in procedural episodes, walked state by state, and what the perception
//! levels make of them.
//!
//! The types that matter:
//! - [`Source`]: the episodes of an ALFRED split or of a procedural series, with
//!   [`Source::walk`] visiting every [`State`] of one episode (subgoal, action, its target,
//!   pose, and frames rendered on request). An episode that cannot be walked is a
//!   [`WalkError::Episode`]; every job lists such episodes as [`Skipped`] and counts them.
//! - [`samples`]: the segmenter's, region classifier's, encoder's and probe's training sets.
//! - [`masker`]: training the segmenter and the region classifier, and scoring any
//!   [`ObjectMasker`](hacr_types::ObjectMasker) at the experts' interactions.
//! - [`vision`]: pre-training the encoder, its held-out and probe figures, the feature cache.
//! - [`navigation`]: the navigation policy's labelled episodes; [`nav_eval`]: ALFRED's
//!   GotoLocation subgoal evaluation of a navigator; [`nav_jobs`]: training a run's master
//!   and loading it back.
//! - [`frames`]: the five views of a state rendered at the side the encoder reads, and the
//!   benchmark of that path against the first one.
//! - [`expert`]: replay fidelity of ALFRED's experts and the planner's own scores.
//! - [`TrainedOn`]: what a component was trained on, read back typed from its manifest.
//!
//! ```
//! use hacr_episodes::Source;
//!
//! // Procedural episode 3 of series 7, solved by the expert planner.
//! let source = Source::procedural(7);
//! let mut interactions = 0;
//! let states = source
//!     .walk(3, |state| {
//!         interactions += usize::from(state.interaction.is_some());
//!         Ok::<(), std::convert::Infallible>(())
//!     })
//!     .unwrap();
//! assert!(states > interactions && interactions > 0);
//! ```
//!
//! This crate knows nothing of the models' internals: it walks episodes and hands frames to the
//! level crates' own sample types and evaluations.

mod error;
pub mod expert;
pub mod frames;
mod jobs;
pub mod masker;
pub mod nav_eval;
pub mod nav_jobs;
pub mod navigation;
pub mod policies;
pub mod policy_jobs;
mod provenance;
pub mod samples;
pub mod snapshots;
mod source;
pub mod vision;

pub use error::EpisodeError;
pub use provenance::{held_out_pool, region_trajectories, unseen_of, InitialisedFrom, TrainedOn};
pub use source::{
    resumed_line, skipped_lines, spread_over, EpisodeInfo, Interaction, Skipped, Source, State,
    WalkError, PROCEDURAL_ANNOTATIONS,
};

/// How a long job reports its progress: phases of known length, advanced as work is done.
/// Called from worker threads.
pub trait Progress: Sync {
    /// A new phase of `length` units of work begins.
    fn phase(&self, name: &str, length: u64);
    /// `n` more units are done.
    fn advance(&self, n: u64);
    /// A line beside the bar (the loss of a training step, say).
    fn message(&self, message: &str);
}

/// Progress nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn phase(&self, _: &str, _: u64) {}
    fn advance(&self, _: u64) {}
    fn message(&self, _: &str) {}
}
