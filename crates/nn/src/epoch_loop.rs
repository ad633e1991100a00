//! The epoch loop the resumable trainers share (the master, the interaction policies, the
//! segmenter and the region classifier): each epoch's seeded sample order and rate from
//! [`EpochSchedule`], one Adam step per batch, a non-finite loss refused before its step,
//! progress after every step, and a hook after every epoch, where a resumable run saves.
//!
//! The model's side is [`TrainSteps`]: a batch's loss and the figures an epoch tallies. An
//! epoch a resumed run has already finished is skipped, but its order (and whatever
//! [`TrainSteps::draw_epoch`] draws) is still drawn, so every later epoch sees what an
//! uninterrupted run gives it.

use std::time::Instant;

use candle_core::Tensor;
use candle_nn::VarMap;

use crate::{adam_for, Adam, AdamConfig, EpochSchedule, NnError};

/// Where the loop stands: the epoch and the step in it, both from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepAt {
    /// The epoch.
    pub epoch: usize,
    /// The step in the epoch.
    pub step: usize,
}

/// An epoch the loop has just finished, as [`TrainSteps::finish_epoch`] sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochEnd {
    /// The epoch, from 0.
    pub epoch: usize,
    /// Its learning rate.
    pub lr: f64,
    /// Its steps.
    pub steps: usize,
    /// Its samples.
    pub samples: usize,
    /// The mean of its steps' losses.
    pub mean_loss: f64,
    /// The wall-clock seconds it took: a figure for reports, which nothing trained reads.
    pub seconds: f64,
}

impl EpochEnd {
    /// Samples trained per second.
    pub fn samples_per_s(&self) -> f64 {
        self.samples as f64 / self.seconds.max(1e-9)
    }
}

/// A model as [`EpochLoop::run`] trains it: the loss of a batch of sample indices, and the
/// figures of an epoch.
pub trait TrainSteps {
    /// The error of the model's crate.
    type Error: From<NnError> + From<candle_core::Error>;
    /// What an epoch carries from step to step: its running sums and, for a model with
    /// dropout, the stream its masks are drawn from.
    type Running;
    /// An epoch's figures, as the run's `train_state.json` records them.
    type Epoch;

    /// Draws what epoch `epoch` needs beyond the loop's sample order; by default nothing. It is
    /// called for every epoch in turn, the finished ones a resumed run skips included.
    fn draw_epoch(&mut self, epoch: usize) {
        let _ = epoch;
    }

    /// The running state of epoch `epoch`, which is about to be trained.
    fn start_epoch(&mut self, epoch: usize) -> Self::Running;

    /// The loss of step `at` over the samples `batch`, its figures added to `running`. The
    /// loop takes the gradient step.
    fn loss(
        &mut self,
        at: StepAt,
        batch: &[usize],
        running: &mut Self::Running,
    ) -> Result<Tensor, Self::Error>;

    /// The error for step `at`, whose loss is not finite.
    fn non_finite(&self, at: StepAt, loss: f64) -> Self::Error;

    /// The figures of the epoch `end` describes, from its running state.
    fn finish_epoch(&mut self, running: Self::Running, end: EpochEnd) -> Self::Epoch;
}

/// The settings of one training run of the shared loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochLoop {
    /// Samples per epoch: the length of each order.
    pub samples: usize,
    /// Epochs; the last of several runs at a tenth of the rate.
    pub epochs: usize,
    /// Samples per step (0 counts as 1).
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seeds the orders.
    pub seed: u64,
    /// The stream of the orders under `seed`, one per trainer, so two trainers given one seed
    /// still draw different orders.
    pub order_stream: u64,
}

impl EpochLoop {
    /// Adam over the variables of `varmap` at the loop's rate, its other settings the defaults.
    pub fn adam(&self, varmap: &VarMap) -> candle_core::Result<Adam> {
        let config = AdamConfig {
            lr: self.lr,
            ..AdamConfig::default()
        };
        adam_for(varmap, config)
    }

    /// Steps per epoch.
    pub fn steps(&self) -> usize {
        self.samples.div_ceil(self.batch.max(1))
    }

    /// Trains `model` for the epochs after those in `epochs` (the finished ones of a resumed
    /// run; empty for a fresh one), each batch's loss from [`TrainSteps::loss`] and one `adam`
    /// step on its gradient. `progress(epoch, step, steps, loss)` is called after every step
    /// and `after_epoch(adam, epochs)` after every epoch, with every epoch so far. Returns every
    /// epoch, the given ones included.
    pub fn run<S: TrainSteps>(
        &self,
        model: &mut S,
        adam: &mut Adam,
        mut epochs: Vec<S::Epoch>,
        mut progress: impl FnMut(usize, usize, usize, f64),
        mut after_epoch: impl FnMut(&Adam, &[S::Epoch]) -> Result<(), S::Error>,
    ) -> Result<Vec<S::Epoch>, S::Error> {
        let mut schedule = EpochSchedule::new(
            self.samples,
            self.epochs,
            self.lr,
            self.seed,
            self.order_stream,
        );
        while let Some((epoch, lr, order)) = schedule.next_epoch() {
            model.draw_epoch(epoch);
            if epoch < epochs.len() {
                continue;
            }
            adam.config.lr = lr;
            let figures = self.run_epoch(model, adam, epoch, lr, order, &mut progress)?;
            epochs.push(figures);
            after_epoch(adam, &epochs)?;
        }
        Ok(epochs)
    }

    /// Trains epoch `epoch` at rate `lr` over the samples in `order`, and returns its figures.
    fn run_epoch<S: TrainSteps>(
        &self,
        model: &mut S,
        adam: &mut Adam,
        epoch: usize,
        lr: f64,
        order: &[usize],
        progress: &mut impl FnMut(usize, usize, usize, f64),
    ) -> Result<S::Epoch, S::Error> {
        let steps = self.steps();
        let started = Instant::now();
        let mut running = model.start_epoch(epoch);
        let mut total = 0.0;
        for (step, batch) in order.chunks(self.batch.max(1)).enumerate() {
            let at = StepAt { epoch, step };
            let loss = model.loss(at, batch, &mut running)?;
            let value = f64::from(loss.to_scalar::<f32>()?);
            if !value.is_finite() {
                return Err(model.non_finite(at, value));
            }
            adam.step(&loss.backward()?)?;
            total += value;
            progress(epoch, step, steps, value);
        }
        let end = EpochEnd {
            epoch,
            lr,
            steps,
            samples: order.len(),
            mean_loss: total / steps.max(1) as f64,
            seconds: started.elapsed().as_secs_f64(),
        };
        Ok(model.finish_epoch(running, end))
    }
}
