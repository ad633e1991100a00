//! Integration tests of hacr-alfred, one binary.

mod examples;
mod fixtures;
mod malformed;
mod subtasks;
mod synthetic;

use std::path::{Path, PathBuf};

/// The hand-written fixture root.
pub fn mini_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/alfred-mini")
}
