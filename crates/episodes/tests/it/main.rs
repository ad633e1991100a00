//! Integration tests of hacr-episodes, one binary.

mod dagger;
mod frames;
mod masker;
mod navigation;
mod policies;
mod provenance;
mod samples;
mod vision;
mod walk;

use std::sync::{Arc, OnceLock};

use hacr_alfred::{AlfredRoot, LoadOptions};
use hacr_episodes::{Silent, Source};
use hacr_sim::Replicas;

/// Replicas of the project's own procedural episodes 0..10 of series 1, written as an ALFRED
/// root (episode 9 goes to `valid_seen`, the rest to `train`) and loaded back; built once for
/// the whole binary.
pub fn replicas() -> Arc<Replicas> {
    static REPLICAS: OnceLock<Arc<Replicas>> = OnceLock::new();
    Arc::clone(REPLICAS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let written =
            hacr_episodes::expert::write_procedural_root(dir.path(), 1, 10, 2, &Silent).unwrap();
        assert!(written.train > 0 && written.valid_seen > 0, "{written:?}");
        let root = AlfredRoot::open(dir.path()).unwrap();
        let splits = ["train", "valid_seen"].map(|split| {
            let data = root.load_split(split, LoadOptions::default()).unwrap();
            (split.to_string(), data.trajectories)
        });
        Arc::new(Replicas::new(splits))
    }))
}

/// The replica source of `split`.
pub fn replica_source(split: &str) -> Source {
    Source::replicas(replicas(), split).unwrap()
}
