//! Problems found in ALFRED files, and the crate's error type.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

/// One problem in one file: which file, which field, what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// The file.
    pub file: PathBuf,
    /// The JSON path of the field, e.g. `plan.low_actions[3].discrete_action.action`
    /// (empty when the whole file is concerned).
    pub field: String,
    /// What is wrong, in lower case.
    pub message: String,
    /// True when the whole file was skipped, false when only an annotation was excluded.
    pub file_skipped: bool,
}

impl Problem {
    pub(crate) fn new(file: &Path, field: String, message: String) -> Problem {
        Problem {
            file: file.to_path_buf(),
            field,
            message,
            file_skipped: true,
        }
    }

    pub(crate) fn from_json(
        file: &Path,
        error: serde_path_to_error::Error<serde_json::Error>,
    ) -> Problem {
        let path = error.path().to_string();
        let inner = error.into_inner();
        let field = if path == "." || path == "?" {
            String::new()
        } else {
            path
        };
        let message = if inner.is_syntax() || inner.is_eof() {
            format!("invalid JSON: {inner}")
        } else {
            inner.to_string()
        };
        Problem::new(file, field, message)
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.message)
        } else {
            write!(
                f,
                "{}: field `{}`: {}",
                self.file.display(),
                self.field,
                self.message
            )
        }
    }
}

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum AlfredError {
    /// The folder has no `json_2.1.0`.
    #[error("{path} is not an ALFRED root: it has no json_2.1.0 folder")]
    NotARoot {
        /// The folder given.
        path: PathBuf,
    },
    /// The split folder is absent.
    #[error("split {split:?} is absent: no folder {path}")]
    MissingSplit {
        /// The split asked for.
        split: String,
        /// The folder looked for.
        path: PathBuf,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A problem in strict mode, or in a file that must be valid (the split file).
    #[error("{0}")]
    Invalid(Box<Problem>),
}

impl AlfredError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> AlfredError {
        AlfredError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
