//! The error type of this crate.

use std::path::PathBuf;

/// Errors of the language crate: tensors, files, checkpoints and training.
#[derive(Debug, thiserror::Error)]
pub enum LanguageError {
    /// A tensor operation failed.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
    /// A file could not be read or written.
    #[error("cannot access {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A JSON file is malformed.
    #[error("{path}: invalid JSON: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A vocabulary file is malformed.
    #[error("{path}: bad vocabulary: {message}")]
    BadVocab {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint does not fit the model or the run.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong, naming the tensor or field.
        message: String,
    },
    /// Training produced a NaN or infinite loss.
    #[error("{component}: non-finite loss {loss} at step {step} (epoch {epoch})")]
    NonFinite {
        /// The component being trained.
        component: String,
        /// Epoch (from 1).
        epoch: usize,
        /// Optimizer step (from 1).
        step: usize,
        /// The loss value.
        loss: f32,
    },
    /// Training was given no examples.
    #[error("{component}: no training examples")]
    NoExamples {
        /// The component being trained.
        component: String,
    },
}

impl From<hacr_nn::NnError> for LanguageError {
    fn from(e: hacr_nn::NnError) -> LanguageError {
        match e {
            hacr_nn::NnError::Candle(e) => LanguageError::Candle(e),
            hacr_nn::NnError::Io { path, source } => LanguageError::Io { path, source },
            hacr_nn::NnError::Json { path, source } => LanguageError::Json { path, source },
            hacr_nn::NnError::BadVocabulary { path, message } => {
                LanguageError::BadVocab { path, message }
            }
            hacr_nn::NnError::Checkpoint { path, message }
            | hacr_nn::NnError::Mismatch { path, message }
            | hacr_nn::NnError::Curves { path, message } => {
                LanguageError::Checkpoint { path, message }
            }
        }
    }
}
