//! What can go wrong in an interaction policy: tensors, checkpoints, vision and bad input.

use std::path::PathBuf;

/// An interaction policy's error.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A checkpoint could not be written or read, naming the file.
    #[error(transparent)]
    Checkpoint(#[from] hacr_nn::NnError),
    /// The vocabulary could not be read or written.
    #[error(transparent)]
    Language(#[from] hacr_language::LanguageError),
    /// The visual encoder failed.
    #[error(transparent)]
    Vision(#[from] hacr_vision::VisionError),
    /// A checkpoint that does not fit what it is used with (another policy type, another
    /// encoder), naming the file and what differs.
    #[error("{path}: {message}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// Input the policy cannot use (an empty training set, a sample of the wrong shape).
    #[error("{0}")]
    Invalid(String),
}

pub(crate) fn invalid(message: impl Into<String>) -> PolicyError {
    PolicyError::Invalid(message.into())
}
