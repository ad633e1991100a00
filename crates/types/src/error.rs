//! The error type of this crate.

/// A value that does not belong to one of ALFRED's vocabularies or to an option's names, or a
/// malformed mask.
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
    /// An option's value that is none of the names it takes.
    #[error("unknown {option} {name:?}: give {expected}")]
    UnknownOption {
        /// The option (`reading`, `sizes`, ...).
        option: &'static str,
        /// The name given.
        name: String,
        /// The names it takes, in words.
        expected: &'static str,
    },
    /// A `FIELD=VALUE` setting that cannot be applied, in words naming it.
    #[error("{0}")]
    Setting(String),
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

impl TypesError {
    /// The error of `name`, given to `option`, which takes the names `expected`.
    pub fn unknown_option(option: &'static str, name: &str, expected: &'static str) -> TypesError {
        TypesError::UnknownOption {
            option,
            name: name.to_string(),
            expected,
        }
    }
}
