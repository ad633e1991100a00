//! The manifest written beside every checkpoint.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The manifest format this build writes and reads.
pub const MANIFEST_FORMAT_VERSION: u32 = 1;

/// `<run>/<component>/manifest.json`: what a checkpoint is and what it was trained on.
///
/// Loading a checkpoint checks `component`, `format_version` and `vocab_hash` before any tensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The component, e.g. `pcc` or `oem`; also the tensor-name prefix in `model.safetensors`.
    pub component: String,
    /// [`MANIFEST_FORMAT_VERSION`] at writing time.
    pub format_version: u32,
    /// FNV-1a hash of the word vocabulary (see [`fnv1a_64`]), as 16 hex digits.
    pub vocab_hash: String,
    /// What the component was trained on (root, split, counts, seed, epochs).
    pub training_data: BTreeMap<String, serde_json::Value>,
    /// Metrics measured at the end of training.
    pub metrics: BTreeMap<String, f64>,
    /// The hacr version that wrote it.
    pub hacr_version: String,
}

impl Manifest {
    /// The manifest of `component` written by this build (format and version filled in);
    /// `vocab_hash` is empty for a component that reads no text.
    pub fn new(
        component: &str,
        vocab_hash: String,
        training_data: BTreeMap<String, serde_json::Value>,
        metrics: BTreeMap<String, f64>,
    ) -> Manifest {
        Manifest {
            component: component.to_string(),
            format_version: MANIFEST_FORMAT_VERSION,
            vocab_hash,
            training_data,
            metrics,
            hacr_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// The 64-bit FNV-1a hash of a byte string, used to identify vocabularies.
pub fn fnv1a_64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    hash
}
