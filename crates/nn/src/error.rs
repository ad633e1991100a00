//! The error type of this crate.

use std::path::PathBuf;

/// Errors of checkpoint files and optimizer state.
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
    /// Training curves that cannot be read or drawn.
    #[error("training curves {path}: {message}")]
    Curves {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
}
