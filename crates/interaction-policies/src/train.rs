//! Training an interaction policy on expert runs: the samples, the teacher-forced batches, the
//! loss (action cross-entropy plus class cross-entropy, averaged over valid positions) and the
//! resumable epoch loop, and the checkpoint folder it writes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use hacr_language::{TokenBatch, Vocab};
use hacr_nn::checkpoint::{self, open_with_vocabulary, EpochSaver};
use hacr_nn::decoder::{copy_for, index_tensor, masked_cross_entropy};
use hacr_nn::{seeded_var_builder, EpochEnd, EpochLoop, StepAt, TrainSteps};
use hacr_types::{LowAction, Manifest, ObjectClass, SeededRng, SubgoalKind};

use crate::error::invalid;
use crate::network::{Dropout, PolicyNet};
use crate::{PolicyConfig, PolicyError, PolicyKind};

/// The vocabulary file beside a policy's weights.
pub const VOCAB_FILE: &str = checkpoint::VOCAB_FILE;

/// One expert run of an interaction subgoal as the frozen encoder saw it: the run's actions
/// and their targets' classes, and the features of the ego view before each action and after
/// the last one (where STOP is the label), once per augmentation copy.
#[derive(Debug, Clone, PartialEq)]
pub struct RunFrames {
    /// The trajectory (or procedural episode) the run comes from; the channel shuffle is
    /// drawn per trajectory.
    pub key: String,
    /// The subgoal's index in the plan (0 for a flat run, which spans the whole episode).
    pub subgoal: usize,
    /// Its type (the first subgoal's for a flat run).
    pub kind: SubgoalKind,
    /// The expert's actions: interaction actions only, or every action of the episode for a
    /// flat run.
    pub actions: Vec<LowAction>,
    /// The class of each action's target (the receptacle for Put; background for a navigation
    /// action, which is then not labelled).
    pub classes: Vec<ObjectClass>,
    /// The class of the object the agent holds when the run starts (background for none): the
    /// object in hand a policy with [`PolicyConfig::memory`] reads.
    pub held: ObjectClass,
    /// The plan's object for the subtask the subgoal belongs to: the target class of the first
    /// interaction after the subtask's GotoLocation (what the OEM is trained to give;
    /// background for a flat run). A policy with [`PolicyConfig::plan_object`] reads it.
    pub object: ObjectClass,
    /// Per copy (copy 0 the original frames), `(actions + 1) x channels x cells` values.
    pub features: Vec<Vec<f32>>,
}

impl RunFrames {
    /// Checks the run's shape against the features `config` reads and its actions against
    /// its action head.
    pub fn check(&self, config: &PolicyConfig) -> Result<(), PolicyError> {
        let (channels, cells, policy) = (config.channels, config.cells, config.kind);
        let name = || format!("run {} subgoal {}", self.key, self.subgoal);
        if self.actions.is_empty() || self.actions.len() != self.classes.len() {
            return Err(invalid(format!(
                "{}: {} actions and {} classes",
                name(),
                self.actions.len(),
                self.classes.len()
            )));
        }
        if let Some(a) = self
            .actions
            .iter()
            .find(|&&a| config.action_index(a).is_none())
        {
            let moves = if config.moves { "" } else { " without moves" };
            return Err(invalid(format!(
                "{}: {a:?} is not an action of the {policy} policy{moves}",
                name()
            )));
        }
        let want = (self.actions.len() + 1) * channels * cells;
        if self.features.is_empty() || self.features.iter().any(|f| f.len() != want) {
            return Err(invalid(format!(
                "{}: features of {:?} values per copy, expected {want} ({} frames of {channels} x {cells})",
                name(),
                self.features.iter().map(Vec::len).collect::<Vec<_>>(),
                self.actions.len() + 1
            )));
        }
        Ok(())
    }
}

/// The object in hand a policy with [`PolicyConfig::memory`] reads after `action` on a target
/// of `class`: the class a Pickup names, else `held` unchanged (a Put keeps the class it put
/// down, so a Cool, Heat or Clean names it again at its last Pickup).
pub fn in_hand_after(held: ObjectClass, action: LowAction, class: ObjectClass) -> ObjectClass {
    match action {
        LowAction::Pickup => class,
        _ => held,
    }
}

/// A training sample: a run and one annotation's instruction for its subgoal.
#[derive(Debug, Clone)]
pub struct PolicySample {
    /// The run (shared by the annotations of one trajectory).
    pub run: Arc<RunFrames>,
    /// The subgoal's own step-by-step instruction (the flat baseline's: the goal and every
    /// instruction, concatenated).
    pub instruction: String,
}

/// The optimisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolicyTrainConfig {
    /// Passes over the samples; the last at a tenth of the rate.
    pub epochs: usize,
    /// Sequences per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seeds the weights, the order, the copies drawn and the dropout masks.
    pub seed: u64,
}

impl Default for PolicyTrainConfig {
    /// The defaults of `cargo xtask train-subgoal`: 2 epochs (the paper's policies plateau by
    /// about two), batch 16, Adam 1e-3, seed 1.
    fn default() -> PolicyTrainConfig {
        PolicyTrainConfig {
            epochs: 2,
            batch: 16,
            lr: 1e-3,
            seed: 1,
        }
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolicyEpoch {
    /// Epoch index from 0.
    pub epoch: usize,
    /// The learning rate.
    pub lr: f64,
    /// Mean loss (action plus class) per step.
    pub loss: f64,
    /// Share of valid positions whose action is predicted right (teacher-forced).
    pub action_accuracy: f64,
    /// Share of labelled positions whose class is predicted right.
    pub class_accuracy: f64,
    /// Sequences trained per second.
    pub samples_per_s: f64,
}

impl PolicyEpoch {
    /// The figures the manifest records of the last epoch.
    fn metrics(&self) -> BTreeMap<String, f64> {
        [
            ("train_loss", self.loss),
            ("train_action_accuracy", self.action_accuracy),
            ("train_class_accuracy", self.class_accuracy),
        ]
        .into_iter()
        .map(|(name, value)| (name.to_string(), value))
        .collect()
    }
}

/// A policy with its weights and vocabulary.
#[derive(Clone)]
pub struct PolicyModel {
    /// The network.
    pub net: PolicyNet,
    /// Its variables.
    pub varmap: VarMap,
    /// The word vocabulary of its instructions.
    pub vocab: Vocab,
}

impl std::fmt::Debug for PolicyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PolicyModel")
            .field("config", self.config())
            .field("vocab", &self.vocab.len())
            .finish_non_exhaustive()
    }
}

/// The teacher-forced tensors of one batch.
struct Batch {
    tokens: TokenBatch,
    /// (B, T, channels, cells).
    features: Tensor,
    /// (B, T) previous-action indices.
    previous: Tensor,
    /// (B, T) class indices of the object in hand.
    held: Tensor,
    /// (B) class indices of the plan's object.
    object: Tensor,
    /// (B, T) action labels.
    actions: Tensor,
    /// (B, T) class labels.
    classes: Tensor,
    /// (B, T) 1 on valid positions.
    valid: Tensor,
    /// (B, T) 1 where a class is labelled (valid, not STOP, not background).
    labelled: Tensor,
}

impl PolicyModel {
    /// A fresh policy of `config` seeded by `seed`, reading `vocab`.
    pub fn untrained(
        config: &PolicyConfig,
        vocab: Vocab,
        seed: u64,
    ) -> Result<PolicyModel, PolicyError> {
        if config.vocab_size != vocab.len() {
            return Err(invalid(format!(
                "the config's vocab_size {} is not the vocabulary's {}",
                config.vocab_size,
                vocab.len()
            )));
        }
        let varmap = VarMap::new();
        let net = PolicyNet::new(config, seeded_var_builder(&varmap, seed, &Device::Cpu))?;
        Ok(PolicyModel { net, varmap, vocab })
    }

    /// The configuration.
    pub fn config(&self) -> &PolicyConfig {
        self.net.config()
    }

    /// Loads the policy of `kind` from its folder, checking the manifest (component and the
    /// vocabulary's hash), the config's kind, and every tensor's name and shape.
    pub fn load(dir: &Path, kind: PolicyKind) -> Result<PolicyModel, PolicyError> {
        let what = format!("{kind} policy");
        let (open, vocab) =
            open_with_vocabulary::<PolicyConfig, Vocab>(dir, &kind.component(), &what, |config| {
                config.vocab_size
            })?;
        if open.config.kind != kind {
            return Err(PolicyError::Mismatch {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: format!("is a {} policy, not {kind}", open.config.kind),
            });
        }
        let (net, varmap) = open.load(|config, vb| PolicyNet::new(config, vb))?;
        Ok(PolicyModel { net, varmap, vocab })
    }

    /// The manifest of the policy in `dir`, unchecked beyond its component.
    pub fn manifest(dir: &Path, kind: PolicyKind) -> Result<Manifest, PolicyError> {
        Ok(checkpoint::read_manifest(dir, &kind.component(), None)?)
    }

    /// Trains on `samples`, leaving `dir` a complete checkpoint after every epoch (weights,
    /// config, vocabulary, optimizer state, the manifest with `training_data`, and
    /// `train_state.json` last). With `resume`, a run in `dir` of the same config, settings, sample
    /// count and vocabulary goes on after its last finished epoch to the weights an
    /// uninterrupted run gives; another is refused naming the file. `progress(epoch, step,
    /// steps, loss)` is called after every step. Returns every epoch (resumed ones included)
    /// and how many were resumed.
    pub fn train_into(
        &mut self,
        dir: &Path,
        samples: &[PolicySample],
        train: PolicyTrainConfig,
        resume: bool,
        training_data: &BTreeMap<String, serde_json::Value>,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<PolicyEpoch>, usize), PolicyError> {
        self.check(samples)?;
        let model: &PolicyModel = self;
        let config = model.config();
        let epoch_loop = EpochLoop {
            samples: samples.len(),
            epochs: train.epochs,
            batch: train.batch,
            lr: train.lr,
            seed: train.seed,
            order_stream: 31,
        };
        let mut adam = epoch_loop.adam(&model.varmap)?;
        let component = config.kind.component();
        let saver = EpochSaver {
            dir,
            component: &component,
            config,
            train,
            samples: samples.len(),
            training_data,
        };
        let done = saver.start_with_vocabulary(resume, &model.varmap, &mut adam, &model.vocab)?;
        let resumed = done.len();
        let mut steps = PolicySteps {
            model,
            samples,
            tokens: samples
                .iter()
                .map(|s| model.vocab.encode(&s.instruction))
                .collect(),
            seed: train.seed,
        };
        let epochs = epoch_loop.run(&mut steps, &mut adam, done, progress, |adam, epochs| {
            let metrics = epochs
                .last()
                .map_or_else(BTreeMap::new, PolicyEpoch::metrics);
            Ok(saver.save_with_vocabulary(&model.varmap, adam, epochs, metrics, &model.vocab)?)
        })?;
        Ok((epochs, resumed))
    }

    /// Refuses an empty training set and runs that do not fit the network.
    fn check(&self, samples: &[PolicySample]) -> Result<(), PolicyError> {
        let config = self.config();
        if samples.is_empty() {
            return Err(invalid(format!(
                "no training samples for the {} policy",
                config.kind
            )));
        }
        for s in samples {
            s.run.check(config)?;
        }
        Ok(())
    }

    /// The tensors of the samples `chunk`, each with the copy its trajectory draws this epoch.
    fn batch(
        &self,
        samples: &[PolicySample],
        tokens: &[Vec<u32>],
        chunk: &[usize],
        seed: u64,
        epoch: usize,
    ) -> Result<Batch, PolicyError> {
        let c = self.config();
        let frame = c.channels * c.cells;
        let t = chunk
            .iter()
            .map(|&i| samples[i].run.actions.len() + 1)
            .max()
            .unwrap_or(1);
        let b = chunk.len();
        let mut features = vec![0f32; b * t * frame];
        let mut previous = vec![vec![c.start_index() as u32; t]; b];
        let mut held = vec![vec![0u32; t]; b];
        let mut object = vec![0u32; b];
        let mut actions = vec![vec![0u32; t]; b];
        let mut classes = vec![vec![0u32; t]; b];
        let mut valid = vec![0f32; b * t];
        let mut labelled = vec![0f32; b * t];
        for (row, &i) in chunk.iter().enumerate() {
            let run = &samples[i].run;
            let copy = copy_for(seed, epoch, &run.key, run.features.len());
            let values = &run.features[copy];
            features[row * t * frame..row * t * frame + values.len()].copy_from_slice(values);
            let n = run.actions.len();
            object[row] = run.object.index() as u32;
            let mut hand = run.held;
            for step in 0..=n {
                held[row][step] = hand.index() as u32;
                if step < n {
                    hand = in_hand_after(hand, run.actions[step], run.classes[step]);
                }
                let label = if step < n {
                    c.action_index(run.actions[step]).expect("checked")
                } else {
                    c.stop_index()
                };
                actions[row][step] = label as u32;
                if step + 1 < t {
                    previous[row][step + 1] = label as u32;
                }
                valid[row * t + step] = 1.0;
                if step < n && run.classes[step] != ObjectClass::BACKGROUND {
                    classes[row][step] = run.classes[step].index() as u32;
                    labelled[row * t + step] = 1.0;
                }
            }
        }
        let device = Device::Cpu;
        let ids: Vec<&[u32]> = chunk.iter().map(|&i| tokens[i].as_slice()).collect();
        Ok(Batch {
            tokens: TokenBatch::new(&ids, 0, &device)?,
            features: Tensor::from_vec(features, (b, t, c.channels, c.cells), &device)?,
            previous: index_tensor(&previous, &device)?,
            held: index_tensor(&held, &device)?,
            object: Tensor::from_vec(object, b, &device)?,
            actions: index_tensor(&actions, &device)?,
            classes: index_tensor(&classes, &device)?,
            valid: Tensor::from_vec(valid, (b, t), &device)?,
            labelled: Tensor::from_vec(labelled, (b, t), &device)?,
        })
    }

    /// Runs the batch teacher-forced and returns the loss with its tallies.
    fn loss(
        &self,
        b: &Batch,
        mut dropout: Option<&mut Dropout<'_>>,
    ) -> Result<LossFigures, PolicyError> {
        let (_, t) = b.previous.dims2()?;
        let mut state = self.net.start(&b.tokens)?;
        let (mut action_logits, mut class_logits) = (Vec::with_capacity(t), Vec::with_capacity(t));
        for step in 0..t {
            let features = b.features.narrow(1, step, 1)?.squeeze(1)?;
            let previous = b.previous.narrow(1, step, 1)?.squeeze(1)?;
            let held = b.held.narrow(1, step, 1)?.squeeze(1)?;
            let out = self.net.step(
                &mut state,
                &features,
                &previous,
                (&held, &b.object),
                dropout.as_deref_mut(),
            )?;
            action_logits.push(out.action);
            class_logits.push(out.class);
        }
        let action_logits = Tensor::stack(&action_logits, 1)?;
        let class_logits = Tensor::stack(&class_logits, 1)?;
        let (action_loss, actions_right) =
            masked_cross_entropy(&action_logits, &b.actions, &b.valid)?;
        let (class_loss, classes_right) =
            masked_cross_entropy(&class_logits, &b.classes, &b.labelled)?;
        Ok(LossFigures {
            loss: (action_loss + class_loss)?,
            actions_right,
            actions: f64::from(b.valid.sum_all()?.to_scalar::<f32>()?),
            classes_right,
            classes: f64::from(b.labelled.sum_all()?.to_scalar::<f32>()?),
        })
    }
}

/// One batch's loss and the positions it scores.
struct LossFigures {
    loss: Tensor,
    actions_right: f64,
    actions: f64,
    classes_right: f64,
    classes: f64,
}

/// The policy's side of the shared epoch loop: the teacher-forced batches of its samples.
struct PolicySteps<'a> {
    model: &'a PolicyModel,
    samples: &'a [PolicySample],
    /// Each sample's instruction, encoded.
    tokens: Vec<Vec<u32>>,
    seed: u64,
}

/// What an epoch of a policy carries from step to step: the stream of its dropout masks and
/// the sums of its batches' positions.
struct PolicyRunning {
    dropout: SeededRng,
    actions_right: f64,
    actions: f64,
    classes_right: f64,
    classes: f64,
}

impl TrainSteps for PolicySteps<'_> {
    type Error = PolicyError;
    type Running = PolicyRunning;
    type Epoch = PolicyEpoch;

    fn start_epoch(&mut self, epoch: usize) -> PolicyRunning {
        PolicyRunning {
            dropout: SeededRng::derive(self.seed, 0x6472_6f70 + epoch as u64),
            actions_right: 0.0,
            actions: 0.0,
            classes_right: 0.0,
            classes: 0.0,
        }
    }

    fn loss(
        &mut self,
        at: StepAt,
        batch: &[usize],
        running: &mut PolicyRunning,
    ) -> Result<Tensor, PolicyError> {
        let model = self.model;
        let b = model.batch(self.samples, &self.tokens, batch, self.seed, at.epoch)?;
        let mut dropout = Dropout {
            p: model.config().dropout,
            rng: &mut running.dropout,
        };
        let figures = model.loss(&b, Some(&mut dropout))?;
        running.actions_right += figures.actions_right;
        running.actions += figures.actions;
        running.classes_right += figures.classes_right;
        running.classes += figures.classes;
        Ok(figures.loss)
    }

    fn non_finite(&self, at: StepAt, loss: f64) -> PolicyError {
        invalid(format!(
            "the {} policy's loss is {loss} at epoch {} step {}",
            self.model.config().kind,
            at.epoch,
            at.step
        ))
    }

    fn finish_epoch(&mut self, running: PolicyRunning, end: EpochEnd) -> PolicyEpoch {
        PolicyEpoch {
            epoch: end.epoch,
            lr: end.lr,
            loss: end.mean_loss,
            action_accuracy: running.actions_right / running.actions.max(1.0),
            class_accuracy: running.classes_right / running.classes.max(1.0),
            samples_per_s: end.samples_per_s(),
        }
    }
}
