//! The feature cache of expert trajectories' panoramas.
//!
//! A cache folder holds `config.json` (what was encoded, how), shards `shard-00000.safetensors`,
//! ... each with the feature stacks of a fixed run of trajectories, and `index.json` (which
//! trajectory is in which shard). A trajectory's stack is one f16 tensor (states, 5, C, 7, 7):
//! one row per state the expert acted from plus the final one, views in hacr-types' one order
//! (`View::ALL`: ego, left, right, up, down; recorded in [`CacheConfig::views`]), named `<trajectory key>#<copy>` (copy 0 the original frames, copies from 1
//! channel-shuffled as [`crate::ChannelShuffle::for_trajectory`] draws).
//!
//! Shards are written to a temporary name and renamed, and the index is rewritten (atomically)
//! after each, so an interrupted build keeps every finished shard and a rerun with the same
//! configuration starts at the first missing one.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use hacr_nn::checkpoint::{read_json, write_json};
use hacr_types::{TypesError, View};
use serde::{Deserialize, Serialize};

use crate::VisionError;

/// Config file of a cache.
pub const CACHE_CONFIG_FILE: &str = "config.json";
/// Index file of a cache.
pub const INDEX_FILE: &str = "index.json";

/// How a cache is built; a rerun must match it exactly to resume. The number of trajectories
/// is not part of it: shards follow the split's order, so a cache built with a limit is the
/// prefix of a larger one and a rerun with a higher limit continues it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CacheConfig {
    /// The split (or other source) the trajectories come from.
    pub split: String,
    /// Trajectories per shard.
    pub shard_trajectories: usize,
    /// The encoder: its checkpoint folder and the hash of its weights file.
    pub encoder: String,
    /// Channels of each view's feature map.
    pub channels: usize,
    /// Side of each view's feature grid.
    pub grid: usize,
    /// Channel-shuffled copies stored beside each original.
    pub shuffled_copies: usize,
    /// Seed of the channel shuffles.
    pub shuffle_seed: u64,
    /// The stored order of the five views: the names of hacr-types' `View::ALL` (a cache
    /// written before the order was recorded has another order and is refused).
    pub views: Vec<String>,
    /// How the features are stored; a cache written before the field existed is f16.
    #[serde(default = "CacheDtype::legacy")]
    pub dtype: CacheDtype,
}

/// How a cache stores its features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CacheDtype {
    /// Half precision: 2 bytes a value.
    F16,
    /// One byte a value: each stack's values (non-negative, the encoder ends in a ReLU) over
    /// its maximum, in 255 steps, with the step stored beside it (`<entry>#scale`). The error
    /// is at most half a step, a 510th of the stack's largest value.
    U8,
}

impl CacheDtype {
    fn legacy() -> CacheDtype {
        CacheDtype::F16
    }
}

impl std::str::FromStr for CacheDtype {
    type Err = TypesError;

    /// Parses `u8` or `f16`.
    fn from_str(name: &str) -> Result<CacheDtype, TypesError> {
        match name {
            "f16" => Ok(CacheDtype::F16),
            "u8" => Ok(CacheDtype::U8),
            other => Err(TypesError::unknown_option("dtype", other, "u8 or f16")),
        }
    }
}

/// The name of the step of a u8 entry.
fn scale_name(entry: &str) -> String {
    format!("{entry}#scale")
}

impl CacheConfig {
    /// The view order every cache is written in: hacr-types' `View::ALL`.
    pub fn view_order() -> Vec<String> {
        View::ALL.iter().map(|v| v.name().to_string()).collect()
    }
}

/// The tensor name of copy `copy` of trajectory `key`.
pub fn entry_name(key: &str, copy: usize) -> String {
    format!("{key}#{copy}")
}

/// Where a trajectory's stacks are, and how many states they have.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IndexEntry {
    /// The shard file's name.
    pub shard: String,
    /// States (rows) of the trajectory's stack.
    pub states: usize,
}

fn shard_file(shard: usize) -> String {
    format!("shard-{shard:05}.safetensors")
}

/// Builds a cache shard by shard, resuming a folder written with the same configuration.
#[derive(Debug)]
pub struct CacheWriter {
    dir: PathBuf,
    config: CacheConfig,
    index: BTreeMap<String, IndexEntry>,
}

impl CacheWriter {
    /// Opens `dir` for `config`: a new folder is started; a folder written with the same
    /// configuration is resumed; one with another configuration is refused, naming the field
    /// that differs.
    pub fn open(dir: &Path, config: CacheConfig) -> Result<CacheWriter, VisionError> {
        let config_path = dir.join(CACHE_CONFIG_FILE);
        let mut index = BTreeMap::new();
        if config_path.is_file() {
            let existing: CacheConfig = read_json(&config_path)?;
            if existing != config {
                let a = serde_json::to_value(&existing).unwrap_or_default();
                let b = serde_json::to_value(&config).unwrap_or_default();
                let field = a
                    .as_object()
                    .and_then(|a| a.iter().find(|(k, v)| b.get(k.as_str()) != Some(v)))
                    .map_or_else(
                        || "?".to_string(),
                        |(k, v)| format!("{k} (cache: {v}, asked: {})", b[k.as_str()]),
                    );
                return Err(VisionError::Cache {
                    path: config_path,
                    message: format!(
                        "was built with another configuration, {field}; choose another --out"
                    ),
                });
            }
            let index_path = dir.join(INDEX_FILE);
            if index_path.is_file() {
                index = read_json(&index_path)?;
            }
        } else {
            write_json(&config_path, &config)?;
        }
        Ok(CacheWriter {
            dir: dir.to_path_buf(),
            config,
            index,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CacheConfig {
        &self.config
    }

    /// Whether shard `shard` is finished (listed in the index and present).
    pub fn shard_done(&self, shard: usize) -> bool {
        let name = shard_file(shard);
        self.index.values().any(|e| e.shard == name) && self.dir.join(&name).is_file()
    }

    /// Writes shard `shard` with `entries` (trajectory key, stack (states, 5, C, 7, 7) of any
    /// float dtype; copies as extra entries named by [`entry_name`]), stored as the
    /// configuration's [`CacheDtype`] says; returns the shard's size in bytes.
    pub fn write_shard(
        &mut self,
        shard: usize,
        entries: Vec<(String, Tensor)>,
    ) -> Result<u64, VisionError> {
        let name = shard_file(shard);
        let path = self.dir.join(&name);
        let mut tensors = std::collections::HashMap::new();
        let mut keys = Vec::new();
        for (entry, t) in entries {
            let dims = t.dims();
            let expected = [5, self.config.channels, self.config.grid, self.config.grid];
            if dims.len() != 5 || dims[1..] != expected {
                return Err(VisionError::Cache {
                    path,
                    message: format!(
                        "entry {entry} has shape {dims:?}, expected [states, {expected:?}]"
                    ),
                });
            }
            if let Some((key, _)) = entry.rsplit_once('#') {
                keys.push((key.to_string(), dims[0]));
            }
            match self.config.dtype {
                CacheDtype::F16 => {
                    tensors.insert(entry, t.to_dtype(DType::F16)?);
                }
                CacheDtype::U8 => {
                    let t = t.to_dtype(DType::F32)?;
                    let max = t.flatten_all()?.max(0)?.to_scalar::<f32>()?;
                    let step = if max > 0.0 { max / 255.0 } else { 1.0 };
                    let q = (t / f64::from(step))?.round()?.clamp(0f32, 255f32)?;
                    tensors.insert(scale_name(&entry), Tensor::new(&[step], &Device::Cpu)?);
                    tensors.insert(entry, q.to_dtype(DType::U8)?);
                }
            }
        }
        hacr_nn::checkpoint::save_tensors(&path, &tensors)?;
        for (key, states) in keys {
            self.index.insert(
                key,
                IndexEntry {
                    shard: name.clone(),
                    states,
                },
            );
        }
        write_json(&self.dir.join(INDEX_FILE), &self.index)?;
        Ok(fs::metadata(&path)
            .map_err(|source| hacr_nn::NnError::Io { path, source })?
            .len())
    }

    /// Bytes of every finished shard.
    pub fn bytes(&self) -> u64 {
        shard_bytes(&self.dir, &self.index)
    }

    /// States of every trajectory written so far.
    pub fn states(&self) -> usize {
        self.index.values().map(|e| e.states).sum()
    }
}

fn shard_bytes(dir: &Path, index: &BTreeMap<String, IndexEntry>) -> u64 {
    let shards: std::collections::BTreeSet<&String> = index.values().map(|e| &e.shard).collect();
    shards
        .into_iter()
        .filter_map(|s| fs::metadata(dir.join(s)).ok())
        .map(|m| m.len())
        .sum()
}

/// A finished (or partly finished) cache, read shard by shard through memory maps.
#[derive(Debug)]
pub struct FeatureCache {
    dir: PathBuf,
    config: CacheConfig,
    index: BTreeMap<String, IndexEntry>,
}

impl FeatureCache {
    /// Opens a cache folder.
    pub fn open(dir: &Path) -> Result<FeatureCache, VisionError> {
        let config_path = dir.join(CACHE_CONFIG_FILE);
        if !config_path.is_file() {
            return Err(VisionError::Cache {
                path: dir.to_path_buf(),
                message: "config.json is missing: not a feature cache".into(),
            });
        }
        let config = read_json(&config_path)?;
        let index_path = dir.join(INDEX_FILE);
        let index = if index_path.is_file() {
            read_json(&index_path)?
        } else {
            BTreeMap::new()
        };
        Ok(FeatureCache {
            dir: dir.to_path_buf(),
            config,
            index,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &CacheConfig {
        &self.config
    }

    /// Trajectory keys present, sorted.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.index.keys().map(String::as_str)
    }

    /// Bytes of the shards on disk.
    pub fn bytes(&self) -> u64 {
        shard_bytes(&self.dir, &self.index)
    }

    /// States of trajectory `key`'s stack, if it is in the cache.
    pub fn states(&self, key: &str) -> Option<usize> {
        self.index.get(key).map(|e| e.states)
    }

    /// The stack (states, 5, C, 7, 7) of copy `copy` of trajectory `key`, as f32.
    pub fn load(&self, key: &str, copy: usize) -> Result<Tensor, VisionError> {
        let shard = self.index.get(key).ok_or_else(|| VisionError::Cache {
            path: self.dir.join(INDEX_FILE),
            message: format!("trajectory {key} is not in the cache"),
        })?;
        let path = self.dir.join(&shard.shard);
        let bad = |message: String| VisionError::Cache {
            path: path.clone(),
            message,
        };
        // SAFETY: shards are written once under a temporary name and renamed into place; no
        // writer changes a shard file after that, so the mapped bytes stay valid.
        let mapped = unsafe { candle_core::safetensors::MmapedSafetensors::new(&path) }
            .map_err(|e| bad(format!("cannot read: {e}")))?;
        let name = entry_name(key, copy);
        let t = mapped
            .load(&name, &Device::Cpu)
            .map_err(|e| bad(format!("tensor {name}: {e}")))?;
        let t = t.to_dtype(DType::F32)?;
        if self.config.dtype == CacheDtype::U8 {
            let step_name = scale_name(&name);
            let step = mapped
                .load(&step_name, &Device::Cpu)
                .and_then(|s| s.to_vec1::<f32>())
                .map_err(|e| bad(format!("tensor {step_name}: {e}")))?;
            return Ok((t * f64::from(step[0]))?);
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dtypes_parse_by_name() {
        assert_eq!("u8".parse::<CacheDtype>().unwrap(), CacheDtype::U8);
        assert_eq!("f16".parse::<CacheDtype>().unwrap(), CacheDtype::F16);
        assert_eq!(
            "f32".parse::<CacheDtype>().unwrap_err().to_string(),
            r#"unknown dtype "f32": give u8 or f16"#
        );
    }
}
