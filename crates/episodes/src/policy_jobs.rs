//! The interaction policies' jobs: training the requested policies into a run folder (samples
//! built once for all of them), and loading a run's policies, checked against the encoder they
//! were trained on, for an evaluation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use serde_json::json;

use hacr_alfred::Reading;
use hacr_interaction_policies::{
    LearnedPolicy, PolicyConfig, PolicyEpoch, PolicyKind, PolicyModel, PolicySample,
    PolicyTrainConfig, Preset, Sizes,
};
use hacr_language::Vocab;
use hacr_types::{fnv1a_64, percent, SubgoalKind, Table};
use hacr_vision::{Backbone, EncoderConfig, VisualEncoder};

use crate::jobs::{require_trained, training_data, training_progress, write_left_out};
use crate::perturb::Start;
use crate::policies::{flat_samples, policy_samples, LeftOut, PolicySamples, SubgoalCase};
use crate::snapshots::EpochSnapshots;
use crate::{skipped_lines, EpisodeError, Progress, Skipped, Source};

/// Which frozen encoder the policies read, as their manifests record it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EncoderRecord {
    /// A pre-trained compact encoder (`RUN/encoder`), with the hash of its weights.
    Compact {
        /// The component folder.
        dir: PathBuf,
        /// FNV-1a of `model.safetensors`.
        hash: String,
    },
    /// ResNet-18's trunk from a user's weights file, with the hash of its bytes.
    ResNet18 {
        /// The weights file.
        file: PathBuf,
        /// FNV-1a of the file.
        hash: String,
    },
    /// A compact encoder of seeded, untrained weights: random convolutional features, for runs
    /// without a pre-trained encoder (a fresh clone).
    Untrained {
        /// The weights' seed.
        seed: u64,
    },
    /// No vision: all-zero features of `channels` channels (the no-vision ablation).
    Blank {
        /// Channels of the feature map.
        channels: usize,
    },
}

fn file_hash(path: &Path) -> Result<String, EpisodeError> {
    let bytes = std::fs::read(path).map_err(|e| EpisodeError::Write {
        path: path.to_path_buf(),
        message: format!("reading: {e}"),
    })?;
    Ok(format!("{:016x}", fnv1a_64(&bytes)))
}

impl EncoderRecord {
    /// The record of the compact encoder in `run/encoder`.
    pub fn compact(run: &Path) -> Result<EncoderRecord, EpisodeError> {
        let dir = run.join(hacr_vision::COMPONENT);
        let hash = file_hash(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
        Ok(EncoderRecord::Compact { dir, hash })
    }

    /// The encoder a command line names: ResNet-18 weights when given, else the compact
    /// encoder of a run folder, else an untrained compact encoder of `seed`.
    pub fn choose(
        run: Option<&Path>,
        resnet18: Option<&Path>,
        seed: u64,
    ) -> Result<EncoderRecord, EpisodeError> {
        match (run, resnet18) {
            (_, Some(file)) => EncoderRecord::resnet18(file),
            (Some(run), None) => EncoderRecord::compact(run),
            (None, None) => Ok(EncoderRecord::Untrained { seed }),
        }
    }

    /// The record of ResNet-18 weights in `file`.
    pub fn resnet18(file: &Path) -> Result<EncoderRecord, EpisodeError> {
        Ok(EncoderRecord::ResNet18 {
            file: file.to_path_buf(),
            hash: file_hash(file)?,
        })
    }

    /// Whether `other` names the same weights: the same hash for weights read from a file
    /// (wherever the folder now is: a copied run names its encoder by its old path), the same
    /// seed or channels otherwise.
    pub fn same_weights(&self, other: &EncoderRecord) -> bool {
        use EncoderRecord::*;
        match (self, other) {
            (Compact { hash: a, .. }, Compact { hash: b, .. }) => a == b,
            (ResNet18 { hash: a, .. }, ResNet18 { hash: b, .. }) => a == b,
            (Untrained { seed: a }, Untrained { seed: b }) => a == b,
            (Blank { channels: a }, Blank { channels: b }) => a == b,
            _ => false,
        }
    }

    /// Opens the encoder, refusing weights whose hash is no longer the recorded one.
    pub fn open(&self) -> Result<Backbone, EpisodeError> {
        let changed = |path: &Path, was: &str, now: String| EpisodeError::Provenance {
            path: path.to_path_buf(),
            message: format!(
                "encoder weights changed: recorded hash {was}, the file now has {now}"
            ),
        };
        Ok(match self {
            EncoderRecord::Compact { dir, hash } => {
                let now = file_hash(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
                if &now != hash {
                    return Err(changed(dir, hash, now));
                }
                Backbone::Compact(VisualEncoder::load(dir)?)
            }
            EncoderRecord::ResNet18 { file, hash } => {
                let now = file_hash(file)?;
                if &now != hash {
                    return Err(changed(file, hash, now));
                }
                Backbone::resnet18(file)?
            }
            EncoderRecord::Untrained { seed } => {
                Backbone::Compact(VisualEncoder::untrained(EncoderConfig::default(), *seed)?)
            }
            EncoderRecord::Blank { channels } => Backbone::Blank {
                channels: *channels,
            },
        })
    }

    /// Opens the encoder a level of `run` recorded, looking for a compact encoder's weights
    /// inside the run first (`run/encoder`, then the folder above it, for a level in a
    /// subfolder such as `RUN/flat`) and at the recorded folder last, each checked by the
    /// weights' hash: a copied or moved run, or a command started from another folder, finds
    /// its own encoder. `level` names the level in the error when none holds the weights.
    pub fn open_for(&self, run: &Path, level: &str) -> Result<Backbone, EpisodeError> {
        let EncoderRecord::Compact { dir, hash } = self else {
            return self.open();
        };
        let mut candidates = vec![run.join(hacr_vision::COMPONENT)];
        if let Some(parent) = run.parent() {
            candidates.push(parent.join(hacr_vision::COMPONENT));
        }
        candidates.push(dir.clone());
        for candidate in &candidates {
            let weights = candidate.join(hacr_nn::checkpoint::MODEL_FILE);
            if weights.is_file() && file_hash(&weights).ok().as_ref() == Some(hash) {
                return Ok(Backbone::Compact(VisualEncoder::load(candidate)?));
            }
        }
        let looked: Vec<String> = candidates
            .iter()
            .map(|c| {
                c.join(hacr_nn::checkpoint::MODEL_FILE)
                    .display()
                    .to_string()
            })
            .collect();
        Err(EpisodeError::Provenance {
            path: run.to_path_buf(),
            message: format!(
                "the {level} reads the compact encoder whose weights hash {hash}, and none of {} holds it: copy the run with its encoder/ folder",
                looked.join(", ")
            ),
        })
    }

    /// In words, for reports.
    pub fn describe(&self) -> String {
        match self {
            EncoderRecord::Compact { dir, hash } => {
                format!("compact encoder {} ({hash})", dir.display())
            }
            EncoderRecord::ResNet18 { file, hash } => {
                format!("ResNet-18 {} ({hash})", file.display())
            }
            EncoderRecord::Untrained { seed } => {
                format!("untrained compact encoder of seed {seed} (random features)")
            }
            EncoderRecord::Blank { channels } => {
                format!("no vision (all-zero features, {channels} channels)")
            }
        }
    }
}

/// What `train-subgoal` trains.
#[derive(Debug, Clone)]
pub struct SubgoalTraining {
    /// The policies, in order.
    pub kinds: Vec<PolicyKind>,
    /// Factorised or one stream.
    pub preset: Preset,
    /// Layer sizes.
    pub sizes: Sizes,
    /// The optimisation.
    pub train: PolicyTrainConfig,
    /// The episodes of the source the samples come from.
    pub episodes: Vec<usize>,
    /// Augmentation copies per frame (1: the original frames only).
    pub copies: usize,
    /// The frozen encoder.
    pub encoder: EncoderRecord,
    /// What the policies read for their instruction (the language ablations).
    pub reading: Reading,
    /// The class heads read the object in hand ([`PolicyConfig::memory`]).
    pub memory: bool,
    /// The class heads read the plan's object ([`PolicyConfig::plan_object`]).
    pub plan_object: bool,
    /// Beside each expert run, one from a perturbed start ([`crate::perturb`], drawn under
    /// the training seed); the policies then move and look too ([`PolicyConfig::moves`]).
    pub perturbed: bool,
    /// Continue each policy's folder after its last finished epoch.
    pub resume: bool,
    /// A folder each policy's finished epochs are copied to, as `epoch-<n>/subgoal-<type>/`
    /// ([`crate::snapshots`]), for curves against epoch.
    pub snapshots: Option<PathBuf>,
}

/// One policy trained.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyTrained {
    /// The policy.
    pub kind: PolicyKind,
    /// Its folder.
    pub dir: PathBuf,
    /// Samples (runs times annotations).
    pub samples: usize,
    /// Every epoch, resumed ones included.
    pub epochs: Vec<PolicyEpoch>,
    /// Epochs a previous run had finished.
    pub resumed: usize,
    /// Seconds this invocation trained it.
    pub train_s: f64,
}

/// What `train-subgoal` did.
#[derive(Debug, Clone, Serialize)]
pub struct SubgoalTrainReport {
    /// The source in words.
    pub source: String,
    /// The encoder in words.
    pub encoder: String,
    /// Each policy.
    pub trained: Vec<PolicyTrained>,
    /// Runs kept.
    pub runs: usize,
    /// Frames encoded (per copy).
    pub frames: usize,
    /// Seconds spent walking, rendering and encoding.
    pub build_s: f64,
    /// Runs and samples left out, with reasons (also written to `RUN/subgoal-left-out.json`).
    pub left_out: Vec<LeftOut>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

impl SubgoalTrainReport {
    /// Per policy: samples, epochs (resumed ones said), the last epoch's loss, accuracies and
    /// speed, and the seconds this invocation trained it.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "policy",
            "samples",
            "epochs",
            "loss",
            "action acc.",
            "class acc.",
            "samples/s",
            "train s",
        ]);
        for t in &self.trained {
            let last = t.epochs.last();
            let resumed = if t.resumed > 0 {
                format!(" ({} resumed)", t.resumed)
            } else {
                String::new()
            };
            table.row([
                t.kind.to_string(),
                t.samples.to_string(),
                format!("{}{resumed}", t.epochs.len()),
                last.map_or("-".into(), |e| format!("{:.4}", e.loss)),
                last.map_or("-".into(), |e| percent(e.action_accuracy)),
                last.map_or("-".into(), |e| percent(e.class_accuracy)),
                last.map_or("-".into(), |e| format!("{:.0}", e.samples_per_s)),
                format!("{:.1}", t.train_s),
            ]);
        }
        table
    }

    /// What `train-subgoal` prints: the samples built, the policies' table and the time, with
    /// the left-out list in `run`.
    pub fn summary(&self, run: &Path) -> String {
        let (build, rate) = (self.build_s, self.frames as f64 / self.build_s.max(1e-9));
        let total = build + self.trained.iter().map(|t| t.train_s).sum::<f64>();
        format!(
            "{}{} runs, {} frames from {} in {build:.1} s ({rate:.0} frames/s), features of {}; {} runs or samples left out (listed in {})\n{}wall time {total:.1} s (samples {build:.1} s); wrote {}\n",
            skipped_lines(&self.skipped),
            self.runs,
            self.frames,
            self.source,
            self.encoder,
            self.left_out.len(),
            run.join(LEFT_OUT_FILE).display(),
            self.table(),
            run.display()
        )
    }
}

/// The file listing every run and sample the training left out.
pub const LEFT_OUT_FILE: &str = "subgoal-left-out.json";

/// The selection protocol every policy manifest records.
pub const SELECTION: &str = "the last epoch; scored by `cargo xtask eval-subgoal` with ALFRED's subgoal protocol (expert prefix replayed, then the policy)";

/// The samples a policy of `kind` trains on.
fn samples_of(
    all: &BTreeMap<SubgoalKind, Vec<PolicySample>>,
    kind: PolicyKind,
) -> Vec<PolicySample> {
    all.iter()
        .filter(|(k, _)| kind.covers(**k))
        .flat_map(|(_, s)| s.iter().cloned())
        .collect()
}

/// Builds the samples of every requested policy from `source` in one walk, then trains each
/// policy into `run/subgoal-<type>/` in turn.
pub fn train_subgoals(
    source: &Source,
    run: &Path,
    options: &SubgoalTraining,
    progress: &dyn Progress,
) -> Result<SubgoalTrainReport, EpisodeError> {
    let encoder = options.encoder.open()?;
    let started = Instant::now();
    let (built, flat) = build_samples(source, options, &encoder, progress)?;
    let build_s = started.elapsed().as_secs_f64();
    write_left_out(run, LEFT_OUT_FILE, &built.left_out, &built.skipped)?;
    let mut trained = Vec::new();
    for &kind in &options.kinds {
        let samples = match kind {
            PolicyKind::Flat => flat.clone(),
            _ => samples_of(&built.samples, kind),
        };
        if samples.is_empty() {
            return Err(EpisodeError::Invalid(format!(
                "no {kind} runs in {} of {}: nothing to train the {kind} policy on",
                options.episodes.len(),
                source.describe()
            )));
        }
        trained.push(train_one(
            source,
            run,
            options,
            &encoder,
            kind,
            &samples,
            built.left_out.len(),
            progress,
        )?);
    }
    Ok(SubgoalTrainReport {
        source: source.describe(),
        encoder: options.encoder.describe(),
        trained,
        runs: built.runs,
        frames: built.frames,
        build_s,
        left_out: built.left_out,
        skipped: built.skipped,
    })
}

/// The samples of every requested interaction type from one walk of `source`, and the flat
/// baseline's when it is requested (its runs, frames and left-out counted in with the others).
fn build_samples(
    source: &Source,
    options: &SubgoalTraining,
    encoder: &Backbone,
    progress: &dyn Progress,
) -> Result<(PolicySamples, Vec<PolicySample>), EpisodeError> {
    let kinds: Vec<SubgoalKind> = SubgoalKind::INTERACTIONS
        .into_iter()
        .filter(|k| options.kinds.iter().any(|p| p.covers(*k)))
        .collect();
    let mut starts = vec![Start::Expert];
    if options.perturbed {
        starts.push(Start::Perturbed {
            seed: options.train.seed,
        });
    }
    let mut built = PolicySamples::default();
    for start in starts.into_iter().filter(|_| !kinds.is_empty()) {
        built.absorb(policy_samples(
            source,
            &options.episodes,
            &kinds,
            options.reading,
            encoder,
            options.copies,
            options.train.seed,
            start,
            progress,
        )?);
    }
    if !options.kinds.contains(&PolicyKind::Flat) {
        return Ok((built, Vec::new()));
    }
    let mut flat = flat_samples(
        source,
        &options.episodes,
        encoder,
        options.copies,
        options.train.seed,
        progress,
    )?;
    let samples = std::mem::take(&mut flat.samples)
        .into_values()
        .flatten()
        .collect();
    built.absorb(flat);
    Ok((built, samples))
}

#[allow(clippy::too_many_arguments)]
fn train_one(
    source: &Source,
    run: &Path,
    options: &SubgoalTraining,
    encoder: &Backbone,
    kind: PolicyKind,
    samples: &[PolicySample],
    left_out: usize,
    progress: &dyn Progress,
) -> Result<PolicyTrained, EpisodeError> {
    let vocab = Vocab::build(samples.iter().map(|s| s.instruction.as_str()), 1);
    let config = PolicyConfig::new(
        kind,
        options.preset,
        options.sizes,
        vocab.len(),
        encoder.channels(),
    )
    .with_memory(options.memory)
    .with_plan_object(options.plan_object)
    .with_moves(options.perturbed);
    let mut model = PolicyModel::untrained(&config, vocab, options.train.seed)?;
    let training_data = training_data([
        ("source", json!(source.describe())),
        ("episodes", json!(options.episodes.len())),
        ("samples", json!(samples.len())),
        ("left_out", json!(left_out)),
        ("encoder", json!(options.encoder)),
        ("preset", json!(options.preset.name())),
        ("copies", json!(options.copies)),
        ("reading", json!(options.reading)),
        ("train", json!(options.train)),
        ("selection", json!(SELECTION)),
    ]);
    let dir = run.join(kind.component());
    let (train, started) = (options.train, Instant::now());
    let mut snapshots = EpochSnapshots::new(options.snapshots.as_deref(), &dir);
    let name = format!("training the {kind} policy");
    let (epochs, resumed) = model.train_into(
        &dir,
        samples,
        train,
        options.resume,
        &training_data,
        snapshots.around(training_progress(
            progress,
            &name,
            samples.len(),
            train.batch,
            train.epochs,
        )),
    )?;
    snapshots.finish(epochs.len())?;
    Ok(PolicyTrained {
        kind,
        dir,
        samples: samples.len(),
        epochs,
        resumed,
        train_s: started.elapsed().as_secs_f64(),
    })
}

/// The trained policies of a run, with the one encoder they all read.
#[derive(Debug, Clone)]
pub struct RunPolicies {
    /// Per subgoal type, the policy answering for it.
    pub models: BTreeMap<SubgoalKind, Arc<PolicyModel>>,
    /// The encoder.
    pub encoder: Arc<Backbone>,
    /// Its record.
    pub record: EncoderRecord,
    /// What the policies read for their instruction, one and the same for all.
    pub reading: Reading,
}

impl RunPolicies {
    /// Loads the policies of `kinds` from `run` (the shared one for all of them with
    /// `shared`), each checked (component, vocabulary, tensors), and the encoder their
    /// manifests record, which must be one and the same (and `expected`'s, when given).
    pub fn load(
        run: &Path,
        kinds: &[SubgoalKind],
        shared: bool,
        expected: Option<&EncoderRecord>,
    ) -> Result<RunPolicies, EpisodeError> {
        let mut models = BTreeMap::new();
        let mut record: Option<EncoderRecord> = None;
        let mut reading: Option<(Reading, PolicyKind)> = None;
        let mut loaded: BTreeMap<PolicyKind, Arc<PolicyModel>> = BTreeMap::new();
        for &kind in kinds {
            let policy = if shared {
                PolicyKind::Shared
            } else {
                PolicyKind::One(kind)
            };
            let model = match loaded.get(&policy) {
                Some(m) => Arc::clone(m),
                None => {
                    let loaded_one = load_policy(run, policy, expected.or(record.as_ref()))?;
                    match reading {
                        Some((first, by)) if first != loaded_one.reading => {
                            return Err(EpisodeError::Provenance {
                                path: run
                                    .join(policy.component())
                                    .join(hacr_nn::checkpoint::MANIFEST_FILE),
                                message: format!(
                                    "the {policy} policy read {} in training, the {by} policy {first}: retrain them with one --reading",
                                    loaded_one.reading
                                ),
                            })
                        }
                        _ => {
                            reading.get_or_insert((loaded_one.reading, policy));
                        }
                    }
                    record.get_or_insert(loaded_one.record);
                    loaded.insert(policy, Arc::clone(&loaded_one.model));
                    loaded_one.model
                }
            };
            models.insert(kind, model);
        }
        let record =
            record.ok_or_else(|| EpisodeError::Invalid("no subgoal types asked for".into()))?;
        let encoder = Arc::new(record.open_for(run, "interaction policies")?);
        Ok(RunPolicies {
            models,
            encoder,
            record,
            reading: reading.map_or(Reading::Subtasks, |(r, _)| r),
        })
    }

    /// Loads the flat baseline's policy from `run` (`subgoal-flat`), checked as
    /// [`RunPolicies::load`] checks, with the encoder its manifest records.
    pub fn load_flat(
        run: &Path,
        expected: Option<&EncoderRecord>,
    ) -> Result<(Arc<PolicyModel>, Arc<Backbone>, EncoderRecord), EpisodeError> {
        let flat = load_policy(run, PolicyKind::Flat, expected)?;
        let encoder = Arc::new(flat.record.open_for(run, "flat policy")?);
        Ok((flat.model, encoder, flat.record))
    }

    /// A fresh learned policy per invocation, for [`crate::policies::eval_subgoals`].
    pub fn factory(
        &self,
    ) -> impl Fn(
        &SubgoalCase,
    )
        -> Result<Box<dyn hacr_interaction_policies::InteractionPolicy + Send>, EpisodeError>
           + Sync
           + '_ {
        move |case| {
            let model = self.models.get(&case.kind).ok_or_else(|| {
                EpisodeError::Invalid(format!("no {:?} policy loaded", case.kind))
            })?;
            let policy = LearnedPolicy::new(Arc::clone(model), Arc::clone(&self.encoder))?;
            Ok(Box::new(policy)
                as Box<
                    dyn hacr_interaction_policies::InteractionPolicy + Send,
                >)
        }
    }
}

/// The reading a manifest's training data records (`Subtasks` for a run trained before
/// readings were recorded); `path` names the manifest in the error.
pub(crate) fn recorded_reading(
    training_data: &BTreeMap<String, serde_json::Value>,
    path: &Path,
) -> Result<Reading, EpisodeError> {
    match training_data.get("reading") {
        None => Ok(Reading::Subtasks),
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| EpisodeError::Provenance {
            path: path.to_path_buf(),
            message: format!("reading: {e}"),
        }),
    }
}

/// One policy loaded, with what its manifest records.
struct LoadedPolicy {
    model: Arc<PolicyModel>,
    record: EncoderRecord,
    reading: Reading,
}

/// The encoder a manifest's training data records; `path` names the manifest in the error.
pub(crate) fn recorded_encoder(
    training_data: &BTreeMap<String, serde_json::Value>,
    path: &Path,
) -> Result<EncoderRecord, EpisodeError> {
    let recorded = training_data
        .get("encoder")
        .ok_or_else(|| EpisodeError::Provenance {
            path: path.to_path_buf(),
            message: "no encoder recorded".into(),
        })?;
    serde_json::from_value(recorded.clone()).map_err(|e| EpisodeError::Provenance {
        path: path.to_path_buf(),
        message: format!("encoder: {e}"),
    })
}

/// Loads the policy `policy` from `run`, checked (component, vocabulary, tensors), with the
/// encoder its manifest records, which must be `expected` when given, and its reading.
fn load_policy(
    run: &Path,
    policy: PolicyKind,
    expected: Option<&EncoderRecord>,
) -> Result<LoadedPolicy, EpisodeError> {
    let dir = run.join(policy.component());
    let how = match policy {
        PolicyKind::Shared => "all --shared".to_string(),
        other => other.name(),
    };
    require_trained(
        &dir,
        &format!("{policy} policy"),
        &format!("cargo xtask train-subgoal {how}"),
    )?;
    let model = Arc::new(PolicyModel::load(&dir, policy)?);
    let manifest = PolicyModel::manifest(&dir, policy)?;
    let path = dir.join(hacr_nn::checkpoint::MANIFEST_FILE);
    let theirs = recorded_encoder(&manifest.training_data, &path)?;
    if let Some(want) = expected {
        if !want.same_weights(&theirs) {
            return Err(EpisodeError::Provenance {
                path,
                message: format!(
                    "trained on features of {}, but this evaluation reads {}",
                    theirs.describe(),
                    want.describe()
                ),
            });
        }
    }
    let reading = recorded_reading(&manifest.training_data, &path)?;
    Ok(LoadedPolicy {
        model,
        record: theirs,
        reading,
    })
}
