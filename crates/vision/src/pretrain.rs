//! Pre-training the compact encoder on the auxiliary occupancy target, scoring it on held-out
//! frames, saving and loading it, and encoding frames with it once frozen.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use hacr_nn::checkpoint::{open_checkpoint, save_checkpoint, EpochSaver};
use hacr_nn::{adam_for, seeded_var_builder, Adam, AdamConfig, EpochSchedule};
use hacr_types::{Manifest, RgbFrame, N_OBJECT_CLASSES};
use serde::{Deserialize, Serialize};

use crate::encoder::{
    encoder_pixels, logistic_loss, occupancy_batch, pixels_batch, CompactEncoder, EncoderConfig,
    FrozenEncoder, CELLS, GRID,
};
use crate::{ChannelShuffle, VisionError};
use rayon::prelude::*;

/// The checkpoint component name, and the prefix of its tensor names.
pub const COMPONENT: &str = "encoder";

/// One pre-training frame: the encoder's input and the occupied (class, cell) pairs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuxSample {
    /// [`encoder_pixels`] of the RGB frame.
    pub pixels: Vec<u8>,
    /// [`crate::occupancy`] of its instance frame.
    pub occupied: Vec<u16>,
}

/// How to pre-train.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PretrainConfig {
    /// Passes over the samples.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate (the last epoch runs at a tenth of it).
    pub lr: f64,
    /// Seeds the weights and the sample order.
    pub seed: u64,
    /// Weight of the occupied pairs in the loss: few (cell, class) pairs are occupied, and
    /// unweighted the head learns to say "empty" almost everywhere.
    pub positive_weight: f64,
}

impl Default for PretrainConfig {
    fn default() -> PretrainConfig {
        PretrainConfig {
            epochs: 6,
            batch: 32,
            lr: 2e-3,
            seed: 1,
            positive_weight: 4.0,
        }
    }
}

/// What one pre-training epoch did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PretrainEpoch {
    /// Epoch index from 0.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
}

impl PretrainEpoch {
    /// Epochs as a table: the training loss of each.
    pub fn table(epochs: &[PretrainEpoch]) -> hacr_types::Table {
        let mut table = hacr_types::Table::new(&["epoch", "training loss"]);
        for e in epochs {
            table.row([e.epoch.to_string(), format!("{:.5}", e.loss)]);
        }
        table
    }
}

/// The auxiliary task's figures on a set of frames, over every (cell, object class) pair with
/// the decision threshold at probability 0.5.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AuxReport {
    /// Frames scored.
    pub frames: usize,
    /// Share of (cell, class) pairs decided right.
    pub accuracy: f64,
    /// The accuracy of answering "empty" everywhere, for scale.
    pub all_empty_accuracy: f64,
    /// Of the pairs predicted occupied, the share that are.
    pub precision: f64,
    /// Of the occupied pairs, the share predicted.
    pub recall: f64,
    /// Harmonic mean of precision and recall.
    pub f1: f64,
    /// Mean logistic loss (unweighted).
    pub loss: f64,
}

/// A compact encoder with its weights: fresh, pre-trained or loaded.
pub struct VisualEncoder {
    model: CompactEncoder,
    varmap: VarMap,
    /// The weights as plain numbers for encoding, copied at the first encode after the
    /// weights last changed.
    frozen: std::sync::OnceLock<FrozenEncoder>,
}

impl std::fmt::Debug for VisualEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VisualEncoder")
            .field("config", &self.model.config())
            .finish_non_exhaustive()
    }
}

impl VisualEncoder {
    /// A fresh encoder whose weights are seeded by `seed`.
    pub fn untrained(config: EncoderConfig, seed: u64) -> Result<VisualEncoder, VisionError> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, &Device::Cpu);
        let model = CompactEncoder::new(config, vb.pp(COMPONENT))?;
        Ok(VisualEncoder {
            model,
            varmap,
            frozen: std::sync::OnceLock::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> EncoderConfig {
        self.model.config()
    }

    /// Trains encoder and head on `samples`, calling `progress(epoch, step, steps, loss)` after
    /// every step. Fails on an empty set or a non-finite loss, naming the epoch and step.
    pub fn pretrain(
        &mut self,
        samples: &[AuxSample],
        train: PretrainConfig,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<Vec<PretrainEpoch>, VisionError> {
        let adam = self.adam(train)?;
        self.pretrain_from(samples, train, Vec::new(), adam, progress, |_, _, _| Ok(()))
    }

    /// Pre-trains as [`VisualEncoder::pretrain`] does, leaving `dir` a complete checkpoint after
    /// every epoch (weights, config, optimizer state, the manifest with `training_data` and the
    /// epoch's loss, and `train_state.json` last). With `resume` and a finished epoch in `dir`, it
    /// goes on after the last one, giving the weights an uninterrupted run gives; a run of other
    /// settings or on another number of frames is refused, naming the file. Returns every
    /// epoch's figures (resumed ones included) and how many were resumed.
    pub fn pretrain_into(
        &mut self,
        dir: &Path,
        samples: &[AuxSample],
        train: PretrainConfig,
        resume: bool,
        training_data: &BTreeMap<String, serde_json::Value>,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<PretrainEpoch>, usize), VisionError> {
        let mut adam = self.adam(train)?;
        let config = self.model.config();
        let saver = EpochSaver {
            dir,
            component: COMPONENT,
            config: &config,
            train,
            samples: samples.len(),
            training_data,
        };
        let done = saver.start(resume, &self.varmap, &mut adam)?;
        let resumed = done.len();
        let epochs = self.pretrain_from(
            samples,
            train,
            done,
            adam,
            progress,
            |varmap, adam, epochs| {
                let metrics = epochs
                    .last()
                    .map(|e| BTreeMap::from([("loss".to_string(), e.loss)]))
                    .unwrap_or_default();
                Ok(saver.save(varmap, adam, epochs, metrics)?)
            },
        )?;
        Ok((epochs, resumed))
    }

    fn adam(&self, train: PretrainConfig) -> Result<Adam, VisionError> {
        let config = AdamConfig {
            lr: train.lr,
            ..AdamConfig::default()
        };
        Ok(adam_for(&self.varmap, config)?)
    }

    /// The epoch loop: epochs already in `epochs` are skipped (their sample order is still
    /// drawn), and `after_epoch` sees every finished epoch.
    fn pretrain_from(
        &mut self,
        samples: &[AuxSample],
        train: PretrainConfig,
        mut epochs: Vec<PretrainEpoch>,
        mut adam: Adam,
        mut progress: impl FnMut(usize, usize, usize, f64),
        mut after_epoch: impl FnMut(&VarMap, &Adam, &[PretrainEpoch]) -> Result<(), VisionError>,
    ) -> Result<Vec<PretrainEpoch>, VisionError> {
        // The weights change: a frozen copy made before would be stale.
        self.frozen = std::sync::OnceLock::new();
        if samples.is_empty() {
            return Err(VisionError::Training(format!(
                "{COMPONENT}: no training frames"
            )));
        }
        let batch = train.batch.max(1);
        let steps = samples.len().div_ceil(batch);
        let mut schedule =
            EpochSchedule::new(samples.len(), train.epochs, train.lr, train.seed, 23);
        while let Some((epoch, lr, order)) = schedule.next_epoch() {
            if epoch < epochs.len() {
                continue;
            }
            adam.config.lr = lr;
            let mut total = 0.0;
            for (step, chunk) in order.chunks(batch).enumerate() {
                let (x, y) = batch_of(samples, chunk)?;
                let logits = self.model.aux_logits(&self.model.features(&x)?)?;
                let loss = logistic_loss(&logits, &y, train.positive_weight)?;
                let value = f64::from(loss.to_scalar::<f32>()?);
                if !value.is_finite() {
                    return Err(VisionError::Training(format!(
                        "{COMPONENT}: loss {value} at epoch {epoch}, step {step}"
                    )));
                }
                adam.step(&loss.backward()?)?;
                total += value;
                progress(epoch, step, steps, value);
            }
            epochs.push(PretrainEpoch {
                epoch,
                loss: total / steps as f64,
            });
            after_epoch(&self.varmap, &adam, &epochs)?;
        }
        Ok(epochs)
    }

    /// The auxiliary task's figures on `samples` (background pairs left out).
    pub fn evaluate(&self, samples: &[AuxSample]) -> Result<AuxReport, VisionError> {
        let (mut tp, mut fp, mut fn_, mut pairs, mut occupied) =
            (0usize, 0usize, 0usize, 0usize, 0usize);
        let mut loss = 0.0;
        let chunks: Vec<Vec<usize>> = (0..samples.len())
            .collect::<Vec<_>>()
            .chunks(64)
            .map(<[usize]>::to_vec)
            .collect();
        for chunk in &chunks {
            let (x, y) = batch_of(samples, chunk)?;
            let logits = self.model.aux_logits(&self.model.features(&x)?)?;
            loss += f64::from(logistic_loss(&logits, &y, 1.0)?.to_scalar::<f32>()?)
                * chunk.len() as f64;
            let logits: Vec<f32> = logits.flatten_all()?.to_vec1()?;
            let per = N_OBJECT_CLASSES * CELLS;
            for (b, &i) in chunk.iter().enumerate() {
                let truth = &samples[i].occupied;
                // Class 0 (background) is never a target; its pairs are left out.
                for j in CELLS..per {
                    let predicted = logits[b * per + j] > 0.0;
                    let actual = truth.binary_search(&(j as u16)).is_ok();
                    pairs += 1;
                    occupied += usize::from(actual);
                    match (predicted, actual) {
                        (true, true) => tp += 1,
                        (true, false) => fp += 1,
                        (false, true) => fn_ += 1,
                        (false, false) => {}
                    }
                }
            }
        }
        let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let (precision, recall) = (ratio(tp, tp + fp), ratio(tp, tp + fn_));
        Ok(AuxReport {
            frames: samples.len(),
            accuracy: ratio(pairs - fp - fn_, pairs),
            all_empty_accuracy: ratio(pairs - occupied, pairs),
            precision,
            recall,
            f1: if precision + recall > 0.0 {
                2.0 * precision * recall / (precision + recall)
            } else {
                0.0
            },
            loss: loss / samples.len().max(1) as f64,
        })
    }

    /// Feature maps (B, channels, 7, 7) of prepared inputs, cut from the graph (the encoder is
    /// frozen once pre-trained).
    pub fn encode_pixels(&self, pixels: &[&[u8]]) -> Result<Tensor, VisionError> {
        let frozen = match self.frozen.get() {
            Some(frozen) => frozen,
            None => {
                let made = self.model.freeze()?;
                self.frozen.get_or_init(|| made)
            }
        };
        let per: Vec<Vec<f32>> = pixels.par_iter().map(|p| frozen.features(p)).collect();
        let (b, c) = (pixels.len(), frozen.channels());
        Ok(Tensor::from_vec(
            per.concat(),
            (b, c, GRID, GRID),
            &Device::Cpu,
        )?)
    }

    /// [`VisualEncoder::encode_pixels`] through candle's graph (the layers' `forward`), the
    /// reference the frozen path is tested against.
    pub fn encode_pixels_graph(&self, pixels: &[&[u8]]) -> Result<Tensor, VisionError> {
        let x = pixels_batch(pixels, &Device::Cpu)?;
        Ok(self.model.features(&x)?.detach())
    }

    /// Feature maps of frames, each with its channels reordered by `shuffle`.
    pub fn encode(
        &self,
        frames: &[&RgbFrame],
        shuffle: ChannelShuffle,
    ) -> Result<Tensor, VisionError> {
        let pixels = frames
            .iter()
            .map(|f| encoder_pixels(f, shuffle, self.config().sampling))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&[u8]> = pixels.iter().map(Vec::as_slice).collect();
        self.encode_pixels(&refs)
    }

    /// Writes `<dir>/{model.safetensors, config.json, manifest.json}` (the manifest last).
    pub fn save(
        &self,
        dir: &Path,
        training_data: BTreeMap<String, serde_json::Value>,
        metrics: BTreeMap<String, f64>,
    ) -> Result<(), VisionError> {
        let manifest = Manifest::new(COMPONENT, String::new(), training_data, metrics);
        Ok(save_checkpoint(
            dir,
            &self.varmap,
            &self.model.config(),
            &manifest,
        )?)
    }

    /// Loads a checkpoint written by [`VisualEncoder::save`], checking its manifest and every
    /// tensor's name and shape.
    pub fn load(dir: &Path) -> Result<VisualEncoder, VisionError> {
        let (model, varmap) = open_checkpoint::<EncoderConfig>(dir, COMPONENT, None)?
            .load(|&config, vb| CompactEncoder::new(config, vb.pp(COMPONENT)))?;
        Ok(VisualEncoder {
            model,
            varmap,
            frozen: std::sync::OnceLock::new(),
        })
    }
}

fn batch_of(samples: &[AuxSample], chunk: &[usize]) -> Result<(Tensor, Tensor), VisionError> {
    let pixels: Vec<&[u8]> = chunk
        .iter()
        .map(|&i| samples[i].pixels.as_slice())
        .collect();
    let lists: Vec<&[u16]> = chunk
        .iter()
        .map(|&i| samples[i].occupied.as_slice())
        .collect();
    Ok((
        pixels_batch(&pixels, &Device::Cpu)?,
        occupancy_batch(&lists, &Device::Cpu)?,
    ))
}
