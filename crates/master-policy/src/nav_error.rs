//! What can go wrong in the navigation policy: tensors and checkpoints, features and bad
//! input.

use hacr_nn::NnError;

/// The navigation policy's error.
#[derive(Debug, thiserror::Error)]
pub enum NavError {
    /// A tensor operation, a checkpoint or a vocabulary file failed, or a checkpoint does not fit
    /// (hacr-nn's error, which names the file and what differs).
    #[error(transparent)]
    Nn(#[from] NnError),
    /// The feature cache could not be read.
    #[error(transparent)]
    Vision(#[from] hacr_vision::VisionError),
    /// Input the master cannot use (no episodes, a sample of the wrong shape).
    #[error("{0}")]
    Invalid(String),
}

impl From<candle_core::Error> for NavError {
    fn from(e: candle_core::Error) -> NavError {
        NavError::Nn(NnError::Candle(e))
    }
}
