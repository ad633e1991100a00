//! What can go wrong in an interaction policy: tensors and checkpoints, vision, a checkpoint
//! that does not fit, and bad input.

use std::path::PathBuf;

use hacr_nn::NnError;

/// An interaction policy's error.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// A tensor operation, a checkpoint or a vocabulary file failed (hacr-nn's error, which names
    /// the file).
    #[error(transparent)]
    Nn(NnError),
    /// The visual encoder failed.
    #[error(transparent)]
    Vision(#[from] hacr_vision::VisionError),
    /// A checkpoint that does not fit what it is used with (another policy type, another
    /// vocabulary, none at all, another encoder), naming the file and what differs.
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

/// hacr-nn's mismatches (a vocabulary missing, or not the model's) are this crate's
/// [`PolicyError::Mismatch`], so every checkpoint that does not fit is the one variant.
impl From<NnError> for PolicyError {
    fn from(e: NnError) -> PolicyError {
        match e {
            NnError::Mismatch { path, message } => PolicyError::Mismatch { path, message },
            e => PolicyError::Nn(e),
        }
    }
}

impl From<candle_core::Error> for PolicyError {
    fn from(e: candle_core::Error) -> PolicyError {
        PolicyError::Nn(NnError::Candle(e))
    }
}

pub(crate) fn invalid(message: impl Into<String>) -> PolicyError {
    PolicyError::Invalid(message.into())
}
