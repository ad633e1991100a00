//! Training the navigation policy by behaviour cloning (hacr-model.md §6, §7): the samples
//! (an expert episode's navigation steps and one MANIPULATE per GotoLocation, one annotation's
//! subtask texts), the teacher-forced batches, the loss (action cross-entropy over valid
//! positions plus the two monitors' squared errors) and the resumable epoch loop.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use hacr_language::{TokenBatch, Vocab};
use hacr_nn::checkpoint::{self, open_with_vocabulary, EpochSaver};
use hacr_nn::decoder::{copy_for, index_tensor, masked_cross_entropy, Dropout};
use hacr_nn::{seeded_var_builder, EpochEnd, EpochLoop, StepAt, TrainSteps};
use hacr_types::{fnv1a_64, Manifest, ObjectClass, SeededRng};
use hacr_vision::FeatureCache;

use crate::nav_config::{NavAction, NavConfig, NavPreset, ObjectSource, Views, NAV_START_INDEX};
use crate::nav_net::{u32_tensor, NavNet};
use crate::NavError;

/// The component name of the master's checkpoint folder.
pub const NAV_COMPONENT: &str = "master";
/// The vocabulary file beside the master's weights.
pub const NAV_VOCAB_FILE: &str = checkpoint::VOCAB_FILE;

/// One step the master learns: the feature row (state) it sees, the action the expert took
/// (or MANIPULATE on the frame of the first interaction after a GotoLocation, or the stop
/// label on the final frame), the subtask it reads and the plan subgoal it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NavStep {
    /// The state's row in the episode's feature stack.
    pub state: usize,
    /// The label.
    pub action: NavAction,
    /// The subtask (the GotoLocation's rank among the plan's GotoLocations).
    pub subtask: usize,
    /// The plan subgoal the state belongs to (ALFRED's `high_idx`).
    pub subgoal: usize,
    /// The action that ran from this state when it was not the label (a DAgger state: the
    /// master's own action, the teacher's being the label); the next step is fed it as its
    /// previous action. `None`: the label ran (the expert's steps).
    #[serde(default)]
    pub executed: Option<NavAction>,
}

/// An expert episode as the master learns from it: its labelled steps (shared by its
/// annotations), each subtask's object class, and each annotation's subtask texts.
#[derive(Debug, Clone, PartialEq)]
pub struct NavEpisode {
    /// The trajectory key (or procedural name) its features are stored under.
    pub key: String,
    /// Rows of its feature stack (the expert's states and the final one).
    pub states: usize,
    /// The plan's subgoals, `NoOp` excluded.
    pub subgoals: usize,
    /// The steps in order; the stop label last in `mcr_parity` samples.
    pub steps: Vec<NavStep>,
    /// Per subtask, the class of its first interaction's target (the receptacle for Put).
    pub objects: Vec<ObjectClass>,
    /// Per usable annotation, one text per subtask.
    pub annotations: Vec<Vec<String>>,
    /// Per annotation, the OEM's class for each subtask text (empty when no OEM was run).
    pub predicted: Vec<Vec<ObjectClass>>,
}

impl NavEpisode {
    /// Checks that steps, subtasks and texts agree.
    pub fn check(&self) -> Result<(), NavError> {
        let bad = |m: String| Err(NavError::Invalid(format!("episode {}: {m}", self.key)));
        if self.steps.is_empty() {
            return bad("no steps".into());
        }
        if self.annotations.is_empty() {
            return bad("no annotation".into());
        }
        if let Some(a) = self
            .annotations
            .iter()
            .find(|a| a.len() != self.objects.len())
        {
            return bad(format!(
                "an annotation has {} subtask texts for {} subtasks",
                a.len(),
                self.objects.len()
            ));
        }
        if !self.predicted.is_empty()
            && (self.predicted.len() != self.annotations.len()
                || self.predicted.iter().any(|p| p.len() != self.objects.len()))
        {
            return bad("the OEM's predictions do not match the annotations".into());
        }
        if let Some(s) = self
            .steps
            .iter()
            .find(|s| s.state >= self.states || s.subtask >= self.objects.len())
        {
            return bad(format!(
                "step {s:?} lies outside {} states and {} subtasks",
                self.states,
                self.objects.len()
            ));
        }
        Ok(())
    }
}

/// What the master is fed and asked for at one training step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInput {
    /// The feature row it sees.
    pub state: usize,
    /// The subtask it reads: the step's own, so the step that emits MANIPULATE still reads
    /// subtask `j` and the next one reads `j + 1`.
    pub subtask: usize,
    /// The previous action's index: the action that ran at the step before (its label unless
    /// [`NavStep::executed`] says otherwise; `NAV_START_INDEX` at the first).
    pub previous: usize,
    /// The label's head index.
    pub label: usize,
    /// The subgoal monitor's target.
    pub subgoal_target: f32,
    /// The progress monitor's target: `(i + 1) / N` over the episode's `N` steps.
    pub progress_target: f32,
}

/// The teacher-forced inputs and targets of an episode's steps under `config`.
pub fn step_inputs(episode: &NavEpisode, config: &NavConfig) -> Vec<StepInput> {
    let n = episode.steps.len();
    let mut previous = NAV_START_INDEX;
    episode
        .steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let input = StepInput {
                state: s.state,
                subtask: s.subtask,
                previous,
                label: s.action.index(),
                subgoal_target: config.subgoal_target.value(s.subgoal, episode.subgoals),
                progress_target: (i + 1) as f32 / n as f32,
            };
            previous = s.executed.map_or(input.label, NavAction::index);
            input
        })
        .collect()
}

/// Where the features of an episode's states come from.
pub trait StateFeatures: Sync {
    /// The stack (states, 5, channels, cells) of copy `copy` of episode `key`, views in
    /// hacr-types' `View::ALL` order.
    fn load(&self, key: &str, copy: usize) -> Result<Tensor, NavError>;
    /// Copies of every stack (1: the original frames only).
    fn copies(&self) -> usize;
    /// Channels of each view's features.
    fn channels(&self) -> usize;
}

impl StateFeatures for FeatureCache {
    fn load(&self, key: &str, copy: usize) -> Result<Tensor, NavError> {
        let t = FeatureCache::load(self, key, copy)?;
        let (s, v, c, h, w) = t.dims5()?;
        Ok(t.reshape((s, v, c, h * w))?)
    }

    fn copies(&self) -> usize {
        1 + self.config().shuffled_copies
    }

    fn channels(&self) -> usize {
        self.config().channels
    }
}

/// Stacks held in memory (procedural episodes encoded on the spot, tests).
#[derive(Debug, Clone, Default)]
pub struct MemoryFeatures {
    /// Channels of each view.
    pub channels: usize,
    /// Per episode key, one (states, 5, channels, cells) stack per copy.
    pub stacks: BTreeMap<String, Vec<Tensor>>,
}

impl StateFeatures for MemoryFeatures {
    fn load(&self, key: &str, copy: usize) -> Result<Tensor, NavError> {
        self.stacks
            .get(key)
            .and_then(|copies| copies.get(copy))
            .cloned()
            .ok_or_else(|| NavError::Invalid(format!("no features for {key} copy {copy}")))
    }

    fn copies(&self) -> usize {
        self.stacks.values().map(Vec::len).min().unwrap_or(1).max(1)
    }

    fn channels(&self) -> usize {
        self.channels
    }
}

/// The optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavTrainConfig {
    /// Passes over the episodes; the last at a tenth of the rate.
    pub epochs: usize,
    /// Episodes per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seeds the weights, the order, the annotation and copy drawn and the dropout masks.
    pub seed: u64,
    /// Annotations of each episode seen per epoch (0: all of them; otherwise drawn afresh every
    /// epoch).
    pub annotations_per_epoch: usize,
    /// Where the object class fed to the master comes from.
    pub object_source: ObjectSource,
}

impl Default for NavTrainConfig {
    /// The defaults of `cargo xtask train-master`.
    fn default() -> NavTrainConfig {
        NavTrainConfig {
            epochs: 4,
            batch: 16,
            lr: 1e-3,
            seed: 1,
            annotations_per_epoch: 1,
            object_source: ObjectSource::Gt,
        }
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavEpoch {
    /// Epoch index from 0.
    pub epoch: usize,
    /// The learning rate.
    pub lr: f64,
    /// Mean loss per step.
    pub loss: f64,
    /// Share of valid positions whose action is predicted right (teacher-forced).
    pub action_accuracy: f64,
    /// Share of MANIPULATE labels predicted right.
    pub manipulate_recall: f64,
    /// Mean squared error of the subgoal monitor.
    pub subgoal_mse: f64,
    /// Mean squared error of the progress monitor.
    pub progress_mse: f64,
    /// Episodes trained per second.
    pub samples_per_s: f64,
}

/// The master with its weights and vocabulary.
#[derive(Clone)]
pub struct NavModel {
    /// The network.
    pub net: NavNet,
    /// Its variables.
    pub varmap: VarMap,
    /// The word vocabulary of its subtask texts.
    pub vocab: Vocab,
}

impl std::fmt::Debug for NavModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NavModel")
            .field("config", self.config())
            .field("vocab", &self.vocab.len())
            .finish_non_exhaustive()
    }
}

/// The teacher-forced tensors of one batch.
pub(crate) struct NavBatch {
    pub(crate) subtasks: TokenBatch,
    pub(crate) objects: Tensor,
    pub(crate) first: Tensor,
    /// (B, T) the subtask row each position reads.
    pub(crate) subtask: Tensor,
    /// (B, T, V, C, K).
    pub(crate) views: Tensor,
    /// (B, T) previous-action indices (teacher forcing).
    pub(crate) previous: Tensor,
    /// (B, T) action labels.
    pub(crate) actions: Tensor,
    /// (B, T) monitor targets.
    pub(crate) subgoal: Tensor,
    pub(crate) progress: Tensor,
    /// (B, T) 1 on valid positions.
    pub(crate) valid: Tensor,
    /// (B, T) 1 on MANIPULATE labels.
    pub(crate) manipulate: Tensor,
}

/// What one batch's loss came to.
pub(crate) struct NavLoss {
    pub(crate) loss: Tensor,
    pub(crate) right: f64,
    pub(crate) valid: f64,
    pub(crate) manipulate_right: f64,
    pub(crate) manipulate: f64,
    pub(crate) subgoal_se: f64,
    pub(crate) progress_se: f64,
}

impl NavModel {
    /// A fresh master of `config` seeded by `seed`, reading `vocab`.
    pub fn untrained(config: &NavConfig, vocab: Vocab, seed: u64) -> Result<NavModel, NavError> {
        if config.vocab_size != vocab.len() {
            return Err(NavError::Invalid(format!(
                "the config's vocab_size {} is not the vocabulary's {}",
                config.vocab_size,
                vocab.len()
            )));
        }
        let varmap = VarMap::new();
        let net = NavNet::new(config, seeded_var_builder(&varmap, seed, &Device::Cpu))?;
        Ok(NavModel { net, varmap, vocab })
    }

    /// The configuration.
    pub fn config(&self) -> &NavConfig {
        self.net.config()
    }

    /// Loads the master from `run/master/`, checking the manifest (component and the
    /// vocabulary's hash) and every tensor's name and shape.
    pub fn load(run: &Path) -> Result<NavModel, NavError> {
        let dir = run.join(NAV_COMPONENT);
        let (open, vocab) =
            open_with_vocabulary::<NavConfig, Vocab>(&dir, NAV_COMPONENT, "master", |config| {
                config.vocab_size
            })?;
        let (net, varmap) = open.load(|config, vb| NavNet::new(config, vb))?;
        Ok(NavModel { net, varmap, vocab })
    }

    /// The manifest of the master in `run/master/`, unchecked beyond its component.
    pub fn manifest(run: &Path) -> Result<Manifest, NavError> {
        Ok(checkpoint::read_manifest(
            &run.join(NAV_COMPONENT),
            NAV_COMPONENT,
            None,
        )?)
    }

    /// Trains on `episodes` with features from `features` into `dir`, leaving a complete
    /// checkpoint after every epoch (weights, config, vocabulary, optimizer state,
    /// the manifest, and `train_state.json` last). With `resume`, a run in `dir` of the same
    /// config, settings, episode count and vocabulary goes on after its last finished epoch to
    /// the weights an uninterrupted run gives; another is refused naming the file.
    /// `progress(epoch, step, steps, loss)` is called after every step.
    #[allow(clippy::too_many_arguments)]
    pub fn train_into(
        &mut self,
        dir: &Path,
        episodes: &[NavEpisode],
        features: &dyn StateFeatures,
        train: NavTrainConfig,
        resume: bool,
        training_data: &BTreeMap<String, serde_json::Value>,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<NavEpoch>, usize), NavError> {
        self.check(episodes, features, train)?;
        let model: &NavModel = self;
        let samples = samples_of(episodes, train.annotations_per_epoch);
        let epoch_loop = EpochLoop {
            samples: samples.len(),
            epochs: train.epochs,
            batch: train.batch,
            lr: train.lr,
            seed: train.seed,
            order_stream: 37,
        };
        let mut adam = epoch_loop.adam(&model.varmap)?;
        // A resume compares the episodes, not the (episode, annotation) pairs drawn from them.
        let saver = EpochSaver {
            dir,
            component: NAV_COMPONENT,
            config: model.config(),
            train,
            samples: episodes.len(),
            training_data,
        };
        let done = saver.start_with_vocabulary(resume, &model.varmap, &mut adam, &model.vocab)?;
        let resumed = done.len();
        let mut steps = NavSteps {
            model,
            episodes,
            features,
            samples,
            train,
        };
        let epochs = epoch_loop.run(&mut steps, &mut adam, done, progress, |adam, epochs| {
            let metrics = epochs.last().map_or_else(BTreeMap::new, NavEpoch::metrics);
            Ok(saver.save_with_vocabulary(&model.varmap, adam, epochs, metrics, &model.vocab)?)
        })?;
        Ok((epochs, resumed))
    }

    /// Refuses to train on no episodes, on features of another channel count, on an episode
    /// whose parts disagree, or without the OEM's predictions when the object source needs them.
    fn check(
        &self,
        episodes: &[NavEpisode],
        features: &dyn StateFeatures,
        train: NavTrainConfig,
    ) -> Result<(), NavError> {
        if episodes.is_empty() {
            return Err(NavError::Invalid(
                "no navigation episodes to train the master on".into(),
            ));
        }
        let channels = self.config().channels;
        if features.channels() != channels {
            return Err(NavError::Invalid(format!(
                "the features have {} channels, the master was built for {channels}",
                features.channels(),
            )));
        }
        let needs_oem = matches!(train.object_source, ObjectSource::Oem | ObjectSource::Mixed);
        for e in episodes {
            e.check()?;
            if needs_oem && e.predicted.is_empty() {
                return Err(NavError::Invalid(format!(
                    "episode {}: object source {} needs the OEM's predictions",
                    e.key,
                    train.object_source.name()
                )));
            }
        }
        Ok(())
    }

    /// The batch of `rows` under the training settings: the copy and, for `mixed`, the object
    /// source each episode draws this epoch.
    fn batch_from(
        &self,
        episodes: &[NavEpisode],
        features: &dyn StateFeatures,
        rows: &[(usize, usize)],
        train: NavTrainConfig,
        epoch: usize,
    ) -> Result<NavBatch, NavError> {
        let oem: Vec<bool> = rows
            .iter()
            .map(|&(e, _)| match train.object_source {
                ObjectSource::Gt | ObjectSource::Blank => false,
                ObjectSource::Oem => true,
                ObjectSource::Mixed => {
                    let key = fnv1a_64(episodes[e].key.as_bytes());
                    SeededRng::derive(train.seed ^ key, 0x6f62_6a00 + epoch as u64).below(2) == 1
                }
            })
            .collect();
        let mut batch = self.batch(episodes, features, rows, &oem, train.seed, epoch)?;
        if train.object_source == ObjectSource::Blank {
            // No OEM: the background class stands for every subtask's object.
            batch.objects = batch.objects.zeros_like()?;
        }
        Ok(batch)
    }

    /// The tensors of `rows` (episode, annotation), each with the copy its episode draws this
    /// epoch, and the OEM's classes where `oem` says.
    pub(crate) fn batch(
        &self,
        episodes: &[NavEpisode],
        features: &dyn StateFeatures,
        rows: &[(usize, usize)],
        oem: &[bool],
        seed: u64,
        epoch: usize,
    ) -> Result<NavBatch, NavError> {
        let c = self.config();
        let device = Device::Cpu;
        let t = rows
            .iter()
            .map(|&(e, _)| episodes[e].steps.len())
            .max()
            .unwrap_or(1);
        let b = rows.len();
        let mut texts: Vec<Vec<u32>> = Vec::new();
        let mut objects: Vec<u32> = Vec::new();
        let mut first = Vec::with_capacity(b);
        let mut targets = Targets::new(b, t);
        let mut stacks = Vec::with_capacity(b);
        for (row, &(e, a)) in rows.iter().enumerate() {
            let episode = &episodes[e];
            let offset = texts.len() as u32;
            first.push(offset);
            let classes = if oem.get(row).copied().unwrap_or(false) {
                &episode.predicted[a]
            } else {
                &episode.objects
            };
            for (text, object) in episode.annotations[a].iter().zip(classes) {
                texts.push(self.vocab.encode(text));
                objects.push(object.index() as u32);
            }
            targets.fill(row, offset, episode, c);
            let copy = copy_for(seed, epoch, &episode.key, features.copies());
            stacks.push(self.state_rows(episode, features.load(&episode.key, copy)?, t)?);
        }
        let ids: Vec<&[u32]> = texts.iter().map(Vec::as_slice).collect();
        Ok(NavBatch {
            subtasks: TokenBatch::new(&ids, 0, &device)?,
            objects: u32_tensor(&objects)?,
            first: u32_tensor(&first)?,
            subtask: index_tensor(&targets.subtask, &device)?,
            views: Tensor::stack(&stacks, 0)?,
            previous: index_tensor(&targets.previous, &device)?,
            actions: index_tensor(&targets.actions, &device)?,
            subgoal: Tensor::from_vec(targets.subgoal, (b, t), &device)?,
            progress: Tensor::from_vec(targets.progress, (b, t), &device)?,
            valid: Tensor::from_vec(targets.valid, (b, t), &device)?,
            manipulate: Tensor::from_vec(targets.manipulate, (b, t), &device)?,
        })
    }

    /// The rows of `stack` (the episode's (states, 5, C, K) features) its steps see, in order,
    /// the ego view alone for an ego-only master, padded with zeros to `t` rows.
    fn state_rows(
        &self,
        episode: &NavEpisode,
        stack: Tensor,
        t: usize,
    ) -> Result<Tensor, NavError> {
        let c = self.config();
        let (states, v, channels, cells) = stack.dims4()?;
        if states != episode.states || v != 5 || channels != c.channels || cells != c.cells {
            return Err(NavError::Invalid(format!(
                "the features of {} are {:?}, expected ({}, 5, {}, {})",
                episode.key,
                stack.dims(),
                episode.states,
                c.channels,
                c.cells
            )));
        }
        let stack = match c.views {
            Views::Panoramic => stack,
            // The narrowed view is a strided slice; index_select needs it contiguous.
            Views::EgoOnly => stack.narrow(1, 0, 1)?.contiguous()?,
        };
        let picked: Vec<u32> = episode.steps.iter().map(|s| s.state as u32).collect();
        let rows = stack.index_select(&u32_tensor(&picked)?, 0)?;
        let n = episode.steps.len();
        if n >= t {
            return Ok(rows);
        }
        let (_, v, ch, k) = rows.dims4()?;
        let pad = Tensor::zeros((t - n, v, ch, k), DType::F32, &Device::Cpu)?;
        Ok(Tensor::cat(&[&rows, &pad], 0)?)
    }

    /// Runs the batch teacher-forced and returns the loss with its tallies.
    pub(crate) fn loss(
        &self,
        b: &NavBatch,
        mut dropout: Option<&mut Dropout<'_>>,
    ) -> Result<NavLoss, NavError> {
        let c = self.config();
        let (_, t) = b.previous.dims2()?;
        let mut state = self.net.start(&b.subtasks, &b.objects, &b.first)?;
        let (mut actions, mut subgoal, mut progress) = (Vec::new(), Vec::new(), Vec::new());
        for step in 0..t {
            let views = b.views.narrow(1, step, 1)?.squeeze(1)?;
            let out = self.net.step(
                &mut state,
                &b.subtask.narrow(1, step, 1)?.squeeze(1)?,
                &views,
                &b.previous.narrow(1, step, 1)?.squeeze(1)?,
                dropout.as_deref_mut(),
            )?;
            actions.push(out.action);
            subgoal.push(out.subgoal);
            progress.push(out.progress);
        }
        let logits = Tensor::stack(&actions, 1)?;
        let (ce, right) = masked_cross_entropy(&logits, &b.actions, &b.valid)?;
        let count = f64::from(b.valid.sum_all()?.to_scalar::<f32>()?).max(1.0);
        let squared = |out: Vec<Tensor>, target: &Tensor| -> candle_core::Result<Tensor> {
            Tensor::stack(&out, 1)?
                .sub(target)?
                .sqr()?
                .mul(&b.valid)?
                .sum_all()?
                .affine(1.0 / count, 0.0)
        };
        let subgoal_mse = squared(subgoal, &b.subgoal)?;
        let progress_mse = squared(progress, &b.progress)?;
        let loss = (ce
            + subgoal_mse.affine(f64::from(c.subgoal_weight), 0.0)?
            + progress_mse.affine(f64::from(c.progress_weight), 0.0)?)?;
        let predicted = logits.argmax(D::Minus1)?;
        let manipulate_right = predicted
            .eq(&b.actions)?
            .to_dtype(DType::F32)?
            .mul(&b.manipulate)?
            .sum_all()?
            .to_scalar::<f32>()?;
        Ok(NavLoss {
            loss,
            right,
            valid: count,
            manipulate_right: f64::from(manipulate_right),
            manipulate: f64::from(b.manipulate.sum_all()?.to_scalar::<f32>()?),
            subgoal_se: f64::from(subgoal_mse.to_scalar::<f32>()?) * count,
            progress_se: f64::from(progress_mse.to_scalar::<f32>()?) * count,
        })
    }
}

/// The teacher-forced inputs and targets of a batch, (B, T) each, row-major.
struct Targets {
    t: usize,
    /// The subtask row each position reads.
    subtask: Vec<Vec<u32>>,
    previous: Vec<Vec<u32>>,
    actions: Vec<Vec<u32>>,
    subgoal: Vec<f32>,
    progress: Vec<f32>,
    valid: Vec<f32>,
    manipulate: Vec<f32>,
}

impl Targets {
    /// The targets of `b` rows of `t` positions, all padding.
    fn new(b: usize, t: usize) -> Targets {
        Targets {
            t,
            subtask: vec![vec![0u32; t]; b],
            previous: vec![vec![NAV_START_INDEX as u32; t]; b],
            actions: vec![vec![0u32; t]; b],
            subgoal: vec![0f32; b * t],
            progress: vec![0f32; b * t],
            valid: vec![0f32; b * t],
            manipulate: vec![0f32; b * t],
        }
    }

    /// Fills row `row` with `episode`'s steps, its subtasks read from row `offset` of the
    /// batch's texts on.
    fn fill(&mut self, row: usize, offset: u32, episode: &NavEpisode, config: &NavConfig) {
        let t = self.t;
        let n = episode.steps.len();
        for (i, input) in step_inputs(episode, config).into_iter().enumerate() {
            self.subtask[row][i] = offset + input.subtask as u32;
            self.actions[row][i] = input.label as u32;
            self.previous[row][i] = input.previous as u32;
            self.subgoal[row * t + i] = input.subgoal_target;
            self.progress[row * t + i] = input.progress_target;
            self.valid[row * t + i] = 1.0;
            if input.label == NavAction::Manipulate.index() {
                self.manipulate[row * t + i] = 1.0;
            }
        }
        // Padded positions repeat the last subtask; their outputs are masked out.
        for i in n..t {
            self.subtask[row][i] = self.subtask[row][n - 1];
        }
    }
}

impl NavEpoch {
    /// The figures the manifest records of the last epoch.
    fn metrics(&self) -> BTreeMap<String, f64> {
        [
            ("train_loss", self.loss),
            ("train_action_accuracy", self.action_accuracy),
            ("train_manipulate_recall", self.manipulate_recall),
        ]
        .into_iter()
        .map(|(name, value)| (name.to_string(), value))
        .collect()
    }
}

/// The master's side of the shared epoch loop: the teacher-forced batches of its episodes.
struct NavSteps<'a> {
    model: &'a NavModel,
    episodes: &'a [NavEpisode],
    features: &'a dyn StateFeatures,
    /// The (episode, annotation) pairs of an epoch, as [`samples_of`] gives them.
    samples: Vec<(usize, Option<usize>)>,
    train: NavTrainConfig,
}

/// What an epoch of the master carries from step to step: the stream of its dropout masks and
/// the sums of its batches' figures.
struct NavRunning {
    dropout: SeededRng,
    tally: Tally,
}

impl TrainSteps for NavSteps<'_> {
    type Error = NavError;
    type Running = NavRunning;
    type Epoch = NavEpoch;

    fn start_epoch(&mut self, epoch: usize) -> NavRunning {
        NavRunning {
            dropout: SeededRng::derive(self.train.seed, 0x6e61_7664 + epoch as u64),
            tally: Tally::default(),
        }
    }

    fn loss(
        &mut self,
        at: StepAt,
        batch: &[usize],
        running: &mut NavRunning,
    ) -> Result<Tensor, NavError> {
        let (episodes, seed) = (self.episodes, self.train.seed);
        let rows: Vec<(usize, usize)> = batch
            .iter()
            .map(|&i| {
                let (e, a) = self.samples[i];
                let a = a.unwrap_or_else(|| annotation_for(seed, at.epoch, &episodes[e]));
                (e, a)
            })
            .collect();
        let model = self.model;
        let b = model.batch_from(episodes, self.features, &rows, self.train, at.epoch)?;
        let mut dropout = Dropout {
            p: model.config().dropout,
            rng: &mut running.dropout,
        };
        let figures = model.loss(&b, Some(&mut dropout))?;
        running.tally.add(&figures);
        Ok(figures.loss)
    }

    fn non_finite(&self, at: StepAt, loss: f64) -> NavError {
        NavError::Invalid(format!(
            "the master's loss is {loss} at epoch {} step {}",
            at.epoch, at.step
        ))
    }

    fn finish_epoch(&mut self, running: NavRunning, end: EpochEnd) -> NavEpoch {
        running.tally.epoch(end)
    }
}

/// Running sums over an epoch's steps.
#[derive(Default)]
struct Tally {
    right: f64,
    valid: f64,
    manipulate_right: f64,
    manipulate: f64,
    subgoal_se: f64,
    progress_se: f64,
}

impl Tally {
    fn add(&mut self, f: &NavLoss) {
        self.right += f.right;
        self.valid += f.valid;
        self.manipulate_right += f.manipulate_right;
        self.manipulate += f.manipulate;
        self.subgoal_se += f.subgoal_se;
        self.progress_se += f.progress_se;
    }

    /// The figures of the epoch `end` describes.
    fn epoch(&self, end: EpochEnd) -> NavEpoch {
        let valid = self.valid.max(1.0);
        NavEpoch {
            epoch: end.epoch,
            lr: end.lr,
            loss: end.mean_loss,
            action_accuracy: self.right / valid,
            manipulate_recall: self.manipulate_right / self.manipulate.max(1.0),
            subgoal_mse: self.subgoal_se / valid,
            progress_mse: self.progress_se / valid,
            samples_per_s: end.samples_per_s(),
        }
    }
}

/// The (episode, annotation) pairs of an epoch: every annotation, or one slot per episode whose
/// annotation is drawn per epoch (`None`).
fn samples_of(episodes: &[NavEpisode], per_epoch: usize) -> Vec<(usize, Option<usize>)> {
    episodes
        .iter()
        .enumerate()
        .flat_map(|(e, ep)| {
            let n = if per_epoch == 0 {
                ep.annotations.len()
            } else {
                per_epoch.min(ep.annotations.len())
            };
            (0..n).map(move |a| (e, (per_epoch == 0).then_some(a)))
        })
        .collect()
}

/// The annotation episode `e` shows in `epoch` when one is drawn per epoch.
fn annotation_for(seed: u64, epoch: usize, episode: &NavEpisode) -> usize {
    SeededRng::derive(
        seed ^ fnv1a_64(episode.key.as_bytes()),
        0x616e_6e6f + epoch as u64,
    )
    .below(episode.annotations.len())
}

/// Whether a preset's samples carry the stop label on the final frame.
pub fn trains_stop(preset: NavPreset) -> bool {
    preset == NavPreset::McrParity
}
