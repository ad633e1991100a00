//! Every level of the agent trained into one run folder, stage by stage: the PCC, the OEM, the
//! encoder, the masker (segmenter and region classifier), the master (its feature cache built
//! first and removed once it is trained) and the seven interaction policies, and the flat
//! baseline when asked for.
//!
//! `RUN/train-agent.json` records each stage's settings, whether it finished, the seconds it
//! took, the folders it wrote and the encoder weights it read. A finished stage is never run
//! again; a stage asked with other settings than the ones it was started with is refused,
//! naming the stage and the setting; an unfinished stage (a killed run) resumes at the epoch
//! its checkpoint holds, which every trainer below continues bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::{prepare_eval, AgentEval};
use hacr_alfred::{off_scenes, AlfredRoot, LoadOptions, Reading, Trajectory};
use hacr_episodes::dagger::{dagger_slice, run_dagger, DaggerConfig, ExpertData, DAGGER_DIR};
use hacr_episodes::expert::write_procedural_root;
use hacr_episodes::masker::{train_regions, train_segmenter, RegionTraining, SegmenterTraining};
use hacr_episodes::nav_jobs::{train_master, MasterTraining};
use hacr_episodes::navigation::{encode_episodes, nav_episodes};
use hacr_episodes::policy_jobs::{train_subgoals, EncoderRecord, SubgoalTraining};
use hacr_episodes::vision::{build_cache, cache_config, train_encoder, EncoderTraining};
use hacr_episodes::{spread_over, Progress, Source};
use hacr_interaction_policies::{PolicyKind, PolicyTrainConfig, Preset, Sizes};
use hacr_mask_rcnn_adapter::regions::RegionTrainConfig;
use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
use hacr_mask_rcnn_adapter::MaskerTrainConfig;
use hacr_master_policy::{
    evaluate_oem, train_oem, NavPreset, NavSizes, NavTrainConfig, ObjectSource, Oem, OemConfig,
    StateFeatures, Views,
};
use hacr_orchestrator::RUN_GATE_EPISODES;
use hacr_orchestrator::{AgentConfig, GateCalibration, GateScore, LevelRuns, OrchestratorError};
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use hacr_sim::Replicas;
use hacr_types::{percent, Table};
use hacr_vision::{CacheDtype, CacheWriter, FeatureCache, PretrainConfig};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// The manifest of a run folder made by [`train_agent`].
pub const AGENT_MANIFEST: &str = "train-agent.json";
/// The manifest's format; a run folder of another format is refused.
pub const AGENT_FORMAT: u32 = 1;
/// The master's feature cache, inside the run folder while the master trains.
pub const MASTER_FEATURES: &str = "features-train";
/// The DAgger stage's expert features, inside the run folder while its rounds run.
pub const DAGGER_FEATURES: &str = "features-dagger";

/// Where the episodes come from.
#[derive(Debug, Clone)]
pub enum AgentData {
    /// ALFRED's train split: the language levels read its annotations, the others its
    /// recorded experts replayed in the replicas.
    Alfred {
        /// The root's folder (for the manifest).
        root: PathBuf,
        /// The train split's trajectories, for the language levels.
        train: Vec<Trajectory>,
        /// The valid_seen split's, for the language levels' held-out figures.
        valid: Vec<Trajectory>,
        /// The replicas of every split under the root.
        replicas: Arc<Replicas>,
    },
    /// Procedural episodes of one series: the language levels read the template language of
    /// an ALFRED root written from `language_episodes` of them into the run folder.
    Procedural {
        /// The series.
        series: u64,
        /// Episodes whose language the PCC and the OEM learn from.
        language_episodes: usize,
    },
}

impl AgentData {
    /// ALFRED's train split under `root`, with the replicas of every split.
    pub fn alfred(root: &Path) -> Result<AgentData, OrchestratorError> {
        let at = |e: &dyn std::fmt::Display| OrchestratorError::Level {
            path: root.to_path_buf(),
            message: format!("reading the ALFRED root: {e}"),
        };
        let opened = AlfredRoot::open(root).map_err(|e| at(&e))?;
        let mut splits = Vec::new();
        for split in opened.splits().map_err(|e| at(&e))? {
            let data = opened
                .load_split(&split, LoadOptions::default())
                .map_err(|e| at(&e))?;
            splits.push((split, data.trajectories));
        }
        let get = |name: &str| {
            splits
                .iter()
                .find(|(s, _)| s == name)
                .map(|(_, t)| t.clone())
                .ok_or_else(|| at(&format!("no {name} split")))
        };
        let (train, valid) = (get("train")?, get("valid_seen").unwrap_or_default());
        Ok(AgentData::Alfred {
            root: root.to_path_buf(),
            train,
            valid,
            // ALFRED's own reachable positions join the replicas' free cells where the root
            // has them, as in every other command (hacr-episodes' `AlfredData`).
            replicas: Arc::new(match root.join("layouts") {
                layouts if layouts.is_dir() => Replicas::with_layouts(splits, &layouts),
                _ => Replicas::new(splits),
            }),
        })
    }

    /// The episodes every level but the language ones learns from.
    fn source(&self) -> Result<Source, OrchestratorError> {
        Ok(match self {
            AgentData::Alfred { replicas, .. } => Source::replicas(Arc::clone(replicas), "train")?,
            AgentData::Procedural { series, .. } => Source::procedural(*series),
        })
    }

    /// The procedural series the encoder's procedural frames come from (the data's own
    /// series, or series 1 beside ALFRED).
    fn procedural_series(&self) -> u64 {
        match self {
            AgentData::Alfred { .. } => 1,
            AgentData::Procedural { series, .. } => *series,
        }
    }

    /// In words, for the manifest.
    fn describe(&self) -> String {
        match self {
            AgentData::Alfred { root, .. } => format!("ALFRED train split of {}", root.display()),
            AgentData::Procedural { series, .. } => format!("procedural series {series}"),
        }
    }

    /// What the stages' settings record of the data: where it lies is left out, so a rerun
    /// from another folder, or with the root given by another path, continues the run.
    fn identity(&self) -> String {
        match self {
            AgentData::Alfred { train, .. } => {
                format!("ALFRED train split ({} trajectories)", train.len())
            }
            AgentData::Procedural { series, .. } => format!("procedural series {series}"),
        }
    }
}

/// The settings of every stage. [`AgentRecipe::alfred`] is `train-agent`'s default, sized for
/// 150 minutes on 2 cores; [`AgentRecipe::tiny`] runs the same stages in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentRecipe {
    /// Seeds every level's weights, order and augmentation.
    pub seed: u64,
    /// Threads, recorded in the manifests.
    pub threads: usize,
    /// Floor plans left out of every stage (an unseen stand-in, scored on their episodes).
    pub excluded_scenes: Vec<i64>,
    /// The PCC's and the OEM's preset.
    pub language_preset: LanguagePreset,
    /// Epochs of the PCC and the OEM.
    pub language_epochs: usize,
    /// The encoder's pre-training.
    pub encoder: EncoderStage,
    /// The masker's segmenter and region classifier.
    pub masker: MaskerStage,
    /// The master.
    pub master: LevelStage<NavSizes>,
    /// DAgger rounds on the master (none with 0 rounds).
    pub dagger: DaggerStage,
    /// The seven interaction policies.
    pub policies: PoliciesStage,
    /// The gate's threshold chosen on the agent's own gate events on train trajectories.
    #[serde(default)]
    pub gate: GateStage,
    /// The flat baseline (the policies' sizes), trained only when asked for.
    pub flat: Option<LevelStage<Sizes>>,
    /// Not a setting: whether an unfinished level continues from its checkpoint
    /// (`train-agent` always does; the quickstart without `--resume` trains afresh).
    #[serde(skip, default = "resumes")]
    pub resume: bool,
}

fn resumes() -> bool {
    true
}

/// The PCC's and the OEM's sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LanguagePreset {
    /// BiLSTM 128 per direction (`train-pcc`'s and `train-oem`'s default).
    Standard,
    /// The tests' and the quickstart's small sizes.
    Fast,
}

/// The encoder's stage: frames of the source (and procedural frames beside them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EncoderStage {
    /// Trajectories spread over the source (0: all).
    pub trajectories: usize,
    /// Procedural episodes added (with ALFRED).
    pub procedural: usize,
    /// One frame every this many states.
    pub every: usize,
    /// Held-out episodes of the other split whose frames score the auxiliary task.
    pub held_out: usize,
    /// Epochs.
    pub epochs: usize,
}

/// The masker's stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MaskerStage {
    /// Trajectories whose interaction frames train the segmenter.
    pub trajectories: usize,
    /// Epochs of the segmenter (0: no masker; the agent then runs with the simulator's
    /// instances only).
    pub epochs: usize,
    /// Other trajectories whose proposals fit the region classifier.
    pub region_trajectories: usize,
    /// Epochs of the region classifier.
    pub region_epochs: usize,
    /// Both also train on the frames of every this-many-th navigation state (0: the
    /// interactions' alone, as before this setting).
    #[serde(default)]
    pub navigation_every: usize,
}

/// The policies' stage: the level's trajectories, epochs, sizes and copies, and what the
/// policies read and learn from beyond the expert's runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoliciesStage {
    /// Trajectories, epochs, sizes and copies.
    #[serde(flatten)]
    pub level: LevelStage<Sizes>,
    /// The class heads read the object in hand (`train-subgoal --memory`).
    #[serde(default)]
    pub memory: bool,
    /// The class heads read the plan's object, the OEM's class of the subtask
    /// (`train-subgoal --plan-object`).
    #[serde(default)]
    pub plan_object: bool,
    /// A run from a perturbed start beside each expert run; the policies move and look too
    /// (`train-subgoal --perturbed`).
    #[serde(default)]
    pub perturbed: bool,
}

impl PoliciesStage {
    /// The stage of `level` reading the expert's runs only, as before the switches existed.
    pub fn plain(level: LevelStage<Sizes>) -> PoliciesStage {
        PoliciesStage {
            level,
            memory: false,
            plan_object: false,
            perturbed: false,
        }
    }
}

/// The DAgger stage: the rounds, and the expert trajectories (of the master's) whose states join
/// the aggregate, their features cached in the run while the stage runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DaggerStage {
    /// Expert trajectories in the aggregate.
    pub expert: usize,
    /// The rounds' settings.
    #[serde(flatten)]
    pub rounds: DaggerConfig,
}

impl DaggerStage {
    /// No DAgger stage.
    pub fn off() -> DaggerStage {
        DaggerStage {
            expert: 0,
            rounds: DaggerConfig::default(),
        }
    }
}

/// The gate's stage: the finished agent with its own masker, every gate passing, run on
/// trajectories of the training source; their gate events choose the threshold that
/// `eval --masker learned` takes ([`hacr_orchestrator::run_calibration`]). Skipped without a
/// masker or with 0 trajectories.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GateStage {
    /// Trajectories spread over the training source (each annotation an episode).
    pub trajectories: usize,
}

/// A learned level's stage: how many trajectories, epochs, sizes and augmentation copies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LevelStage<S> {
    /// Trajectories spread over the source (0: all).
    pub trajectories: usize,
    /// Epochs.
    pub epochs: usize,
    /// Layer sizes.
    pub sizes: S,
    /// Channel-shuffled copies (the master's: beside the originals; the policies': in all).
    pub copies: usize,
}

impl AgentRecipe {
    /// `train-agent`'s defaults on ALFRED.
    pub fn alfred() -> AgentRecipe {
        AgentRecipe {
            seed: 1,
            threads: 2,
            excluded_scenes: Vec::new(),
            language_preset: LanguagePreset::Standard,
            language_epochs: 4,
            encoder: EncoderStage {
                trajectories: 1000,
                procedural: 300,
                every: 3,
                held_out: 100,
                epochs: 6,
            },
            // Every 8th navigation state's frame beside the interactions' (issue 38): 86.63%
            // of valid_seen's interactions hit against 85.77%, the whole agent with this masker
            // 15.37% SR against 13.41% (16.95% with its own calibrated gate), the stage 28.5
            // minutes against 26.4 (docs/results/agent.md).
            masker: MaskerStage {
                trajectories: 1000,
                epochs: 3,
                region_trajectories: 1000,
                region_epochs: 20,
                navigation_every: 8,
            },
            // 4,600 of the 6,574 trajectories: their five views of every state, one byte a
            // value, take 3.5 GB, inside the 4 GB a stage may keep on disk (all of them: 5.0 GB).
            // Five epochs give about the updates four epochs of all of them gave.
            master: LevelStage {
                trajectories: 4600,
                epochs: 5,
                sizes: NavSizes::SMALL,
                copies: 0,
            },
            // Off: three rounds (`--set dagger.rounds=3`, 1,000 trajectories each, 1,500 expert
            // trajectories beside them) raise the GotoLocation SR but not yet the whole agent's
            // (docs/results/navigation.md).
            dagger: DaggerStage {
                expert: 1500,
                rounds: DaggerConfig::default(),
            },
            // The object in hand (issue 39): 96.38% mean subgoal SR against 93.45%, and the
            // whole agent 41.59% against 39.51%; with the plan's object too, 98.14% and the
            // ladder row 93.54% against 84.15% (docs/results/policies.md).
            policies: PoliciesStage {
                memory: true,
                plan_object: true,
                ..PoliciesStage::plain(LevelStage {
                    trajectories: 0,
                    epochs: 4,
                    sizes: Sizes::SMALL,
                    copies: 2,
                })
            },
            // The threshold of the highest SR among 0, 0.02, 0.1 and 0.3 on 150 trajectories
            // passed 95% of the gates with the object in view (hacr-orchestrator's
            // GATE_RECALL); 150 took 5.5 minutes in runs/agent2 (docs/results/agent.md).
            gate: GateStage { trajectories: 150 },
            flat: None,
            resume: true,
        }
    }

    /// The same stages at a size a test runs in seconds (procedural episodes).
    pub fn tiny() -> AgentRecipe {
        AgentRecipe {
            language_epochs: 1,
            encoder: EncoderStage {
                trajectories: 6,
                procedural: 0,
                every: 2,
                held_out: 2,
                epochs: 1,
            },
            masker: MaskerStage {
                trajectories: 6,
                epochs: 1,
                region_trajectories: 6,
                region_epochs: 2,
                navigation_every: 0,
            },
            master: LevelStage {
                trajectories: 8,
                epochs: 2,
                sizes: NavSizes::TINY,
                copies: 1,
            },
            dagger: DaggerStage {
                expert: 8,
                rounds: DaggerConfig {
                    rounds: 1,
                    trajectories: 8,
                    max_steps: 10,
                    epochs: 1,
                    slice: 4,
                    ..DaggerConfig::default()
                },
            },
            policies: PoliciesStage {
                memory: true,
                plan_object: true,
                ..PoliciesStage::plain(LevelStage {
                    trajectories: 30,
                    epochs: 1,
                    sizes: Sizes::TINY,
                    copies: 2,
                })
            },
            gate: GateStage { trajectories: 3 },
            ..AgentRecipe::alfred()
        }
    }

    /// The flat baseline at the policies' sizes and copies over `trajectories` episodes.
    pub fn with_flat(mut self, trajectories: usize, epochs: usize) -> AgentRecipe {
        self.flat = Some(LevelStage {
            trajectories,
            epochs,
            ..self.policies.level
        });
        self
    }
}

/// One stage as the manifest records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// The settings it was started with.
    pub settings: Value,
    /// Whether it finished.
    pub done: bool,
    /// Seconds of the invocations that ran it to the end (a killed invocation's time is not
    /// recorded).
    pub seconds: f64,
    /// The folders it wrote, relative to the run folder.
    pub checkpoints: Vec<String>,
    /// The hash of the encoder weights it read, for the levels that read features.
    pub encoder_hash: Option<String>,
    /// What it learned from, in words.
    pub data: String,
    /// Its figure, in words.
    pub figure: String,
}

/// `RUN/train-agent.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentManifest {
    /// [`AGENT_FORMAT`].
    pub format: u32,
    /// The data, in words.
    pub data: String,
    /// The stages in the order they ran.
    pub stages: BTreeMap<String, StageRecord>,
}

/// One row of the timing table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageRow {
    /// The stage.
    pub stage: String,
    /// `trained`, or `done before` for a stage an earlier invocation finished.
    pub status: String,
    /// What it learned from.
    pub data: String,
    /// Its seconds.
    pub seconds: f64,
    /// Its figure.
    pub figure: String,
}

/// What [`train_agent`] did.
#[derive(Debug, Clone, Serialize)]
pub struct AgentReport {
    /// The run folder.
    pub run: PathBuf,
    /// Every stage, in order.
    pub stages: Vec<StageRow>,
}

impl AgentReport {
    /// Seconds of every stage together.
    pub fn total_seconds(&self) -> f64 {
        self.stages.iter().map(|s| s.seconds).sum()
    }

    /// The timing table: stage, status, minutes, figure, and the total.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&["stage", "status", "trained on", "minutes", "figure"]);
        for s in &self.stages {
            table.row(vec![
                s.stage.clone(),
                s.status.clone(),
                s.data.clone(),
                format!("{:.1}", s.seconds / 60.0),
                s.figure.clone(),
            ]);
        }
        table.row(vec![
            "all".into(),
            String::new(),
            String::new(),
            format!("{:.1}", self.total_seconds() / 60.0),
            String::new(),
        ]);
        table
    }
}

/// What a stage's work gives back.
struct Outcome {
    checkpoints: Vec<String>,
    encoder_hash: Option<String>,
    data: String,
    figure: String,
}

/// The manifest being kept up to date on disk.
struct Stages<'a> {
    run: &'a Path,
    manifest: AgentManifest,
    rows: Vec<StageRow>,
}

fn manifest_error(path: &Path, message: String) -> OrchestratorError {
    OrchestratorError::Level {
        path: path.to_path_buf(),
        message,
    }
}

/// The first setting where `a` and `b` differ, as `path: was -> now`.
fn first_difference(path: &str, a: &Value, b: &Value) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let (u, v) = (
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                );
                let at = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                first_difference(&at, u, v)
            })
        }
        _ if a == b => None,
        // A switch or count added to a stage after it was recorded is absent there, and off.
        (Value::Null, v) | (v, Value::Null) if *v == json!(false) || *v == json!(0) => None,
        _ => Some(format!("{path}: {a} -> {b}")),
    }
}

impl<'a> Stages<'a> {
    /// Reads the run's manifest (a fresh one for a new folder), refusing another format.
    fn open(run: &'a Path, data: &AgentData) -> Result<Stages<'a>, OrchestratorError> {
        let path = run.join(AGENT_MANIFEST);
        let manifest = if path.is_file() {
            let text = std::fs::read_to_string(&path)
                .map_err(|e| manifest_error(&path, format!("reading: {e}")))?;
            let format = serde_json::from_str::<Value>(&text)
                .map_err(|e| manifest_error(&path, format!("not JSON: {e}")))?
                .get("format")
                .and_then(Value::as_u64);
            if format != Some(u64::from(AGENT_FORMAT)) {
                return Err(manifest_error(
                    &path,
                    format!(
                        "written by another version of train-agent (format {}, this one reads {AGENT_FORMAT}): train into a new --out",
                        format.map_or("missing".into(), |f| f.to_string())
                    ),
                ));
            }
            serde_json::from_str(&text).map_err(|e| manifest_error(&path, e.to_string()))?
        } else {
            AgentManifest {
                format: AGENT_FORMAT,
                data: data.describe(),
                stages: BTreeMap::new(),
            }
        };
        Ok(Stages {
            run,
            manifest,
            rows: Vec::new(),
        })
    }

    fn save(&self) -> Result<(), OrchestratorError> {
        let path = self.run.join(AGENT_MANIFEST);
        let text = serde_json::to_string_pretty(&self.manifest)
            .map_err(|e| manifest_error(&path, e.to_string()))?;
        hacr_nn::checkpoint::write_atomic(&path, text.as_bytes())
            .map_err(|e| manifest_error(&path, e.to_string()))
    }

    /// Runs stage `name` with `settings` unless it is done; a stage started or finished with
    /// other settings is refused.
    fn stage(
        &mut self,
        name: &str,
        settings: Value,
        work: impl FnOnce() -> Result<Outcome, OrchestratorError>,
    ) -> Result<(), OrchestratorError> {
        let path = self.run.join(AGENT_MANIFEST);
        if let Some(record) = self.manifest.stages.get(name) {
            if let Some(diff) = first_difference("", &record.settings, &settings) {
                let state = if record.done { "finished" } else { "started" };
                return Err(manifest_error(
                    &path,
                    format!(
                        "stage {name} was {state} with other settings ({diff}): rerun with the same settings, or train into a new --out"
                    ),
                ));
            }
            if record.done {
                for dir in &record.checkpoints {
                    let manifest = self.run.join(dir).join(hacr_nn::checkpoint::MANIFEST_FILE);
                    if !manifest.is_file() {
                        return Err(manifest_error(
                            &manifest,
                            format!("stage {name} is recorded finished but its checkpoint is missing: train into a new --out"),
                        ));
                    }
                }
                self.rows.push(StageRow {
                    stage: name.into(),
                    status: "done before".into(),
                    data: record.data.clone(),
                    seconds: record.seconds,
                    figure: record.figure.clone(),
                });
                return Ok(());
            }
        }
        self.manifest.stages.insert(
            name.to_string(),
            StageRecord {
                settings,
                done: false,
                seconds: 0.0,
                checkpoints: Vec::new(),
                encoder_hash: None,
                data: String::new(),
                figure: String::new(),
            },
        );
        self.save()?;
        let started = Instant::now();
        // The stage's own error names its file; the stage is named beside it, and the
        // manifest keeps the stage unfinished, so a rerun resumes it.
        let outcome = work().map_err(|e| {
            manifest_error(
                &self.run.join(name),
                format!("stage {name} stopped: {e}; fix the cause and rerun the same command to resume it"),
            )
        })?;
        let seconds = started.elapsed().as_secs_f64();
        let record = self.manifest.stages.get_mut(name).expect("inserted above");
        record.done = true;
        record.seconds += seconds;
        record.checkpoints = outcome.checkpoints;
        record.encoder_hash = outcome.encoder_hash;
        record.data = outcome.data.clone();
        record.figure = outcome.figure.clone();
        self.save()?;
        self.rows.push(StageRow {
            stage: name.into(),
            status: "trained".into(),
            data: outcome.data,
            seconds,
            figure: outcome.figure,
        });
        Ok(())
    }
}

fn level_error(path: &Path, what: &str, e: impl std::fmt::Display) -> OrchestratorError {
    OrchestratorError::Level {
        path: path.to_path_buf(),
        message: format!("{what}: {e}"),
    }
}

/// The settings a stage is recorded with: the recipe's common settings and its own.
fn settings(recipe: &AgentRecipe, data: &AgentData, stage: Value) -> Value {
    json!({
        "data": data.identity(),
        "seed": recipe.seed,
        "excluded_scenes": recipe.excluded_scenes,
        "stage": stage,
    })
}

/// Trains every level of the agent into `run` as `recipe` says, stage by stage (see the
/// module's documentation), and returns the timing table's rows.
pub fn train_agent(
    run: &Path,
    data: &AgentData,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<AgentReport, OrchestratorError> {
    std::fs::create_dir_all(run).map_err(|e| level_error(run, "creating the run folder", e))?;
    let manifest = run.join(AGENT_MANIFEST);
    if !recipe.resume && manifest.is_file() {
        // Afresh: every stage is trained again.
        std::fs::remove_file(&manifest).map_err(|e| level_error(&manifest, "removing", e))?;
    }
    let mut stages = Stages::open(run, data)?;
    let source = data.source()?.without_scenes(&recipe.excluded_scenes);
    let (train, valid) = language_data(run, data, recipe, progress)?;
    let language = json!({"epochs": recipe.language_epochs, "preset": recipe.language_preset});
    let texts = (train.as_slice(), valid.as_slice());
    stages.stage("pcc", settings(recipe, data, language.clone()), || {
        language_stage(Language::Pcc, run, texts, recipe, progress)
    })?;
    stages.stage("oem", settings(recipe, data, language), || {
        language_stage(Language::Oem, run, texts, recipe, progress)
    })?;
    let encoder = json!(recipe.encoder);
    stages.stage("encoder", settings(recipe, data, encoder), || {
        encoder_stage(run, data, &source, recipe, progress)
    })?;
    let masker = json!(recipe.masker);
    stages.stage("masker", settings(recipe, data, masker), || {
        masker_stage(run, &source, recipe, progress)
    })?;
    let master = json!(recipe.master);
    stages.stage("master", settings(recipe, data, master), || {
        master_stage(run, &source, recipe, progress)
    })?;
    if recipe.dagger.rounds.rounds > 0 {
        let dagger = json!(recipe.dagger);
        stages.stage("dagger", settings(recipe, data, dagger), || {
            dagger_stage(run, &source, recipe, progress)
        })?;
    }
    let policies = json!(recipe.policies);
    stages.stage("policies", settings(recipe, data, policies), || {
        policy_stage(run, &source, recipe, PolicyKind::seven(), recipe.policies)
            .and_then(|(options, _)| policy_outcome(run, &source, &options, progress))
    })?;
    if recipe.masker.epochs > 0 && recipe.gate.trajectories > 0 {
        stages.stage("gate", settings(recipe, data, json!(recipe.gate)), || {
            gate_stage(run, &source, recipe, progress)
        })?;
    }
    if let Some(flat) = recipe.flat {
        stages.stage("flat", settings(recipe, data, json!(flat)), || {
            let flat = PoliciesStage::plain(flat);
            let (options, _) = policy_stage(run, &source, recipe, vec![PolicyKind::Flat], flat)?;
            policy_outcome(&run.join("flat"), &source, &options, progress)
        })?;
    }
    Ok(AgentReport {
        run: run.to_path_buf(),
        stages: stages.rows,
    })
}

/// The language levels' train and held-out trajectories (without the left-out floor plans):
/// ALFRED's train and valid_seen, or an ALFRED root written from the procedural series into
/// `run/language-data`.
fn language_data(
    run: &Path,
    data: &AgentData,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<(Vec<Trajectory>, Vec<Trajectory>), OrchestratorError> {
    let (train, valid) = match data {
        AgentData::Alfred { train, valid, .. } => (train.clone(), valid.clone()),
        AgentData::Procedural {
            series,
            language_episodes,
        } => {
            let dir = run.join("language-data");
            write_procedural_root(&dir, *series, *language_episodes, 3, progress)?;
            let root =
                AlfredRoot::open(&dir).map_err(|e| level_error(&dir, "procedural root", e))?;
            let load = |split: &str| {
                root.load_split(split, LoadOptions { strict: true })
                    .map(|s| s.trajectories)
                    .map_err(|e| level_error(&dir, split, e))
            };
            (load("train")?, load("valid_seen")?)
        }
    };
    Ok((off_scenes(train, &recipe.excluded_scenes), valid))
}

/// The two language levels, trained the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Language {
    Pcc,
    Oem,
}

/// Trains the PCC or the OEM into `run` on `train`'s annotations and scores it on `valid`.
fn language_stage(
    level: Language,
    run: &Path,
    (train, valid): (&[Trajectory], &[Trajectory]),
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let fast = recipe.language_preset == LanguagePreset::Fast;
    let (epochs, seed) = (recipe.language_epochs, recipe.seed);
    let data = BTreeMap::from([("excluded_scenes".to_string(), json!(recipe.excluded_scenes))]);
    let name = format!("{level:?}").to_uppercase();
    progress.phase(&format!("training the {name}"), epochs as u64);
    let mut shown = |p: hacr_language::Progress| {
        if p.step == p.steps {
            progress.advance(1);
            progress.message(&format!("{name}: epoch {} loss {:.4}", p.epoch, p.loss));
        }
    };
    let failed = |what: &str| {
        let what = format!("{what} the {name}");
        move |e: &dyn std::fmt::Display| level_error(run, &what, e)
    };
    let (component, texts, figure) = match level {
        Language::Pcc => {
            let mut config = if fast {
                PccConfig::fast()
            } else {
                PccConfig::standard()
            };
            (config.train.epochs, config.train.seed) = (epochs, seed);
            train_pcc(train, &config, run, recipe.resume, data, &mut shown)
                .map_err(|e| failed("training")(&e))?;
            let pcc = Pcc::load(run).map_err(|e| failed("loading")(&e))?;
            let figure = match valid.is_empty() {
                true => String::new(),
                false => {
                    let s = evaluate_pcc(&pcc, "valid_seen", valid)
                        .map_err(|e| failed("scoring")(&e))?;
                    format!(
                        "valid_seen instruction accuracy {}, exact plans {}",
                        percent(s.accuracy),
                        percent(s.exact_plan_accuracy)
                    )
                }
            };
            (hacr_pcc::COMPONENT, "instructions", figure)
        }
        Language::Oem => {
            let mut config = if fast {
                OemConfig::fast()
            } else {
                OemConfig::standard()
            };
            (config.train.epochs, config.train.seed) = (epochs, seed);
            train_oem(train, &config, run, recipe.resume, data, &mut shown)
                .map_err(|e| failed("training")(&e))?;
            let oem = Oem::load(run).map_err(|e| failed("loading")(&e))?;
            let figure = match valid.is_empty() {
                true => String::new(),
                false => {
                    let s = evaluate_oem(&oem, "valid_seen", valid)
                        .map_err(|e| failed("scoring")(&e))?;
                    format!("valid_seen object accuracy {}", percent(s.accuracy))
                }
            };
            (hacr_master_policy::COMPONENT, "subtasks", figure)
        }
    };
    Ok(Outcome {
        checkpoints: vec![component.into()],
        encoder_hash: None,
        data: format!("{} trajectories' {texts}", train.len()),
        figure,
    })
}

fn encoder_stage(
    run: &Path,
    data: &AgentData,
    source: &Source,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let stage = recipe.encoder;
    let trained = train_encoder(
        source,
        run,
        &EncoderTraining {
            trajectories: stage.trajectories,
            procedural: stage.procedural,
            procedural_seed: data.procedural_series(),
            every: stage.every,
            held_out_split: "valid_seen".into(),
            held_out: stage.held_out,
            train: PretrainConfig {
                epochs: stage.epochs,
                seed: recipe.seed,
                ..PretrainConfig::default()
            },
            resume: recipe.resume,
            threads: recipe.threads,
        },
        progress,
    )?;
    let record = EncoderRecord::compact(run)?;
    Ok(Outcome {
        checkpoints: vec![hacr_vision::COMPONENT.into()],
        encoder_hash: hash_of(&record),
        data: format!("{} frames: {}", trained.frames, trained.sources.join("; ")),
        figure: format!(
            "held-out occupancy F1 {} ({} frames of {})",
            percent(trained.held_out.f1),
            trained.held_out.frames,
            trained.held_out_source
        ),
    })
}

fn hash_of(record: &EncoderRecord) -> Option<String> {
    match record {
        EncoderRecord::Compact { hash, .. } | EncoderRecord::ResNet18 { hash, .. } => {
            Some(hash.clone())
        }
        _ => None,
    }
}

fn masker_stage(
    run: &Path,
    source: &Source,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let stage = recipe.masker;
    if stage.epochs == 0 {
        return Ok(Outcome {
            checkpoints: Vec::new(),
            encoder_hash: None,
            data: String::new(),
            figure: "no masker (the agent runs with the simulator's instances)".into(),
        });
    }
    let segmenter = train_segmenter(
        source,
        run,
        &SegmenterTraining {
            trajectories: stage.trajectories,
            layers: SegmenterConfig::default(),
            init: None,
            train: MaskerTrainConfig {
                epochs: stage.epochs,
                seed: recipe.seed,
                ..MaskerTrainConfig::default()
            },
            navigation_every: stage.navigation_every,
            resume: recipe.resume,
            threads: recipe.threads,
        },
        progress,
    )?;
    let regions = train_regions(
        source,
        run,
        &RegionTraining {
            trajectories: stage.region_trajectories,
            train: RegionTrainConfig {
                epochs: stage.region_epochs,
                seed: recipe.seed,
                ..RegionTrainConfig::default()
            },
            navigation_every: stage.navigation_every,
            resume: recipe.resume,
            threads: recipe.threads,
        },
        progress,
    )?;
    let cells = segmenter
        .epochs
        .last()
        .map_or(0.0, |e| e.object_cell_accuracy);
    let query = regions.epochs.last().map_or(0.0, |e| e.query_accuracy);
    Ok(Outcome {
        checkpoints: vec![
            hacr_mask_rcnn_adapter::COMPONENT.into(),
            hacr_mask_rcnn_adapter::regions::REGION_COMPONENT.into(),
        ],
        encoder_hash: None,
        data: format!(
            "{} frames of {} episodes, then {} proposals of {} others",
            segmenter.frames, segmenter.episodes, regions.proposals, regions.episodes
        ),
        figure: format!(
            "training object cells {}, region queries {}",
            percent(cells),
            percent(query)
        ),
    })
}

/// Builds (or resumes) a stage's u8 feature cache of `episodes` by `encoder` (recorded as
/// `record`) in `dir` (`what`, for errors) with `copies` shuffled copies seeded by `seed`. The
/// master checks a cache against its split; which trajectories it holds is the stage's own
/// setting, recorded in the run's manifest.
fn stage_cache(
    source: &Source,
    episodes: &[usize],
    record: &EncoderRecord,
    encoder: &hacr_vision::Backbone,
    (dir, what, copies, seed): (&Path, &str, usize, u64),
    progress: &dyn Progress,
) -> Result<(), OrchestratorError> {
    let config = cache_config(
        source.split().unwrap_or("train"),
        32,
        hash_of(record).unwrap_or_default(),
        encoder.channels(),
        (copies, seed),
        CacheDtype::U8,
    );
    let mut writer = CacheWriter::open(dir, config).map_err(|e| level_error(dir, what, e))?;
    build_cache(source, episodes, &mut writer, encoder, progress)?;
    Ok(())
}

fn master_stage(
    run: &Path,
    source: &Source,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let stage = recipe.master;
    let record = EncoderRecord::compact(run)?;
    let episodes = source.spread(stage.trajectories)?;
    // ALFRED's states are too many to hold in memory: their views are cached on disk while the
    // master trains, and the cache is removed once it is.
    let features = if source.is_alfred() {
        let dir = run.join(MASTER_FEATURES);
        let encoder = record.open()?;
        let what = "the master's feature cache";
        let cache = (dir.as_path(), what, stage.copies, recipe.seed);
        stage_cache(source, &episodes, &record, &encoder, cache, progress)?;
        Some(dir)
    } else {
        None
    };
    let options = MasterTraining {
        preset: NavPreset::Paper,
        views: Views::Panoramic,
        reading: Reading::Subtasks,
        sizes: stage.sizes,
        train: NavTrainConfig {
            epochs: stage.epochs,
            seed: recipe.seed,
            object_source: ObjectSource::Gt,
            ..NavTrainConfig::default()
        },
        episodes,
        excluded_scenes: recipe.excluded_scenes.clone(),
        encoder: record.clone(),
        features: features.clone(),
        copies: stage.copies,
        oem: None,
        resume: recipe.resume,
        snapshots: None,
        dagger: None,
    };
    let master = train_master(source, run, &options, progress)?;
    if let Some(dir) = features {
        std::fs::remove_dir_all(&dir)
            .map_err(|e| level_error(&dir, "removing the master's feature cache", e))?;
    }
    Ok(Outcome {
        checkpoints: vec![hacr_master_policy::NAV_COMPONENT.into()],
        encoder_hash: hash_of(&record),
        data: format!(
            "{} navigation steps of {} episodes",
            master.steps, master.episodes
        ),
        figure: master.epochs.last().map_or(String::new(), |e| {
            format!(
                "training action accuracy {}, MANIPULATE recall {}",
                percent(e.action_accuracy),
                percent(e.manipulate_recall)
            )
        }),
    })
}

/// DAgger on the run's master: its rounds drive the master's trajectories and score a slice of
/// the others; the expert trajectories' features are cached in the run while the rounds run.
fn dagger_stage(
    run: &Path,
    source: &Source,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let stage = recipe.dagger;
    let record = EncoderRecord::compact(run)?;
    let encoder = record.open()?;
    let trajectories = source.spread(recipe.master.trajectories)?;
    let (pool, slice) = dagger_slice(source, &trajectories, stage.rounds.slice);
    let expert = spread_over(&pool, stage.expert);
    let labelled = nav_episodes(
        source,
        &expert,
        NavPreset::Paper,
        Reading::Subtasks,
        progress,
    )?;
    let cache_dir = run.join(DAGGER_FEATURES);
    let memory;
    let cache;
    let features: &dyn StateFeatures = if source.is_alfred() {
        let what = "the DAgger stage's expert features";
        let spec = (cache_dir.as_path(), what, 0, recipe.seed);
        stage_cache(source, &expert, &record, &encoder, spec, progress)?;
        cache = FeatureCache::open(&cache_dir).map_err(|e| level_error(&cache_dir, what, e))?;
        &cache
    } else {
        memory = encode_episodes(source, &expert, &encoder, 0, recipe.seed, progress)?.0;
        &memory
    };
    let data = ExpertData {
        episodes: &labelled.episodes,
        features,
    };
    let report = run_dagger(source, run, data, (&pool, &slice), &stage.rounds, progress)?;
    if cache_dir.exists() {
        std::fs::remove_dir_all(&cache_dir).map_err(|e| {
            level_error(&cache_dir, "removing the DAgger stage's expert features", e)
        })?;
    }
    let last = report.rounds.last();
    Ok(Outcome {
        checkpoints: vec![format!(
            "{DAGGER_DIR}/{}",
            hacr_master_policy::NAV_COMPONENT
        )],
        encoder_hash: hash_of(&record),
        data: format!(
            "{} rounds over {} trajectories: {} labelled states, beside {} expert trajectories",
            report.rounds.len(),
            pool.len(),
            report.rounds.iter().map(|r| r.tally.states).sum::<usize>(),
            labelled.episodes.len()
        ),
        figure: format!(
            "slice GotoLocation SR {} teacher-forced, {} after DAgger ({} GotoLocations)",
            percent(report.teacher_forced.sr),
            last.map_or("-".into(), |r| percent(r.slice.sr)),
            report.teacher_forced.evals
        ),
    })
}

/// The agent of `run` with its own masker and every gate passing, run on the gate stage's
/// trajectories into [`RUN_GATE_EPISODES`] (resumed after a kill like any evaluation), and the
/// threshold its gate events give.
fn gate_stage(
    run: &Path,
    source: &Source,
    recipe: &AgentRecipe,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let mut config = AgentConfig::preset(hacr_orchestrator::Preset::Paper);
    (config.gate_min_score, config.seed) = (0.0, recipe.seed);
    let job = AgentEval {
        run: run.to_path_buf(),
        levels: LevelRuns::all_in(run),
        masker: "learned".into(),
        episodes: source.spread(recipe.gate.trajectories)?,
        shard: None,
        episodes_file: Some(run.join(RUN_GATE_EPISODES)),
        resume: true,
        workers: recipe.threads.max(1),
    };
    let done = prepare_eval(source, &job, &config)?.run(source, &config, progress)?;
    let events: Vec<GateScore> = done
        .outcome
        .records
        .iter()
        .flat_map(|r| r.gate_scores.iter().copied())
        .collect();
    let figure = match events.is_empty() {
        true => "no gate event: eval keeps the preset's threshold".to_string(),
        false => GateCalibration::choose(&source.name(), &events)?.summary(),
    };
    let overall = &done.outcome.report.overall;
    Ok(Outcome {
        checkpoints: Vec::new(),
        encoder_hash: None,
        data: format!(
            "{} episodes of {} {}, SR {} with every gate passing",
            done.outcome.records.len(),
            job.episodes.len(),
            source.describe(),
            percent(overall.sr)
        ),
        figure,
    })
}

/// The training of the policies of `kinds` at `stage`, reading the run's encoder.
fn policy_stage(
    run: &Path,
    source: &Source,
    recipe: &AgentRecipe,
    kinds: Vec<PolicyKind>,
    stage: PoliciesStage,
) -> Result<(SubgoalTraining, EncoderRecord), OrchestratorError> {
    let record = EncoderRecord::compact(run)?;
    let (
        PoliciesStage {
            memory,
            plan_object,
            perturbed,
            ..
        },
        stage,
    ) = (stage, stage.level);
    let options = SubgoalTraining {
        kinds,
        preset: Preset::Paper,
        sizes: stage.sizes,
        train: PolicyTrainConfig {
            epochs: stage.epochs,
            seed: recipe.seed,
            ..PolicyTrainConfig::default()
        },
        episodes: source.spread(stage.trajectories)?,
        copies: stage.copies,
        encoder: record.clone(),
        reading: Reading::Subtasks,
        memory,
        plan_object,
        perturbed,
        resume: recipe.resume,
        snapshots: None,
    };
    Ok((options, record))
}

fn policy_outcome(
    dir: &Path,
    source: &Source,
    options: &SubgoalTraining,
    progress: &dyn Progress,
) -> Result<Outcome, OrchestratorError> {
    let trained = train_subgoals(source, dir, options, progress)?;
    let prefix = dir
        .strip_prefix(dir.parent().unwrap_or(dir))
        .ok()
        .filter(|p| p.as_os_str() == "flat");
    let checkpoints = trained
        .trained
        .iter()
        .map(|t| {
            let name = t
                .dir
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_string();
            match prefix {
                Some(p) => format!("{}/{name}", p.display()),
                None => name,
            }
        })
        .collect();
    let accuracy: Vec<f64> = trained
        .trained
        .iter()
        .filter_map(|t| t.epochs.last().map(|e| e.action_accuracy))
        .collect();
    Ok(Outcome {
        checkpoints,
        encoder_hash: hash_of(&options.encoder),
        data: format!(
            "{} samples of {} episodes, {} policies",
            trained.trained.iter().map(|t| t.samples).sum::<usize>(),
            options.episodes.len(),
            trained.trained.len()
        ),
        figure: format!(
            "mean training action accuracy {}",
            percent(accuracy.iter().sum::<f64>() / accuracy.len().max(1) as f64)
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_switch_absent_from_a_record_reads_as_off_and_any_other_change_is_named() {
        let before = json!({"stage": {"epochs": 4}});
        let off = json!({"stage": {"epochs": 4, "memory": false}});
        let on = json!({"stage": {"epochs": 4, "memory": true}});
        assert_eq!(first_difference("", &before, &off), None);
        let none = json!({"stage": {"epochs": 4, "every": 0}});
        assert_eq!(first_difference("", &none, &before), None);
        let some = json!({"stage": {"epochs": 4, "every": 8}});
        assert_eq!(
            first_difference("", &before, &some).as_deref(),
            Some("stage.every: null -> 8")
        );
        assert_eq!(
            first_difference("", &before, &on).as_deref(),
            Some("stage.memory: null -> true")
        );
        let more = json!({"stage": {"epochs": 6, "memory": false}});
        assert_eq!(
            first_difference("", &off, &more).as_deref(),
            Some("stage.epochs: 4 -> 6")
        );
    }
}
