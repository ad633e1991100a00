//! The error type of this crate.

use std::path::PathBuf;

/// Errors of tensors, checkpoint files, optimizer state and the vocabularies saved beside
/// weights.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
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
    /// A checkpoint does not fit the model or the run.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong, naming the tensor or field.
        message: String,
    },
    /// A file that does not fit what it is used with (a vocabulary other than the one a model
    /// or a run was given, a model's vocabulary missing), naming the file and what differs.
    #[error("{path}: {message}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// A vocabulary file is malformed.
    #[error("{path}: bad vocabulary: {message}")]
    BadVocabulary {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Training curves that cannot be read or drawn.
    #[error("training curves {path}: {message}")]
    Curves {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
}
