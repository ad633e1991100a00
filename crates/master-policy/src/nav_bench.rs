//! The master's training-step benchmark (`cargo xtask bench master-step`, `cargo bench -p
//! hacr-master-policy`): one teacher-forced step of a batch of 16 episodes of 40 navigation
//! steps, two subtasks of 20 tokens each (the switch half-way), five views of the compact
//! encoder's 64 x 49 features, paper sizes, Adam. `bench/pytorch_master_step.py` is the same
//! network in PyTorch.

use std::collections::BTreeMap;
use std::time::Instant;

use candle_core::{Device, Tensor};
use hacr_language::Vocab;
use hacr_nn::{adam_for, Adam, AdamConfig};
use hacr_types::{LowAction, ObjectClass, SeededRng};

use crate::nav_train::NavBatch;
use crate::{
    CellKernel, MemoryFeatures, NavAction, NavConfig, NavEpisode, NavError, NavModel, NavPreset,
    NavSizes, NavStep,
};

/// A prepared training step, timed by [`MasterStepBench::time`].
pub struct MasterStepBench {
    model: NavModel,
    adam: Adam,
    batch: NavBatch,
}

impl std::fmt::Debug for MasterStepBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MasterStepBench")
            .field("model", &self.model)
            .finish_non_exhaustive()
    }
}

/// The benchmark's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MasterStepShape {
    /// Episodes per step.
    pub batch: usize,
    /// Navigation steps per episode.
    pub steps: usize,
    /// Tokens per subtask text.
    pub tokens: usize,
    /// Feature channels per view.
    pub channels: usize,
}

impl Default for MasterStepShape {
    /// The issue's: batch 16, 40 steps, 20 tokens, the compact encoder's 64 channels.
    fn default() -> MasterStepShape {
        MasterStepShape {
            batch: 16,
            steps: 40,
            tokens: 20,
            channels: 64,
        }
    }
}

impl MasterStepBench {
    /// A master of `sizes` with the `kernel` cell, a 2,000-word vocabulary and a batch of
    /// random episodes of `shape`, seeded.
    pub fn new(
        sizes: NavSizes,
        kernel: CellKernel,
        shape: MasterStepShape,
    ) -> Result<MasterStepBench, NavError> {
        let words: Vec<String> = (0..1998).map(|i| format!("w{i}")).collect();
        let vocab = Vocab::build(words.iter().map(String::as_str), 1);
        let mut config = NavConfig::new(NavPreset::Paper, sizes, vocab.len(), shape.channels);
        config.kernel = kernel;
        let model = NavModel::untrained(&config, vocab, 1)?;
        let mut rng = SeededRng::new(7);
        let mut stacks = BTreeMap::new();
        let mut episodes = Vec::new();
        for e in 0..shape.batch {
            let key = format!("bench-{e}");
            let mut text = || -> String {
                (0..shape.tokens)
                    .map(|_| words[rng.below(words.len())].as_str())
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            let texts = vec![text(), text()];
            let half = shape.steps / 2;
            let steps = (0..shape.steps)
                .map(|i| NavStep {
                    state: i,
                    action: if i + 1 == half || i + 1 == shape.steps {
                        NavAction::Manipulate
                    } else {
                        NavAction::Move(LowAction::NAVIGATION[rng.below(5)])
                    },
                    subtask: usize::from(i >= half),
                    subgoal: 2 * usize::from(i >= half),
                    executed: None,
                })
                .collect();
            episodes.push(NavEpisode {
                key: key.clone(),
                states: shape.steps,
                subgoals: 4,
                steps,
                objects: vec![
                    ObjectClass::from_index(1 + e % 100)
                        .unwrap_or(ObjectClass::BACKGROUND);
                    2
                ],
                annotations: vec![texts],
                predicted: Vec::new(),
            });
            let values: Vec<f32> = (0..shape.steps * 5 * shape.channels * hacr_vision::CELLS)
                .map(|_| rng.normal() as f32)
                .collect();
            let stack = Tensor::from_vec(
                values,
                (shape.steps, 5, shape.channels, hacr_vision::CELLS),
                &Device::Cpu,
            )?;
            stacks.insert(key, vec![stack]);
        }
        let features = MemoryFeatures {
            channels: shape.channels,
            stacks,
        };
        let rows: Vec<(usize, usize)> = (0..shape.batch).map(|e| (e, 0)).collect();
        let batch = model.batch(&episodes, &features, &rows, &[], 1, 0)?;
        let adam = adam_for(&model.varmap, AdamConfig::default())?;
        Ok(MasterStepBench { model, adam, batch })
    }

    /// The model's parameter count.
    pub fn parameters(&self) -> usize {
        self.model
            .varmap
            .all_vars()
            .iter()
            .map(|v| v.elem_count())
            .sum()
    }

    /// One training step (forward, backward, Adam); returns the loss.
    pub fn step(&mut self) -> Result<f32, NavError> {
        let mut rng = SeededRng::new(3);
        let mut dropout = hacr_nn::decoder::Dropout {
            p: self.model.config().dropout,
            rng: &mut rng,
        };
        let figures = self.model.loss(&self.batch, Some(&mut dropout))?;
        let grads = figures.loss.backward()?;
        self.adam.step(&grads)?;
        Ok(figures.loss.to_scalar::<f32>()?)
    }

    /// `steps` timed steps after `warmup` untimed ones, in milliseconds, sorted.
    pub fn time(&mut self, warmup: usize, steps: usize) -> Result<Vec<f64>, NavError> {
        for _ in 0..warmup {
            self.step()?;
        }
        let mut times = Vec::with_capacity(steps);
        for _ in 0..steps {
            let started = Instant::now();
            self.step()?;
            times.push(started.elapsed().as_secs_f64() * 1000.0);
        }
        times.sort_by(f64::total_cmp);
        Ok(times)
    }
}
