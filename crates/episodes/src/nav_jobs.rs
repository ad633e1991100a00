//! The navigation policy's jobs: training the master into a run folder (episodes labelled,
//! features from a feature cache made by the same encoder or encoded on the spot), and loading
//! a run's master, with the encoder its manifest records, for an evaluation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde_json::json;

use hacr_alfred::Reading;
use hacr_language::Vocab;
use hacr_master_policy::{
    LearnedNavigator, MemoryFeatures, NavConfig, NavEpoch, NavModel, NavPreset, NavSizes,
    NavTrainConfig, Navigator, ObjectSource, Oem, StateFeatures, Views, NAV_COMPONENT,
};
use hacr_types::{percent, Table};
use hacr_vision::{Backbone, FeatureCache};

use crate::dagger::{dagger_slice, run_dagger, DaggerConfig, DaggerReport, ExpertData, DAGGER_DIR};
use crate::jobs::{require_trained, training_data, training_progress, write_left_out};
use crate::nav_eval::NavigatorFactory;
use crate::navigation::{encode_episodes, nav_episodes, predict_objects, NavEpisodes};
use crate::policies::LeftOut;
use crate::policy_jobs::{recorded_encoder, recorded_reading, EncoderRecord};
use crate::snapshots::EpochSnapshots;
use crate::{skipped_lines, EpisodeError, Progress, Skipped, Source};

/// The file listing every episode and annotation a master's training left out.
pub const NAV_LEFT_OUT_FILE: &str = "master-left-out.json";

/// What `train-master` trains.
#[derive(Debug, Clone)]
pub struct MasterTraining {
    /// The paper's head and monitors or the public code's.
    pub preset: NavPreset,
    /// Panoramic or ego-only.
    pub views: Views,
    /// What the master reads of each annotation (the language ablations; the OEM always
    /// reads the code's subtask texts).
    pub reading: Reading,
    /// Layer sizes.
    pub sizes: NavSizes,
    /// The optimisation.
    pub train: NavTrainConfig,
    /// The source's episodes to train on.
    pub episodes: Vec<usize>,
    /// Floor plans whose episodes were left out of `episodes` (recorded in the manifest).
    pub excluded_scenes: Vec<i64>,
    /// The frozen encoder.
    pub encoder: EncoderRecord,
    /// A feature cache of the source's split by that encoder; without one, the episodes' views
    /// are rendered and encoded first (`copies` channel-shuffled copies beside the originals).
    pub features: Option<PathBuf>,
    /// Shuffled copies encoded when there is no cache.
    pub copies: usize,
    /// The run folder of the OEM (`RUN/oem`) whose predictions the master reads with object
    /// source `oem` or `mixed`.
    pub oem: Option<PathBuf>,
    /// Continue `run/master` after its last finished epoch.
    pub resume: bool,
    /// A folder each finished epoch's checkpoint is copied to, as `epoch-<n>/master/`
    /// ([`crate::snapshots`]), for curves against epoch.
    pub snapshots: Option<PathBuf>,
    /// DAgger rounds after the teacher-forced training (into `run/dagger/`), driving the
    /// training episodes and scoring a slice of others.
    pub dagger: Option<DaggerConfig>,
}

/// What `train-master` did.
#[derive(Debug, Clone, Serialize)]
pub struct MasterTrainReport {
    /// The checkpoint folder.
    pub dir: PathBuf,
    /// The source in words.
    pub source: String,
    /// The encoder in words.
    pub encoder: String,
    /// Where the features came from.
    pub features: String,
    /// Episodes trained on.
    pub episodes: usize,
    /// Their annotations.
    pub annotations: usize,
    /// Labelled steps (one annotation's).
    pub steps: usize,
    /// Seconds labelling (and encoding, without a cache).
    pub build_s: f64,
    /// Seconds training in this invocation.
    pub train_s: f64,
    /// Every epoch.
    pub epochs: Vec<NavEpoch>,
    /// Epochs a previous run had finished.
    pub resumed: usize,
    /// Annotations and episodes left out, with reasons.
    pub left_out: Vec<LeftOut>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
    /// The DAgger rounds, when asked for.
    pub dagger: Option<DaggerReport>,
}

impl MasterTrainReport {
    /// One row per epoch.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "epoch",
            "lr",
            "loss",
            "action acc",
            "MANIPULATE recall",
            "subgoal MSE",
            "progress MSE",
            "episodes/s",
        ]);
        for e in &self.epochs {
            table.row([
                e.epoch.to_string(),
                format!("{:.0e}", e.lr),
                format!("{:.4}", e.loss),
                percent(e.action_accuracy),
                percent(e.manipulate_recall),
                format!("{:.4}", e.subgoal_mse),
                format!("{:.4}", e.progress_mse),
                format!("{:.1}", e.samples_per_s),
            ]);
        }
        table
    }

    /// What `train-master` prints: what was labelled, the epochs' table and the time, with the
    /// left-out list in `run`.
    pub fn summary(&self, run: &Path) -> String {
        let (build, train) = (self.build_s, self.train_s);
        format!(
            "{}{} episodes, {} annotations, {} labelled steps from {}; features: {}; {build:.1} s labelling; {} left out (listed in {})\n{}wall time {:.1} s (labelling {build:.1} s, training {train:.1} s); wrote {}\n",
            skipped_lines(&self.skipped),
            self.episodes,
            self.annotations,
            self.steps,
            self.source,
            self.features,
            self.left_out.len(),
            run.join(NAV_LEFT_OUT_FILE).display(),
            self.table(),
            build + train,
            self.dir.display()
        ) + &self.dagger.as_ref().map_or(String::new(), |d| {
            format!(
                "DAgger ({} rounds, {} resumed; the final master in {}):\n{}",
                d.rounds.len(),
                d.resumed,
                run.join(DAGGER_DIR).display(),
                d.table()
            )
        })
    }
}

/// The OEM a master read in training: its run folder and the hash of its weights.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct OemRecord {
    /// The run folder holding `oem/`.
    pub run: PathBuf,
    /// FNV-1a of `oem/model.safetensors`.
    pub hash: String,
}

impl OemRecord {
    /// The record of the OEM in `run/oem`.
    pub fn of(run: &Path) -> Result<OemRecord, EpisodeError> {
        let path = run
            .join(hacr_master_policy::COMPONENT)
            .join(hacr_nn::checkpoint::MODEL_FILE);
        let bytes = std::fs::read(&path).map_err(|e| EpisodeError::Write {
            path: path.clone(),
            message: format!("reading: {e}"),
        })?;
        Ok(OemRecord {
            run: run.to_path_buf(),
            hash: format!("{:016x}", hacr_types::fnv1a_64(&bytes)),
        })
    }
}

/// The hash part of a cache's encoder identity (`<weights file> <hash>`).
fn identity_hash(identity: &str) -> &str {
    identity.rsplit(' ').next().unwrap_or(identity)
}

/// Opens a feature cache for `record`'s encoder and `split`, refusing one made by another
/// encoder, of another split or channel count.
pub fn open_cache(
    dir: &Path,
    record: &EncoderRecord,
    split: Option<&str>,
    channels: usize,
) -> Result<FeatureCache, EpisodeError> {
    let cache = FeatureCache::open(dir)?;
    let config_path = dir.join(hacr_vision::CACHE_CONFIG_FILE);
    let bad = |message: String| EpisodeError::Provenance {
        path: config_path.clone(),
        message,
    };
    let want = match record {
        EncoderRecord::Compact { hash, .. } | EncoderRecord::ResNet18 { hash, .. } => hash.clone(),
        EncoderRecord::Untrained { .. } | EncoderRecord::Blank { .. } => {
            return Err(bad(format!(
                "a cache cannot stand for the {}: give --encoder RUN",
                record.describe()
            )))
        }
    };
    let config = cache.config();
    if config.views != hacr_vision::CacheConfig::view_order() {
        return Err(bad(format!(
            "views: the cache stores the views as {:?}, not in hacr-types' order {:?}: build it again with `cargo xtask features`",
            config.views,
            hacr_vision::CacheConfig::view_order()
        )));
    }
    if identity_hash(&config.encoder) != want {
        return Err(bad(format!(
            "encoder: the cache was made by {}, but this run reads {}",
            config.encoder,
            record.describe()
        )));
    }
    if let Some(split) = split {
        if config.split != split {
            return Err(bad(format!(
                "split: the cache holds {}, this run reads {split}",
                config.split
            )));
        }
    }
    if config.channels != channels {
        return Err(bad(format!(
            "channels: the cache holds {}, the encoder gives {channels}",
            config.channels
        )));
    }
    Ok(cache)
}

/// Where the master's features come from: a feature cache (its folder), or the episodes'
/// views encoded on the spot with `copies` shuffled copies.
enum MasterFeatures {
    Cache(FeatureCache, PathBuf),
    Encoded(MemoryFeatures, usize),
}

impl MasterFeatures {
    fn features(&self) -> &dyn StateFeatures {
        match self {
            MasterFeatures::Cache(cache, _) => cache,
            MasterFeatures::Encoded(memory, _) => memory,
        }
    }

    /// In words, for the report and the manifest.
    fn describe(&self) -> String {
        match self {
            MasterFeatures::Cache(_, dir) => format!("feature cache {}", dir.display()),
            MasterFeatures::Encoded(_, copies) => {
                format!("encoded now ({copies} shuffled copies)")
            }
        }
    }
}

/// Labels the episodes, gets their features and trains the master into `run/master/`.
pub fn train_master(
    source: &Source,
    run: &Path,
    options: &MasterTraining,
    progress: &dyn Progress,
) -> Result<MasterTrainReport, EpisodeError> {
    let encoder = options.encoder.open()?;
    let started = Instant::now();
    let (labelled, features, oem_record) = master_samples(source, options, &encoder, progress)?;
    let build_s = started.elapsed().as_secs_f64();
    if labelled.episodes.is_empty() {
        return Err(EpisodeError::Invalid(format!(
            "no navigation in {} episodes of {}: nothing to train the master on",
            options.episodes.len(),
            source.describe()
        )));
    }
    write_left_out(
        run,
        NAV_LEFT_OUT_FILE,
        &labelled.left_out,
        &labelled.skipped,
    )?;
    let training_data = master_training_data(source, options, &labelled, &features, &oem_record);
    let mut model = untrained_master(options, &labelled, encoder.channels())?;
    let dir = run.join(NAV_COMPONENT);
    let per_epoch = if options.train.annotations_per_epoch == 0 {
        labelled.annotations()
    } else {
        labelled.episodes.len()
    };
    let (train, trained_at) = (options.train, Instant::now());
    let mut snapshots = EpochSnapshots::new(options.snapshots.as_deref(), &dir);
    let name = "training the master";
    let (epochs, resumed) = model.train_into(
        &dir,
        &labelled.episodes,
        features.features(),
        train,
        options.resume,
        &training_data,
        snapshots.around(training_progress(
            progress,
            name,
            per_epoch,
            train.batch,
            train.epochs,
        )),
    )?;
    snapshots.finish(epochs.len())?;
    let dagger = dagger_rounds(
        source,
        run,
        options,
        &labelled,
        features.features(),
        progress,
    )?;
    Ok(MasterTrainReport {
        dir,
        source: source.describe(),
        encoder: options.encoder.describe(),
        features: features.describe(),
        episodes: labelled.episodes.len(),
        annotations: labelled.annotations(),
        steps: labelled.steps(),
        build_s,
        train_s: trained_at.elapsed().as_secs_f64(),
        epochs,
        resumed,
        left_out: labelled.left_out,
        skipped: labelled.skipped,
        dagger,
    })
}

/// The DAgger rounds `options` asks for, on the master just trained into `run`, the expert's
/// side of the aggregate being its `labelled` episodes and their `features`.
fn dagger_rounds(
    source: &Source,
    run: &Path,
    options: &MasterTraining,
    labelled: &NavEpisodes,
    features: &dyn StateFeatures,
    progress: &dyn Progress,
) -> Result<Option<DaggerReport>, EpisodeError> {
    let Some(config) = options.dagger.filter(|c| c.rounds > 0) else {
        return Ok(None);
    };
    let (pool, slice) = dagger_slice(source, &options.episodes, config.slice);
    let expert = ExpertData {
        episodes: &labelled.episodes,
        features,
    };
    let report = run_dagger(source, run, expert, (&pool, &slice), &config, progress)?;
    Ok(Some(report))
}

/// The master's labelled episodes (with the OEM's predictions when its object source reads
/// them), their features, and the OEM's record. With a feature cache only the episodes it holds
/// are labelled, the others listed as left out; without one their views are encoded now.
fn master_samples(
    source: &Source,
    options: &MasterTraining,
    encoder: &Backbone,
    progress: &dyn Progress,
) -> Result<(NavEpisodes, MasterFeatures, Option<OemRecord>), EpisodeError> {
    let cache = match &options.features {
        Some(dir) => Some((
            open_cache(dir, &options.encoder, source.split(), encoder.channels())?,
            dir,
        )),
        None => None,
    };
    let (wanted, uncached) = match &cache {
        Some((cache, dir)) => cached_episodes(source, &options.episodes, cache, dir),
        None => (options.episodes.clone(), Vec::new()),
    };
    let mut labelled = nav_episodes(source, &wanted, options.preset, options.reading, progress)?;
    labelled.left_out.extend(uncached);
    let oem_record = read_oem(options, &mut labelled)?;
    let features = match cache {
        Some((cache, dir)) => MasterFeatures::Cache(cache, dir.clone()),
        None => {
            let (memory, skipped) = encode_episodes(
                source,
                &wanted,
                encoder,
                options.copies,
                options.train.seed,
                progress,
            )?;
            labelled.skipped.extend(skipped);
            MasterFeatures::Encoded(memory, options.copies)
        }
    };
    Ok((labelled, features, oem_record))
}

/// The episodes of `episodes` the feature cache `cache` (in `dir`) holds, and the others left
/// out.
fn cached_episodes(
    source: &Source,
    episodes: &[usize],
    cache: &FeatureCache,
    dir: &Path,
) -> (Vec<usize>, Vec<LeftOut>) {
    let (held, missing): (Vec<usize>, Vec<usize>) = episodes
        .iter()
        .partition(|&&k| cache.states(&source.key(k)).is_some());
    let uncached = missing
        .into_iter()
        .map(|k| LeftOut {
            key: source.key(k),
            subgoal: 0,
            kind: "Goto".into(),
            reason: format!("not in the feature cache {}", dir.display()),
        })
        .collect();
    (held, uncached)
}

/// With an object source that reads the OEM, fills the episodes' predictions from the OEM of
/// `options.oem` and returns its record; `None` for the ground truth or no object.
fn read_oem(
    options: &MasterTraining,
    labelled: &mut NavEpisodes,
) -> Result<Option<OemRecord>, EpisodeError> {
    match (options.train.object_source, &options.oem) {
        (ObjectSource::Gt | ObjectSource::Blank, _) => Ok(None),
        (source_kind, None) => Err(EpisodeError::Invalid(format!(
            "object source {} needs an OEM: give its run folder (--oem RUN)",
            source_kind.name()
        ))),
        (_, Some(run)) => {
            let oem = Oem::load(run)
                .map_err(|e| EpisodeError::Invalid(format!("the OEM in {}: {e}", run.display())))?;
            predict_objects(&mut labelled.episodes, &labelled.oem_texts, &oem)?;
            Ok(Some(OemRecord::of(run)?))
        }
    }
}

/// A fresh master for `options` over the vocabulary of the labelled episodes' texts, reading
/// `channels` channels.
fn untrained_master(
    options: &MasterTraining,
    labelled: &NavEpisodes,
    channels: usize,
) -> Result<NavModel, EpisodeError> {
    let vocab = Vocab::build(
        labelled
            .episodes
            .iter()
            .flat_map(|e| e.annotations.iter().flatten().map(String::as_str)),
        1,
    );
    let mut config = NavConfig::new(options.preset, options.sizes, vocab.len(), channels);
    config.views = options.views;
    Ok(NavModel::untrained(&config, vocab, options.train.seed)?)
}

/// The master's manifest `training_data`.
fn master_training_data(
    source: &Source,
    options: &MasterTraining,
    labelled: &NavEpisodes,
    features: &MasterFeatures,
    oem_record: &Option<OemRecord>,
) -> BTreeMap<String, serde_json::Value> {
    training_data([
        ("source", json!(source.describe())),
        ("episodes", json!(labelled.episodes.len())),
        ("annotations", json!(labelled.annotations())),
        ("left_out", json!(labelled.left_out.len())),
        ("encoder", json!(options.encoder)),
        ("features", json!(features.describe())),
        ("preset", json!(options.preset.name())),
        ("views", json!(options.views.name())),
        ("reading", json!(options.reading)),
        ("excluded_scenes", json!(options.excluded_scenes)),
        ("object_source", json!(options.train.object_source.name())),
        ("oem", json!(oem_record)),
        ("train", json!(options.train)),
        (
            "selection",
            json!("the last epoch; scored by `cargo xtask eval-nav` with ALFRED's GotoLocation subgoal protocol"),
        ),
    ])
}

/// The folder whose master a run's evaluations read: `run/dagger` when DAgger rounds left a
/// master there, else `run` (the teacher-forced master).
pub fn master_run(run: &Path) -> PathBuf {
    let dagger = run.join(DAGGER_DIR);
    if dagger
        .join(NAV_COMPONENT)
        .join(hacr_nn::checkpoint::MANIFEST_FILE)
        .is_file()
    {
        dagger
    } else {
        run.to_path_buf()
    }
}

/// A run's trained master with the encoder its manifest records.
#[derive(Debug, Clone)]
pub struct RunMaster {
    /// The master.
    pub model: NavModel,
    /// The encoder.
    pub encoder: std::sync::Arc<Backbone>,
    /// Its record.
    pub record: EncoderRecord,
    /// Where its object input came from in training (`Blank`: a master of the no-OEM
    /// ablation, which reads no object).
    pub object_source: ObjectSource,
    /// What it read of each annotation in training, and so reads at inference.
    pub reading: Reading,
}

impl RunMaster {
    /// Loads `run/master` (checked: component, vocabulary, tensors) and its encoder.
    pub fn load(run: &Path) -> Result<RunMaster, EpisodeError> {
        let dir = run.join(NAV_COMPONENT);
        require_trained(&dir, "master", "cargo xtask train-master")?;
        let manifest_path = dir.join(hacr_nn::checkpoint::MANIFEST_FILE);
        let model = NavModel::load(run)?;
        let manifest = NavModel::manifest(run)?;
        let record = recorded_encoder(&manifest.training_data, &manifest_path)?;
        check_recorded_oem(&manifest.training_data, &manifest_path)?;
        let encoder = std::sync::Arc::new(record.open_for(run, "master")?);
        if encoder.channels() != model.config().channels {
            return Err(EpisodeError::Provenance {
                path: manifest_path,
                message: format!(
                    "the recorded encoder gives {} channels, the master reads {}",
                    encoder.channels(),
                    model.config().channels
                ),
            });
        }
        let object_source = match manifest.training_data.get("object_source") {
            None => ObjectSource::Gt,
            Some(v) => v.as_str().and_then(ObjectSource::parse).ok_or_else(|| {
                EpisodeError::Provenance {
                    path: manifest_path.clone(),
                    message: format!("object_source: {v} is no object source"),
                }
            })?,
        };
        let reading = recorded_reading(&manifest.training_data, &manifest_path)?;
        Ok(RunMaster {
            model,
            encoder,
            record,
            object_source,
            reading,
        })
    }

    /// A fresh learned navigator per worker, for [`crate::nav_eval::eval_nav`].
    pub fn factory(&self) -> Box<NavigatorFactory<'_>> {
        Box::new(move || {
            Ok(Box::new(LearnedNavigator::new(self.model.clone())) as Box<dyn Navigator>)
        })
    }
}

/// Refuses a master whose manifest (at `path`) names an OEM that has changed since it was
/// trained, or that is gone; a master trained without one passes.
fn check_recorded_oem(
    training_data: &BTreeMap<String, serde_json::Value>,
    path: &Path,
) -> Result<(), EpisodeError> {
    let Some(named) = training_data.get("oem").filter(|v| !v.is_null()) else {
        return Ok(());
    };
    let refuse = |message: String| EpisodeError::Provenance {
        path: path.to_path_buf(),
        message,
    };
    let named: OemRecord =
        serde_json::from_value(named.clone()).map_err(|e| refuse(format!("oem: {e}")))?;
    match OemRecord::of(&named.run) {
        Ok(now) if now.hash == named.hash => Ok(()),
        Ok(now) => Err(refuse(format!(
            "oem: the OEM in {} changed (recorded hash {}, now {})",
            named.run.display(),
            named.hash,
            now.hash
        ))),
        Err(_) => Err(refuse(format!(
            "oem: the master names the OEM in {}, which holds none",
            named.run.display()
        ))),
    }
}
