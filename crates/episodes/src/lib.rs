//! Expert episodes as data: ALFRED's recorded experts replayed in their rebuilt floor plans, or
//! the expert planner in procedural episodes, walked state by state, and what the perception
//! levels make of them.
//!
//! The types that matter:
//! - [`Source`]: the episodes of an ALFRED split or of a procedural series, with
//!   [`Source::walk`] visiting every [`State`] of one episode (subgoal, action, its target,
//!   pose, and frames rendered on request). An episode that cannot be walked is a
//!   [`WalkError::Episode`]; every job lists such episodes as [`Skipped`] and counts them.
//! - [`AlfredData`]: an ALFRED root (or the embedded synthetic set) read split by split with
//!   [`Progress`], and its replicas, which a replicas [`Source`] walks.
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

pub mod dagger;
mod data;
mod error;
pub mod expert;
pub mod frames;
mod jobs;
pub mod masker;
pub mod nav_eval;
pub mod nav_jobs;
pub mod navigation;
pub mod perturb;
pub mod policies;
pub mod policy_jobs;
mod provenance;
pub mod samples;
pub mod snapshots;
mod source;
pub mod vision;

pub use data::AlfredData;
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
    /// A line to keep (the problems a split was read with, say); dropped unless a display
    /// shows it.
    fn note(&self, line: &str) {
        let _ = line;
    }
}

/// Progress nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn phase(&self, _: &str, _: u64) {}
    fn advance(&self, _: u64) {}
    fn message(&self, _: &str) {}
}

/// The percentage (a multiple of 10) a phase of `length` units reaches when its count moves
/// from `before` to `after`, if that passes a tenth (past the end counts as the end); `None`
/// for an empty phase. A display without a terminal prints a line at each.
pub fn tenth_passed(before: u64, after: u64, length: u64) -> Option<u64> {
    if length == 0 {
        return None;
    }
    let tenth = |p: u64| (p.min(length) * 10) / length;
    (tenth(after) > tenth(before)).then(|| tenth(after) * 10)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_come_once_per_tenth() {
        let printed: Vec<u64> = (0..250u64)
            .filter_map(|p| tenth_passed(p, p + 1, 250))
            .collect();
        assert_eq!(printed, (1..=10).map(|t| t * 10).collect::<Vec<_>>());
        // A jump over several tenths prints once, at the tenth reached; going past the end
        // counts as the end.
        assert_eq!(tenth_passed(3, 77, 100), Some(70));
        assert_eq!(tenth_passed(95, 140, 100), Some(100));
        assert_eq!(tenth_passed(100, 140, 100), None);
        assert_eq!(tenth_passed(0, 5, 0), None);
    }
}
