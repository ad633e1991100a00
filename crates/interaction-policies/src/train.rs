//! Training an interaction policy on expert runs: the samples, the teacher-forced batches, the
//! loss (action cross-entropy plus class cross-entropy, averaged over valid positions) and the
//! resumable epoch loop, and the checkpoint folder it writes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use hacr_language::{TokenBatch, Vocab};
use hacr_nn::checkpoint::{self, open_checkpoint, TrainState};
use hacr_nn::{adam_for, seeded_var_builder, Adam, AdamConfig, EpochSchedule};
use hacr_types::{LowAction, Manifest, ObjectClass, SeededRng, SubgoalKind};

use crate::error::invalid;
use hacr_nn::decoder::{copy_for, index_tensor, masked_cross_entropy};

use crate::network::{Dropout, PolicyNet};
use crate::{PolicyConfig, PolicyError, PolicyKind};

/// The vocabulary file beside a policy's weights.
pub const VOCAB_FILE: &str = "vocab.json";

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
    /// Per copy (copy 0 the original frames), `(actions + 1) x channels x cells` values.
    pub features: Vec<Vec<f32>>,
}

impl RunFrames {
    /// Checks the run's shape against `channels x cells` features and its actions against the
    /// action head of `policy`.
    pub fn check(
        &self,
        channels: usize,
        cells: usize,
        policy: PolicyKind,
    ) -> Result<(), PolicyError> {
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
            .find(|&&a| policy.action_index(a).is_none())
        {
            return Err(invalid(format!(
                "{}: {a:?} is not an action of the {policy} policy",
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
        let vocab_path = dir.join(VOCAB_FILE);
        if !vocab_path.is_file() {
            return Err(PolicyError::Mismatch {
                path: vocab_path,
                message: format!(
                    "is missing: {} holds no trained {kind} policy",
                    dir.display()
                ),
            });
        }
        let vocab = Vocab::load(&vocab_path)?;
        let open = open_checkpoint::<PolicyConfig>(dir, &kind.component(), Some(&vocab.hash()))?;
        if open.config.kind != kind {
            return Err(PolicyError::Mismatch {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: format!("is a {} policy, not {kind}", open.config.kind),
            });
        }
        if open.config.vocab_size != vocab.len() {
            return Err(PolicyError::Mismatch {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: format!(
                    "vocab_size {} but vocab.json has {} entries",
                    open.config.vocab_size,
                    vocab.len()
                ),
            });
        }
        let (net, varmap) = open.load(|config, vb| PolicyNet::new(config, vb))?;
        Ok(PolicyModel { net, varmap, vocab })
    }

    /// The manifest of the policy in `dir`, unchecked beyond its component.
    pub fn manifest(dir: &Path, kind: PolicyKind) -> Result<Manifest, PolicyError> {
        Ok(checkpoint::read_manifest(dir, &kind.component(), None)?)
    }

    fn adam(&self, train: PolicyTrainConfig) -> Result<Adam, PolicyError> {
        let config = AdamConfig {
            lr: train.lr,
            ..AdamConfig::default()
        };
        Ok(adam_for(&self.varmap, config)?)
    }

    /// Trains on `samples`, leaving `dir` a complete checkpoint after every epoch (weights,
    /// config, vocabulary, optimizer state, `train_state.json`, the manifest last with
    /// `training_data`). With `resume`, a run in `dir` of the same config, settings, sample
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
        mut progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<PolicyEpoch>, usize), PolicyError> {
        let config = self.config().clone();
        if samples.is_empty() {
            return Err(invalid(format!(
                "no training samples for the {} policy",
                config.kind
            )));
        }
        for s in samples {
            s.run.check(config.channels, config.cells, config.kind)?;
        }
        let component = config.kind.component();
        let mut adam = self.adam(train)?;
        let mut epochs: Vec<PolicyEpoch> = Vec::new();
        if resume {
            self.check_vocab(dir)?;
            if let Some(done) = checkpoint::resume(
                dir,
                &component,
                &config,
                &train,
                samples.len(),
                &self.varmap,
                &mut adam,
            )? {
                epochs = done;
            }
        }
        let resumed = epochs.len();
        let tokens: Vec<Vec<u32>> = samples
            .iter()
            .map(|s| self.vocab.encode(&s.instruction))
            .collect();
        let batch = train.batch.max(1);
        let steps = samples.len().div_ceil(batch);
        let mut schedule =
            EpochSchedule::new(samples.len(), train.epochs, train.lr, train.seed, 31);
        while let Some((epoch, lr, order)) = schedule.next_epoch() {
            if epoch < epochs.len() {
                continue;
            }
            adam.config.lr = lr;
            let started = Instant::now();
            let mut dropout_rng = SeededRng::derive(train.seed, 0x6472_6f70 + epoch as u64);
            let (mut total, mut actions_right, mut actions, mut classes_right, mut classes) =
                (0.0, 0.0, 0.0, 0.0, 0.0);
            for (step, chunk) in order.chunks(batch).enumerate() {
                let b = self.batch(samples, &tokens, chunk, train.seed, epoch)?;
                let mut dropout = Dropout {
                    p: config.dropout,
                    rng: &mut dropout_rng,
                };
                let figures = self.loss(&b, Some(&mut dropout))?;
                let grads = figures.loss.backward()?;
                adam.step(&grads)?;
                let loss = f64::from(figures.loss.to_scalar::<f32>()?);
                if !loss.is_finite() {
                    return Err(invalid(format!(
                        "the {} policy's loss is {loss} at epoch {epoch} step {step}",
                        config.kind
                    )));
                }
                total += loss;
                actions_right += figures.actions_right;
                actions += figures.actions;
                classes_right += figures.classes_right;
                classes += figures.classes;
                progress(epoch, step, steps, loss);
            }
            epochs.push(PolicyEpoch {
                epoch,
                lr,
                loss: total / steps.max(1) as f64,
                action_accuracy: actions_right / actions.max(1.0),
                class_accuracy: classes_right / classes.max(1.0),
                samples_per_s: samples.len() as f64 / started.elapsed().as_secs_f64().max(1e-9),
            });
            self.save(dir, train, samples.len(), &epochs, &adam, training_data)?;
        }
        Ok((epochs, resumed))
    }

    /// Refuses to resume a run trained with another vocabulary.
    fn check_vocab(&self, dir: &Path) -> Result<(), PolicyError> {
        let path = dir.join(VOCAB_FILE);
        if !path.is_file() {
            return Ok(());
        }
        let theirs = Vocab::load(&path)?;
        if theirs.hash() != self.vocab.hash() {
            return Err(PolicyError::Mismatch {
                path,
                message: format!(
                    "cannot resume: the run's vocabulary (hash {}) is not the one these samples give ({})",
                    theirs.hash(),
                    self.vocab.hash()
                ),
            });
        }
        Ok(())
    }

    /// Writes the checkpoint after an epoch; the manifest goes last.
    fn save(
        &self,
        dir: &Path,
        train: PolicyTrainConfig,
        samples: usize,
        epochs: &[PolicyEpoch],
        adam: &Adam,
        training_data: &BTreeMap<String, serde_json::Value>,
    ) -> Result<(), PolicyError> {
        std::fs::create_dir_all(dir).map_err(|e| invalid(format!("{}: {e}", dir.display())))?;
        checkpoint::remove_manifest(dir)?;
        self.vocab.save(&dir.join(VOCAB_FILE))?;
        let mut metrics = BTreeMap::new();
        if let Some(last) = epochs.last() {
            metrics.insert("train_loss".to_string(), last.loss);
            metrics.insert("train_action_accuracy".to_string(), last.action_accuracy);
            metrics.insert("train_class_accuracy".to_string(), last.class_accuracy);
        }
        let manifest = Manifest::new(
            &self.config().kind.component(),
            self.vocab.hash(),
            training_data.clone(),
            metrics,
        );
        let state = TrainState {
            train,
            samples,
            epochs: epochs.to_vec(),
        };
        Ok(checkpoint::save_resumable(
            dir,
            &self.varmap,
            adam,
            self.config(),
            &state,
            &manifest,
        )?)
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
        let kind = c.kind;
        let mut previous = vec![vec![kind.start_index() as u32; t]; b];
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
            for step in 0..=n {
                let label = if step < n {
                    kind.action_index(run.actions[step]).expect("checked")
                } else {
                    kind.stop_index()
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
            let out = self
                .net
                .step(&mut state, &features, &previous, dropout.as_deref_mut())?;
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

struct LossFigures {
    loss: Tensor,
    actions_right: f64,
    actions: f64,
    classes_right: f64,
    classes: f64,
}
