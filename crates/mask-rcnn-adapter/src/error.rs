//! The error type of the maskers.

use std::path::PathBuf;

use hacr_nn::NnError;

/// Why a masker could not answer.
#[derive(Debug, thiserror::Error)]
pub enum MaskerError {
    /// The detector command could not be started.
    #[error("cannot start detector {command:?}: {source}")]
    Spawn {
        /// The command line.
        command: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// Writing to or reading from the detector failed.
    #[error("detector {command:?}: {source}")]
    Io {
        /// The command line.
        command: String,
        /// The error.
        source: std::io::Error,
    },
    /// The detector closed its output (it exited or crashed) before answering.
    #[error("detector {command:?} closed its output before answering request {id}{status}")]
    Exited {
        /// The command line.
        command: String,
        /// The request left unanswered.
        id: u64,
        /// Its exit status, when it has exited.
        status: String,
    },
    /// A reply line that is not the protocol's JSON.
    #[error("detector {command:?}, reply to request {id}: {reason} (line: {line:?})")]
    Malformed {
        /// The command line.
        command: String,
        /// The request answered.
        id: u64,
        /// What is wrong, naming the field.
        reason: String,
        /// The start of the line.
        line: String,
    },
    /// The detector reported an error for a request.
    #[error("detector {command:?} failed on request {id}: {message}")]
    Detector {
        /// The command line.
        command: String,
        /// The request.
        id: u64,
        /// Its message.
        message: String,
    },
    /// A tensor operation of the learned masker failed.
    #[error("masker tensor error: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A masker checkpoint could not be written or read: missing, incomplete, of another
    /// component, or a tensor of another name or shape.
    #[error(transparent)]
    Checkpoint(#[from] NnError),
    /// A checkpoint's configuration is not one this build can load.
    #[error("{path}: {message}")]
    Config {
        /// The configuration file.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// Training data that does not fit the model (naming the sample or query).
    #[error("masker training: {0}")]
    Training(String),
    /// Training stopped at a non-finite loss.
    #[error("component {component}: loss {loss} at epoch {epoch}, step {step}")]
    NonFiniteLoss {
        /// The component trained.
        component: &'static str,
        /// The epoch, from 0.
        epoch: usize,
        /// The step in the epoch, from 0.
        step: usize,
        /// The loss.
        loss: f64,
    },
    /// The oracle masker was given an observation without ground-truth instances.
    #[error("the oracle masker needs the ground-truth instances of the view: an environment asked for them (SimEnvironment::with_instances) adds them to its observations")]
    NoInstances,
    /// A frame of another size than the masker was set up for.
    #[error("frame is {got}x{got} pixels, the masker works on {expected}x{expected}")]
    FrameSize {
        /// The size the masker expects.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A region given to the masker holds a cell outside its output grid.
    #[error("region {region} holds cell {cell}, the masker's output grid has {cells} cells")]
    RegionCell {
        /// The region's index among those given.
        region: usize,
        /// The cell index out of range.
        cell: usize,
        /// Cells of the output grid.
        cells: usize,
    },
}
