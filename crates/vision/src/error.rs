//! The error type of this crate.

use std::path::PathBuf;

/// Errors of the vision crate: tensors, weights files, checkpoints, caches and training.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// A tensor operation failed.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
    /// A checkpoint could not be written or read, or does not fit.
    #[error(transparent)]
    Checkpoint(#[from] hacr_nn::NnError),
    /// A weights file does not fit the network; names the file and the tensor.
    #[error("weights {path}: {message}")]
    Weights {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the tensor.
        message: String,
    },
    /// A feature cache is unreadable or belongs to another configuration.
    #[error("feature cache {path}: {message}")]
    Cache {
        /// The cache folder or shard.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A frame has a size the encoder cannot take.
    #[error("frame of {got}x{got} pixels: the encoder needs at least {min}x{min}")]
    FrameSize {
        /// The smallest side accepted.
        min: usize,
        /// The side given.
        got: usize,
    },
    /// Training failed: no samples, or a non-finite loss (named with its epoch and step).
    #[error("{0}")]
    Training(String),
}
