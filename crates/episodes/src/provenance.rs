//! What a perception component was trained on, recorded in its manifest and read back typed,
//! so later steps leave those episodes out: the region classifier trains on trajectories its
//! segmenter did not see, and `--held-out` scores on trajectories neither saw.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::{spread_over, EpisodeError, Source};

/// The episodes a component was trained on, as its manifest's `training_data` records them
/// (beside other fields, which this ignores).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedOn {
    /// The episodes' source ([`Source::describe`]).
    pub source: String,
    /// How many episodes: spread evenly over the source ([`Source::spread`]); for a region
    /// classifier, over the trajectories its segmenter did not see.
    pub episodes: usize,
    /// The run whose weights training started from, and what that was trained on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initialised_from: Option<InitialisedFrom>,
}

/// The checkpoint a run started from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialisedFrom {
    /// Its folder.
    pub path: PathBuf,
    /// What it was trained on.
    pub training_data: Box<TrainedOn>,
}

impl TrainedOn {
    /// Reads the record from the manifest of the checkpoint folder `dir` of `component`.
    pub fn read(dir: &Path, component: &str) -> Result<TrainedOn, EpisodeError> {
        let manifest = hacr_nn::checkpoint::read_manifest(dir, component, None)?;
        let data = Value::Object(manifest.training_data.into_iter().collect());
        serde_json::from_value(data).map_err(|e| EpisodeError::Provenance {
            path: dir.join(hacr_nn::checkpoint::MANIFEST_FILE),
            message: e.to_string(),
        })
    }

    /// The record as a manifest's `training_data`, with `extra` fields beside it.
    pub fn training_data(
        &self,
        extra: impl IntoIterator<Item = (&'static str, Value)>,
    ) -> BTreeMap<String, Value> {
        let mut data: BTreeMap<String, Value> = match serde_json::to_value(self) {
            Ok(Value::Object(map)) => map.into_iter().collect(),
            _ => BTreeMap::new(),
        };
        data.extend(extra.into_iter().map(|(k, v)| (k.to_string(), v)));
        data
    }

    /// The episodes of `source` this record and the runs it started from cover, sorted (none
    /// for a procedural source, whose series are told apart by their seeds).
    pub fn episodes_of(&self, source: &Source) -> Result<Vec<usize>, EpisodeError> {
        let mut seen = Vec::new();
        let mut record = Some(self);
        while let Some(r) = record {
            if source.is_alfred() && r.source == source.describe() {
                seen.extend(source.spread(r.episodes)?);
            }
            record = r
                .initialised_from
                .as_ref()
                .map(|i| i.training_data.as_ref());
        }
        seen.sort_unstable();
        seen.dedup();
        Ok(seen)
    }
}

/// The indices below `all` not in the sorted `seen`.
pub fn unseen_of(all: usize, seen: &[usize]) -> Vec<usize> {
    (0..all)
        .filter(|k| seen.binary_search(k).is_err())
        .collect()
}

/// The `n` trajectories (all for 0) of `all` that a region classifier takes for a segmenter
/// that saw the sorted `seen`: spread evenly over the others.
pub fn region_trajectories(all: usize, seen: &[usize], n: usize) -> Vec<usize> {
    spread_over(&unseen_of(all, seen), n)
}

/// The trajectories of `all` that neither a segmenter that saw the sorted `seen` nor (when
/// `region_episodes` is given) its region classifier trained on.
pub fn held_out_pool(all: usize, seen: &[usize], region_episodes: Option<usize>) -> Vec<usize> {
    let mut used = seen.to_vec();
    if let Some(n) = region_episodes {
        used.extend(region_trajectories(all, seen, n));
        used.sort_unstable();
    }
    unseen_of(all, &used)
}
