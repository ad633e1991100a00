//! What can go wrong in the navigation policy: tensors, checkpoints, features and bad input.

use std::path::PathBuf;

/// The navigation policy's error.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A checkpoint could not be written or read, naming the file.
    #[error(transparent)]
    Checkpoint(#[from] hacr_nn::NnError),
    /// The vocabulary could not be read or written.
    #[error(transparent)]
    Language(#[from] hacr_language::LanguageError),
    /// The feature cache could not be read.
    #[error(transparent)]
    Vision(#[from] hacr_vision::VisionError),
    /// A file that does not fit what it is used with (another vocabulary, another encoder),
    /// naming the file and what differs.
    #[error("{path}: {message}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// Input the master cannot use (no episodes, a sample of the wrong shape).
    #[error("{0}")]
    Invalid(String),
}
