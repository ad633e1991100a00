//! The error type of this crate.

use std::path::PathBuf;

use hacr_mask_rcnn_adapter::MaskerError;
use hacr_nn::NnError;
use hacr_sim::ReplicaError;
use hacr_vision::VisionError;

/// Why episodes could not be had, walked or turned into samples and figures.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// An ALFRED root or split that cannot be read.
    #[error(transparent)]
    Alfred(#[from] hacr_alfred::AlfredError),
    /// The embedded synthetic data set could not be written to a temporary folder.
    #[error("writing the embedded data set: {0}")]
    Embedded(std::io::Error),
    /// A split the replicas do not have.
    #[error(transparent)]
    Replica(#[from] ReplicaError),
    /// One episode that cannot be walked, and why.
    #[error("episode {key}: {reason}")]
    NoEpisode {
        /// The episode's key.
        key: String,
        /// Why.
        reason: String,
    },
    /// "All episodes" of a procedural series, which has no end.
    #[error(
        "0 (all) episodes needs ALFRED trajectories (--alfred): a procedural series has no end"
    )]
    AllOfProcedural,
    /// A masker failed on a frame of an episode: a bug to report, not a miss to count.
    #[error("masking frames of {key}: {source}")]
    Masker {
        /// The episode's key.
        key: String,
        /// What failed.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A masker could not be loaded, trained or saved.
    #[error(transparent)]
    MaskerSetup(#[from] MaskerError),
    /// An interaction policy could not be trained, loaded or run.
    #[error(transparent)]
    Policy(#[from] hacr_interaction_policies::PolicyError),
    /// The navigation policy could not be trained, loaded or run.
    #[error(transparent)]
    Nav(#[from] hacr_master_policy::NavError),
    /// The visual encoder failed.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// A checkpoint or report could not be read or written.
    #[error(transparent)]
    Checkpoint(#[from] NnError),
    /// A manifest whose record of its training data cannot be read.
    #[error("{path}: training_data: {message}")]
    Provenance {
        /// The manifest.
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A request that cannot be met, in words (nothing to train on, a held-out set that would
    /// hold the scored frames, ...).
    #[error("{0}")]
    Invalid(String),
    /// Writing a picture or a file failed.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}
