//! A feature cache built (`cargo xtask features`) with ResNet-18 weights or a run's compact
//! encoder, named in the cache's configuration by its file and the hash of its bytes, so a
//! cache of other weights is refused.

use std::path::{Path, PathBuf};

use hacr_episodes::vision::{build_cache, cache_config, CacheReport};
use hacr_episodes::{EpisodeError, Progress, Source};
use hacr_orchestrator::OrchestratorError;
use hacr_types::fnv1a_64;
use hacr_vision::{Backbone, CacheConfig, CacheDtype, CacheWriter, VisualEncoder, COMPONENT};

/// The identity of an encoder's weights: the file and the hash of its bytes.
fn weights_identity(weights: &Path) -> Result<String, OrchestratorError> {
    let bytes = std::fs::read(weights).map_err(|e| OrchestratorError::Level {
        path: weights.to_path_buf(),
        message: format!("reading the encoder's weights: {e}"),
    })?;
    Ok(format!("{} {:016x}", weights.display(), fnv1a_64(&bytes)))
}

/// The encoder of ResNet-18 weights in `resnet18` when given, else the compact encoder of the
/// run folder `run` (`run/encoder`), with the identity of its weights.
pub fn cache_encoder(
    run: Option<&Path>,
    resnet18: Option<&Path>,
) -> Result<(Backbone, String), OrchestratorError> {
    let failed = |path: &Path, e: &dyn std::fmt::Display| OrchestratorError::Level {
        path: path.to_path_buf(),
        message: format!("loading the encoder: {e}"),
    };
    match (run, resnet18) {
        (_, Some(file)) => {
            let backbone = Backbone::resnet18(file).map_err(|e| failed(file, &e))?;
            Ok((backbone, weights_identity(file)?))
        }
        (Some(run), None) => {
            let dir = run.join(COMPONENT);
            let encoder = VisualEncoder::load(&dir).map_err(|e| failed(&dir, &e))?;
            let identity = weights_identity(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
            Ok((Backbone::Compact(encoder), identity))
        }
        (None, None) => Err(OrchestratorError::Config(
            "give --encoder RUN or --resnet18 FILE".into(),
        )),
    }
}

/// A feature cache to build or continue.
#[derive(Debug, Clone)]
pub struct FeatureJob<'a> {
    /// The cache folder (a folder of the same configuration is resumed).
    pub out: &'a Path,
    /// The run folder of the compact encoder (`RUN/encoder`).
    pub encoder: Option<&'a Path>,
    /// ResNet-18 weights instead.
    pub resnet18: Option<&'a Path>,
    /// The split named in the cache's configuration.
    pub split: &'a str,
    /// Trajectories per shard.
    pub shard: usize,
    /// Channel-shuffled copies beside each original, and their seed.
    pub copies: (usize, u64),
    /// How the features are stored.
    pub dtype: CacheDtype,
    /// The first `limit` trajectories only (a cache is built in consecutive shards, so a
    /// later run without a limit continues it); procedural episodes: 50 for `None`.
    pub limit: Option<usize>,
}

/// A feature cache built, with its configuration and folder.
#[derive(Debug, Clone)]
pub struct FeaturesBuilt {
    /// What the build did.
    pub report: CacheReport,
    /// The cache's configuration.
    pub config: CacheConfig,
    /// The cache folder.
    pub out: PathBuf,
}

impl FeaturesBuilt {
    /// What `features` prints.
    pub fn summary(&self) -> String {
        self.report.summary(&self.out, &self.config)
    }
}

/// Encodes the five views of every state of the first trajectories of `source` into the cache
/// `job` names, continuing the shards it already holds.
pub fn build_features(
    source: &Source,
    job: &FeatureJob<'_>,
    progress: &dyn Progress,
) -> Result<FeaturesBuilt, OrchestratorError> {
    let (encoder, identity) = cache_encoder(job.encoder, job.resnet18)?;
    let episodes = source.first(job.limit, 50);
    let config = cache_config(
        job.split,
        job.shard,
        identity,
        encoder.channels(),
        job.copies,
        job.dtype,
    );
    let mut writer = CacheWriter::open(job.out, config.clone()).map_err(EpisodeError::from)?;
    let report = build_cache(source, &episodes, &mut writer, &encoder, progress)?;
    Ok(FeaturesBuilt {
        report,
        config,
        out: job.out.to_path_buf(),
    })
}
