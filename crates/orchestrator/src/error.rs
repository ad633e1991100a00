//! The orchestrator's errors: what stops an evaluation before or around its episodes (an
//! episode's own failure is an [`EndReason`](crate::EndReason), never an error).

use std::path::PathBuf;

/// Why an agent could not be assembled or an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum OrchestratorError {
    /// A bad option or combination of options.
    #[error("{0}")]
    Config(String),
    /// An option's value that does not read as one.
    #[error("give {expected}, not {value:?}")]
    Value {
        /// The value given.
        value: String,
        /// What the option takes, in words.
        expected: &'static str,
    },
    /// A level is missing from the run, or the levels do not fit together.
    #[error("{path}: {message}")]
    Level {
        /// The file or folder at fault.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An episode file that cannot be read, written or merged.
    #[error("{path}: {message}")]
    Episodes {
        /// The file.
        path: PathBuf,
        /// What is wrong (with the line, where one is).
        message: String,
    },
    /// An error of the episode source.
    #[error(transparent)]
    Source(#[from] hacr_episodes::EpisodeError),
}
