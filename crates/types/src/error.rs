//! The error type of this crate.

/// A value that does not belong to one of ALFRED's vocabularies, or a malformed mask.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TypesError {
    /// A name that is not in the named vocabulary.
    #[error("unknown {vocabulary} name {name:?}")]
    UnknownName {
        /// Which vocabulary was searched (`low action`, `subgoal`, `object class`, `task type`).
        vocabulary: &'static str,
        /// The name that was not found.
        name: String,
    },
    /// A run-length mask whose runs leave the 300x300 frame.
    #[error("mask run [{start}, {length}] leaves the {size}x{size} frame")]
    MaskOutOfFrame {
        /// First pixel of the run.
        start: usize,
        /// Run length.
        length: usize,
        /// Frame side.
        size: usize,
    },
}
