//! The second stage of the learned masker: a region classifier over the segmenter's proposals.
//!
//! The segmenter outlines objects more reliably than it names them (on valid_seen some
//! proposal hits the target in ~96% of interactions while the best-scored one hits in ~75%), and
//! its mistakes follow patterns: look-alike classes, rare small classes under-predicted. A
//! classifier per proposal (one hidden layer), over the region's mean class probabilities, its
//! size, place and shape, and its colour and texture statistics, learns those patterns. It is
//! fitted on frames of trajectories the segmenter was not trained on, so it sees the
//! segmenter's errors as they are on new frames.
//!
//! Beside the class it can score an aim: how likely the proposal is the instance an interaction
//! in this view is aimed at, learnt from the interaction frames ([`RegionQuery`]). Where several
//! instances of the queried class are in view, the class cannot choose among them; where they
//! stand in the view and how large they look can.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use hacr_nn::checkpoint::{open_checkpoint, save_checkpoint, EpochSaver};
use hacr_nn::{
    log_sigmoid, seeded_var_builder, EpochEnd, EpochLoop, EpochSchedule, NnError, StepAt,
    TrainSteps,
};
use hacr_types::{InstanceFrame, Manifest, Mask, ObjectClass, RgbFrame, N_OBJECT_CLASSES};

use crate::segmenter::{labelled_with, region_mask, region_means, OUTPUT_SIZE};
use crate::MaskerError;

/// The checkpoint component name, and the prefix of its tensor names.
pub const REGION_COMPONENT: &str = "masker-regions";

/// Features of one proposal: the mean probability of each class over the region; its relative
/// log size, bounding-box height and width, and centroid row and column (fractions of the output
/// grid); the mean and the standard deviation of each colour channel of its frame pixels; and
/// [`PATTERN_FEATURES`] figures of its texture.
pub const REGION_FEATURES: usize = N_OBJECT_CLASSES + 11 + PATTERN_FEATURES;

/// Texture figures of a proposal, read from the full-resolution frame, where the renderer's
/// per-class patterns (stripes, checks, dots at a per-class period) show and the segmenter's
/// half-resolution input blurs them: the ratio of the 10th to the 90th percentile of the
/// luminance (how deep the pattern darkens), the share of pixels darker than midway between
/// them, the share of horizontally and of vertically adjacent pixel pairs that cross between
/// dark and light (the pattern's frequency in pixels), and those crossings counted across the
/// region's width and height (tenths; the pattern's frequency over the object, which does not
/// depend on its distance).
pub const PATTERN_FEATURES: usize = 6;

/// The features of the proposal `region` (cell indices) in per-cell probabilities
/// (classes x 75 x 75) of `frame` (300 x 300).
pub fn region_features(probs: &[f32], frame: &RgbFrame, region: &[usize]) -> Vec<f32> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let n = region.len().max(1) as f32;
    let mut out = region_means(probs, region);
    let side = OUTPUT_SIZE as f32;
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    let (mut rs, mut cs) = (0f32, 0f32);
    for &i in region {
        let (r, c) = (i / OUTPUT_SIZE, i % OUTPUT_SIZE);
        (r0, r1, c0, c1) = (r0.min(r), r1.max(r), c0.min(c), c1.max(c));
        rs += r as f32;
        cs += c as f32;
    }
    let (height, width) = (
        (r1 + 1).saturating_sub(r0) as f32,
        (c1 + 1).saturating_sub(c0) as f32,
    );
    out.push((1.0 + n).ln() / (1.0 + cells as f32).ln());
    out.push(height / side);
    out.push(width / side);
    out.push(rs / n / side);
    out.push(cs / n / side);
    // Each output cell covers step x step frame pixels.
    let size = frame.size;
    let step = size / OUTPUT_SIZE;
    let pixel_indices = || {
        region.iter().flat_map(move |&i| {
            let (r, c) = (i / OUTPUT_SIZE * step, i % OUTPUT_SIZE * step);
            (0..step * step).map(move |j| (r + j / step) * size + c + j % step)
        })
    };
    let count = n * (step * step) as f32;
    let value = |j: usize, k: usize| f32::from(frame.pixels[j][k]) / 255.0;
    let means: Vec<f32> = (0..3)
        .map(|k| pixel_indices().map(|j| value(j, k)).sum::<f32>() / count)
        .collect();
    out.extend(&means);
    // Two passes, so a flat colour has a deviation of exactly 0.
    for (k, mean) in means.iter().enumerate() {
        let squares = pixel_indices()
            .map(|j| (value(j, k) - mean).powi(2))
            .sum::<f32>();
        out.push((squares / count).sqrt());
    }
    out.extend(pattern_features(frame, region, step, (height, width)));
    out
}

/// [`PATTERN_FEATURES`] of a region whose cells cover `step` x `step` frame pixels and whose
/// bounding box is `(height, width)` cells.
fn pattern_features(
    frame: &RgbFrame,
    region: &[usize],
    step: usize,
    (height, width): (f32, f32),
) -> [f32; PATTERN_FEATURES] {
    let size = frame.size;
    let luminance = |j: usize| frame.pixels[j].iter().map(|&v| f32::from(v)).sum::<f32>() / 765.0;
    let mut inside = vec![false; OUTPUT_SIZE * OUTPUT_SIZE];
    for &i in region {
        inside[i] = true;
    }
    let mut values: Vec<f32> = Vec::with_capacity(region.len() * step * step);
    for &i in region {
        let (r, c) = (i / OUTPUT_SIZE * step, i % OUTPUT_SIZE * step);
        for j in 0..step * step {
            values.push(luminance((r + j / step) * size + c + j % step));
        }
    }
    if values.is_empty() {
        return [0.0; PATTERN_FEATURES];
    }
    values.sort_by(f32::total_cmp);
    let at = |q: f32| values[((values.len() - 1) as f32 * q).round() as usize];
    let (low, high) = (at(0.1), at(0.9));
    let depth = if high > 0.0 { low / high } else { 1.0 };
    let middle = (low + high) / 2.0;
    // A spread under 5% of the light level is shading, not a pattern.
    let patterned = high - low > 0.05 * high;
    let dark = if patterned {
        values.partition_point(|&v| v < middle) as f32 / values.len() as f32
    } else {
        0.0
    };
    // Crossings between dark and light over pixel pairs inside the region, along rows (dr = 0)
    // and along columns (dr = 1).
    let crossings = |dr: usize| {
        let (mut pairs, mut crossed) = (0usize, 0usize);
        for &i in region {
            let (r, c) = (i / OUTPUT_SIZE * step, i % OUTPUT_SIZE * step);
            for j in 0..step * step {
                let (y, x) = (r + j / step, c + j % step);
                let (y2, x2) = (y + dr, x + 1 - dr);
                if y2 >= size || x2 >= size || !inside[y2 / step * OUTPUT_SIZE + x2 / step] {
                    continue;
                }
                pairs += 1;
                let (a, b) = (luminance(y * size + x), luminance(y2 * size + x2));
                crossed += usize::from((a < middle) != (b < middle));
            }
        }
        if patterned && pairs > 0 {
            crossed as f32 / pairs as f32
        } else {
            0.0
        }
    };
    let (across, down) = (crossings(0), crossings(1));
    let span = step as f32 / 10.0;
    [
        depth,
        dark,
        across,
        down,
        across * width * span,
        down * height * span,
    ]
}

/// Below this mean probability of a class (from the segmenter) a proposal that is not of the
/// class does not compete for it: training leaves it out of the class's [`RegionQuery`]s, so
/// the aim never learns to rank it, and the masker leaves it out of the class's candidates.
pub const COMPETING_PROBABILITY: f32 = 0.01;

/// Whether a proposal competes for a class: the segmenter gives it at least
/// [`COMPETING_PROBABILITY`] of the class (`probability`, its mean over the proposal), or it is
/// `labelled` with the class (by its true label in training, by the region classifier's most
/// probable class at inference). The one definition training ([`region_query`]) and inference
/// ([`query_aims`]) share.
pub fn competes(probability: f32, labelled: bool) -> bool {
    probability >= COMPETING_PROBABILITY || labelled
}

/// The power the masker raises aims to. The choice loss fixes only the differences of the log aims
/// of competing proposals (its softmax ignores a shift shared by all), and on its training frames
/// it drives them far apart: aims of 1e-11 beside 1. A power under 1 scales those differences down,
/// as a temperature does, so on new frames the class probability keeps a say beside an
/// overconfident aim. Chosen on held-out train trajectories (docs/results/masker.md's results).
pub const AIM_POWER: f32 = 0.4;

/// The aims the masker scores proposals with for `class`: each of the head's `aim`s (one per
/// proposal) raised to `power`, and 0 for a proposal that does not compete for the class, one
/// to which the segmenter gives under [`COMPETING_PROBABILITY`] of it (the first
/// `N_OBJECT_CLASSES` of its `features`, [`REGION_FEATURES`] per proposal) and to which the
/// head (its row of `class_probs`) gives another class more. When no proposal competes, none
/// is left out.
pub fn query_aims(
    features: &[f32],
    class_probs: &[f32],
    aim: &[f32],
    class: ObjectClass,
    power: f32,
) -> Vec<f32> {
    let k = class.index();
    let competes: Vec<bool> = (0..aim.len())
        .map(|j| {
            let row = &class_probs[j * N_OBJECT_CLASSES..(j + 1) * N_OBJECT_CLASSES];
            competes(features[j * REGION_FEATURES + k], labelled_with(row, k))
        })
        .collect();
    let any = competes.contains(&true);
    aim.iter()
        .zip(&competes)
        .map(|(&a, &c)| if c || !any { a.powf(power) } else { 0.0 })
        .collect()
}

/// The class a proposal shows: the most frequent of its cells' labels (ties to the lower
/// class index; background when most of it shows no object).
pub fn region_label(labels: &[u32], region: &[usize]) -> u32 {
    let mut count: BTreeMap<u32, usize> = BTreeMap::new();
    for &i in region {
        *count.entry(labels[i]).or_default() += 1;
    }
    count
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map_or(0, |(label, _)| label)
}

/// The training proposals of one frame: each of the segmenter's `regions` (output cells) with
/// its features in the per-cell probabilities `probs` of `frame`, and the class its cells show
/// in the true per-cell `labels` ([`crate::segmenter::cell_labels`]).
pub fn region_samples(
    probs: &[f32],
    frame: &RgbFrame,
    regions: &[Vec<usize>],
    labels: &[u32],
) -> Vec<RegionSample> {
    regions
        .iter()
        .map(|region| RegionSample {
            features: region_features(probs, frame, region),
            label: region_label(labels, region),
            cells: region.len(),
        })
        .collect()
}

/// The choice an interaction frame asks of its proposals `regions`, whose samples are
/// `samples` (the first being sample `first` of the training set): the proposal that
/// `selects` the target (instance `target` of `truth`, of class `class`) by ALFRED's IoU rule,
/// the one covering most of it if several do, among the proposals that
/// [`compete`](competes) for the class. `None` when no proposal selects the target.
pub fn region_query(
    truth: &InstanceFrame,
    target: (u32, ObjectClass),
    regions: &[Vec<usize>],
    samples: &[RegionSample],
    first: usize,
    selects: impl Fn(&Mask) -> bool,
) -> Option<RegionQuery> {
    let (target, class) = (target.0, target.1.index());
    let size = truth.size;
    let step = size / OUTPUT_SIZE;
    // Target pixels in each output cell.
    let mut covered = vec![0usize; OUTPUT_SIZE * OUTPUT_SIZE];
    for (i, &id) in truth.ids.iter().enumerate() {
        if id == target {
            covered[(i / size / step) * OUTPUT_SIZE + i % size / step] += 1;
        }
    }
    // Only a proposal that overlaps the target can select it.
    let (best, _) = regions
        .iter()
        .enumerate()
        .map(|(j, r)| (j, r.iter().map(|&i| covered[i]).sum::<usize>()))
        .filter(|&(j, overlap)| overlap > 0 && selects(&region_mask(&regions[j], size)))
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?;
    let competing: Vec<usize> = (0..regions.len())
        .filter(|&j| {
            j == best
                || competes(
                    samples[j].features[class],
                    samples[j].label as usize == class,
                )
        })
        .collect();
    Some(RegionQuery {
        target: competing.iter().position(|&j| j == best)?,
        proposals: competing.into_iter().map(|j| j + first).collect(),
        class: class as u32,
    })
}

/// One training proposal: its features, the class it shows and its size.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionSample {
    /// [`region_features`] of the proposal.
    pub features: Vec<f32>,
    /// [`region_label`] of the proposal.
    pub label: u32,
    /// Output cells in the region. A proposal weighs the square root of it in the loss, so the
    /// many one-cell fragments do not outweigh the objects.
    pub cells: usize,
}

/// How to fit the region classifier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionTrainConfig {
    /// Passes over the proposals.
    pub epochs: usize,
    /// Proposals per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seeds the weights and the sample order.
    pub seed: u64,
    /// Weight of the choice loss of the [`RegionQuery`]s beside the per-proposal class loss (0
    /// leaves it out; heads fitted before it existed were fitted without).
    #[serde(default)]
    pub query_weight: f64,
}

impl Default for RegionTrainConfig {
    fn default() -> RegionTrainConfig {
        RegionTrainConfig {
            epochs: 20,
            batch: 256,
            lr: 1e-2,
            seed: 1,
            query_weight: 1.0,
        }
    }
}

/// One interaction frame as the choice rule meets it: the proposals of the frame that compete
/// for the class an interaction asks for, and which of them selects its target.
///
/// A proposal's score for a class is its probability of the class times its aim, the
/// probability that it is the instance an interaction in this view is aimed at. The choice loss
/// is the cross-entropy, over the competitors, of a softmax of their log scores: it rewards
/// ranking the target first, which is what the rule's highest-score choice needs when several
/// instances of the class are in view, and what the class loss cannot ask for (they are all of
/// the class). Only the aim learns from it: the class probabilities stay what the class loss
/// makes them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegionQuery {
    /// Sample indices of the competing proposals.
    pub proposals: Vec<usize>,
    /// The queried class index.
    pub class: u32,
    /// Which of `proposals` selects the target.
    pub target: usize,
}

/// One epoch of the region classifier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionEpoch {
    /// Epoch index from 0.
    pub epoch: usize,
    /// Mean cross-entropy of the class output (the choice loss apart).
    pub loss: f64,
    /// Share of proposals whose arg-max class is their label.
    pub accuracy: f64,
    /// Mean choice loss over the queries (0 without any).
    pub query_loss: f64,
    /// Share of queries whose target scored highest among its frame's proposals.
    pub query_accuracy: f64,
}

impl RegionEpoch {
    /// The epoch's figures as manifest metrics.
    pub fn metrics(&self) -> BTreeMap<String, f64> {
        [
            ("loss", self.loss),
            ("accuracy", self.accuracy),
            ("query_loss", self.query_loss),
            ("query_accuracy", self.query_accuracy),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// Epochs as a table.
    pub fn table(epochs: &[RegionEpoch]) -> hacr_types::Table {
        let mut table = hacr_types::Table::new(&[
            "epoch",
            "loss",
            "proposals right",
            "choice loss",
            "targets ranked first",
        ]);
        for e in epochs {
            table.row([
                e.epoch.to_string(),
                format!("{:.4}", e.loss),
                hacr_types::percent(e.accuracy),
                format!("{:.4}", e.query_loss),
                hacr_types::percent(e.query_accuracy),
            ]);
        }
        table
    }
}

/// Width of the region classifier's hidden layer.
pub const REGION_HIDDEN: usize = 256;

/// The region classifier: a hidden layer of [`REGION_HIDDEN`] rectified units and a softmax
/// over the classes (`hidden.{weight,bias}`, `out.{weight,bias}` under the component's
/// prefix). The hidden layer lets it combine features, such as a pattern's crossings with the
/// region's size. A clone shares the weights.
#[derive(Clone)]
pub struct RegionHead {
    hidden: Linear,
    out: Linear,
    aim: Option<Linear>,
    varmap: VarMap,
}

impl std::fmt::Debug for RegionHead {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegionHead").finish_non_exhaustive()
    }
}

/// The head's shape, recorded in its config file: the feature count it was built for, and
/// whether it has an aim output (heads saved before the aim existed have none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
struct RegionHeadConfig {
    features: usize,
    hidden: usize,
    classes: usize,
    #[serde(default)]
    aim: bool,
}

impl RegionHeadConfig {
    /// The shape this build's fresh heads have.
    const BUILT: RegionHeadConfig = RegionHeadConfig {
        features: REGION_FEATURES,
        hidden: REGION_HIDDEN,
        classes: N_OBJECT_CLASSES,
        aim: true,
    };
}

impl RegionHead {
    /// A fresh head whose weights are seeded by `seed`, with an aim output when `aim` (it is
    /// trained by the choice loss alone, so such a head needs queries to train on).
    pub fn untrained(seed: u64, aim: bool) -> Result<RegionHead, MaskerError> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, &Device::Cpu);
        Self::build(varmap, vb, aim)
    }

    fn build(varmap: VarMap, vb: VarBuilder, aim: bool) -> Result<RegionHead, MaskerError> {
        let (hidden, out, aim) = Self::layers(vb, aim).map_err(tensor)?;
        Ok(RegionHead {
            hidden,
            out,
            aim,
            varmap,
        })
    }

    /// The hidden layer, the class output and (with `aim`) the aim output, from `vb`.
    fn layers(vb: VarBuilder, aim: bool) -> candle_core::Result<(Linear, Linear, Option<Linear>)> {
        let vb = vb.pp(REGION_COMPONENT);
        let hidden = candle_nn::linear(REGION_FEATURES, REGION_HIDDEN, vb.pp("hidden"))?;
        let out = candle_nn::linear(REGION_HIDDEN, N_OBJECT_CLASSES, vb.pp("out"))?;
        let aim = aim
            .then(|| candle_nn::linear(REGION_HIDDEN, 1, vb.pp("aim")))
            .transpose()?;
        Ok((hidden, out, aim))
    }

    /// Class logits (N, classes) and aim logits (N, 1) of a batch of features
    /// (N, [`REGION_FEATURES`]).
    fn forward(&self, x: &Tensor) -> candle_core::Result<(Tensor, Option<Tensor>)> {
        let h = self.hidden.forward(x)?.relu()?;
        let aim = self.aim.as_ref().map(|a| a.forward(&h)).transpose()?;
        Ok((self.out.forward(&h)?, aim))
    }

    /// Fits the head to `samples` and, with a `query_weight` above 0, to the choices `queries`
    /// ask of them (spread over the steps, each step taking its share), calling
    /// `progress(epoch, step, steps, loss)` after every step; the last epoch runs at a tenth of
    /// the learning rate.
    pub fn train(
        &mut self,
        samples: &[RegionSample],
        queries: &[RegionQuery],
        train: RegionTrainConfig,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<Vec<RegionEpoch>, MaskerError> {
        let queries = self.check(samples, queries, train)?;
        let epoch_loop = epoch_loop(samples, train);
        let mut adam = epoch_loop.adam(&self.varmap)?;
        let mut steps = self.steps(&epoch_loop, samples, queries, train);
        epoch_loop.run(&mut steps, &mut adam, Vec::new(), progress, |_, _| Ok(()))
    }

    /// Trains as [`RegionHead::train`] does, leaving `dir` a complete checkpoint after every
    /// epoch (weights, config, optimizer state, the manifest with `training_data` and the
    /// epoch's figures, and `train_state.json` last). With `resume` and a finished epoch in `dir`, it
    /// goes on after the last one and gives the weights an uninterrupted run gives; a run of
    /// another shape, other settings or another number of proposals is refused, naming what
    /// differs. Returns every epoch's figures (resumed ones included) and how many were resumed.
    #[allow(clippy::too_many_arguments)]
    pub fn train_into(
        &mut self,
        dir: &Path,
        samples: &[RegionSample],
        queries: &[RegionQuery],
        train: RegionTrainConfig,
        resume: bool,
        training_data: &BTreeMap<String, serde_json::Value>,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<RegionEpoch>, usize), MaskerError> {
        let queries = self.check(samples, queries, train)?;
        let epoch_loop = epoch_loop(samples, train);
        let mut adam = epoch_loop.adam(&self.varmap)?;
        let config = self.config();
        let saver = EpochSaver {
            dir,
            component: REGION_COMPONENT,
            config: &config,
            train,
            samples: samples.len(),
            training_data,
        };
        let done: Vec<RegionEpoch> = saver.start(resume, &self.varmap, &mut adam)?;
        let resumed = done.len();
        let mut steps = self.steps(&epoch_loop, samples, queries, train);
        let epochs = epoch_loop.run(&mut steps, &mut adam, done, progress, |adam, epochs| {
            let metrics = epochs.last().map_or_else(BTreeMap::new, |e| e.metrics());
            Ok(saver.save(&self.varmap, adam, epochs, metrics)?)
        })?;
        Ok((epochs, resumed))
    }

    /// The head's side of `epoch_loop` over `samples` and `queries`: the queries' own seeded
    /// orders, each step taking its share of the epoch's order.
    fn steps<'a>(
        &'a self,
        epoch_loop: &EpochLoop,
        samples: &'a [RegionSample],
        queries: &'a [RegionQuery],
        train: RegionTrainConfig,
    ) -> RegionSteps<'a> {
        RegionSteps {
            head: self,
            samples,
            queries,
            query_weight: train.query_weight,
            query_schedule: EpochSchedule::new(
                queries.len(),
                train.epochs,
                train.lr,
                train.seed,
                29,
            ),
            per_step: queries.len().div_ceil(epoch_loop.steps().max(1)),
        }
    }

    /// The head's shape as its config file records it.
    fn config(&self) -> RegionHeadConfig {
        RegionHeadConfig {
            aim: self.aim.is_some(),
            ..RegionHeadConfig::BUILT
        }
    }

    fn check<'q>(
        &self,
        samples: &[RegionSample],
        queries: &'q [RegionQuery],
        train: RegionTrainConfig,
    ) -> Result<&'q [RegionQuery], MaskerError> {
        if let Some((i, s)) = samples
            .iter()
            .enumerate()
            .find(|(_, s)| s.features.len() != REGION_FEATURES)
        {
            return Err(MaskerError::Training(format!(
                "component {REGION_COMPONENT}: sample {i} has {} features, expected {REGION_FEATURES}",
                s.features.len()
            )));
        }
        if let Some((i, q)) = queries.iter().enumerate().find(|(_, q)| {
            q.target >= q.proposals.len()
                || q.proposals.iter().any(|&j| j >= samples.len())
                || q.class as usize >= N_OBJECT_CLASSES
        }) {
            return Err(MaskerError::Training(format!(
                "component {REGION_COMPONENT}: query {i} (target {} of {} proposals, class {}) is out of range of {} samples",
                q.target,
                q.proposals.len(),
                q.class,
                samples.len()
            )));
        }
        let choosing = train.query_weight > 0.0 && !queries.is_empty();
        if choosing != self.aim.is_some() {
            return Err(MaskerError::Training(format!(
                "component {REGION_COMPONENT}: a head {} an aim output, trained with {} queries at weight {}: the aim is trained by the queries alone",
                if self.aim.is_some() { "with" } else { "without" },
                queries.len(),
                train.query_weight
            )));
        }
        Ok(if choosing { queries } else { &[] })
    }

    /// The mean choice loss of `queries` and how many of them score their target strictly
    /// highest.
    fn choice_loss(
        &self,
        samples: &[RegionSample],
        queries: &[&RegionQuery],
    ) -> candle_core::Result<(Tensor, usize)> {
        let rows: usize = queries.iter().map(|q| q.proposals.len()).sum();
        let x: Vec<f32> = queries
            .iter()
            .flat_map(|q| &q.proposals)
            .flat_map(|&j| samples[j].features.iter().copied())
            .collect();
        let x = Tensor::from_vec(x, (rows, REGION_FEATURES), &Device::Cpu)?;
        let (logits, aim) = self.forward(&x)?;
        let aim = aim.ok_or_else(|| candle_core::Error::Msg("the head has no aim".into()))?;
        let log_probs = candle_nn::ops::log_softmax(&logits.detach(), D::Minus1)?;
        let log_aim = log_sigmoid(&aim.squeeze(1)?)?;
        let (mut losses, mut first, mut offset) = (Vec::new(), 0usize, 0usize);
        for q in queries {
            let n = q.proposals.len();
            let scores = (log_probs
                .narrow(0, offset, n)?
                .narrow(1, q.class as usize, 1)?
                .squeeze(1)?
                + log_aim.narrow(0, offset, n)?)?;
            let ranked = candle_nn::ops::log_softmax(&scores, 0)?;
            losses.push(ranked.narrow(0, q.target, 1)?.neg()?);
            let values: Vec<f32> = scores.to_vec1()?;
            let best = values[q.target];
            first += usize::from(
                values
                    .iter()
                    .enumerate()
                    .all(|(j, &v)| j == q.target || v < best),
            );
            offset += n;
        }
        let loss = Tensor::cat(&losses, 0)?.mean_all()?;
        Ok((loss, first))
    }

    /// Class probabilities (one row of `N_OBJECT_CLASSES` per proposal) of the features of
    /// `regions` proposals, flattened row by row.
    pub fn probabilities(&self, features: &[f32], regions: usize) -> Result<Vec<f32>, MaskerError> {
        Ok(self.predict(features, regions)?.0)
    }

    /// [`RegionHead::probabilities`], and each proposal's aim (`None` for a head fitted without
    /// one).
    pub fn predict(
        &self,
        features: &[f32],
        regions: usize,
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), MaskerError> {
        if regions == 0 {
            return Ok((Vec::new(), self.aim.as_ref().map(|_| Vec::new())));
        }
        let x = Tensor::from_slice(features, (regions, REGION_FEATURES), &Device::Cpu)
            .map_err(tensor)?;
        let (logits, aim) = self.forward(&x).map_err(tensor)?;
        let probs = candle_nn::ops::softmax(&logits, D::Minus1)
            .and_then(|p| p.to_dtype(DType::F32))
            .and_then(|p| p.flatten_all())
            .and_then(|p| p.to_vec1())
            .map_err(tensor)?;
        let aim = aim
            .map(|a| candle_nn::ops::sigmoid(&a).and_then(|a| a.flatten_all()?.to_vec1()))
            .transpose()
            .map_err(tensor)?;
        Ok((probs, aim))
    }

    /// Whether the head scores how likely each proposal is to be aimed at.
    pub fn has_aim(&self) -> bool {
        self.aim.is_some()
    }

    /// Writes `<dir>/{model.safetensors, config.json, manifest.json}` (the manifest last).
    pub fn save(
        &self,
        dir: &Path,
        training_data: BTreeMap<String, serde_json::Value>,
        metrics: BTreeMap<String, f64>,
    ) -> Result<(), MaskerError> {
        let manifest = Manifest::new(REGION_COMPONENT, String::new(), training_data, metrics);
        save_checkpoint(dir, &self.varmap, &self.config(), &manifest).map_err(checkpoint)
    }

    /// Loads a head written by [`RegionHead::save`], checking its manifest, its feature and
    /// class counts, and every tensor's name and shape.
    pub fn load(dir: &Path) -> Result<RegionHead, MaskerError> {
        let checkpoint = open_checkpoint::<RegionHeadConfig>(dir, REGION_COMPONENT, None)?;
        let config = checkpoint.config;
        let expected = RegionHeadConfig {
            aim: config.aim,
            ..RegionHeadConfig::BUILT
        };
        if config != expected {
            return Err(MaskerError::Config {
                message: format!(
                    "built for {} features, {} hidden units and {} classes, this build has {}, {} and {}",
                    config.features,
                    config.hidden,
                    config.classes,
                    expected.features,
                    expected.hidden,
                    expected.classes
                ),
                path: dir.join(hacr_nn::checkpoint::CONFIG_FILE),
            });
        }
        let (layers, varmap) = checkpoint.load(|c, vb| Self::layers(vb, c.aim))?;
        let (hidden, out, aim) = layers;
        Ok(RegionHead {
            hidden,
            out,
            aim,
            varmap,
        })
    }
}

/// Cross-entropy of logits (N, classes) against `labels`, each row weighted by `weights`
/// (a weighted mean).
fn weighted_cross_entropy(
    logits: &Tensor,
    labels: &[u32],
    weights: &[f32],
) -> candle_core::Result<Tensor> {
    let device = logits.device();
    let y = Tensor::new(labels, device)?.unsqueeze(1)?;
    let picked = candle_nn::ops::log_softmax(logits, D::Minus1)?
        .gather(&y, 1)?
        .squeeze(1)?;
    let total: f32 = weights.iter().sum();
    let w = Tensor::new(weights, device)?;
    (picked * w)?
        .sum_all()?
        .affine(-1.0 / f64::from(total.max(1e-12)), 0.0)
}

fn tensor(e: candle_core::Error) -> MaskerError {
    MaskerError::Tensor(e)
}

/// The epoch loop of the region classifier over `samples` under `train`.
fn epoch_loop(samples: &[RegionSample], train: RegionTrainConfig) -> EpochLoop {
    EpochLoop {
        samples: samples.len(),
        epochs: train.epochs,
        batch: train.batch,
        lr: train.lr,
        seed: train.seed,
        order_stream: 23,
    }
}

/// The region classifier's side of the shared epoch loop: each batch's proposals and class
/// loss, and the step's share of the queries and their choice loss.
struct RegionSteps<'a> {
    head: &'a RegionHead,
    samples: &'a [RegionSample],
    queries: &'a [RegionQuery],
    query_weight: f64,
    /// The queries' orders, one drawn per epoch beside the proposals'.
    query_schedule: EpochSchedule,
    /// Queries per step.
    per_step: usize,
}

/// An epoch's sums: the class loss over proposals and the proposals classed right, the choice
/// loss over queries and the queries whose target ranks first.
#[derive(Default)]
struct RegionTally {
    loss: f64,
    right: usize,
    query_loss: f64,
    query_right: usize,
}

impl TrainSteps for RegionSteps<'_> {
    type Error = MaskerError;
    type Running = RegionTally;
    type Epoch = RegionEpoch;

    fn draw_epoch(&mut self, _epoch: usize) {
        self.query_schedule.next_epoch();
    }

    fn start_epoch(&mut self, _epoch: usize) -> RegionTally {
        RegionTally::default()
    }

    fn loss(
        &mut self,
        at: StepAt,
        batch: &[usize],
        tally: &mut RegionTally,
    ) -> Result<Tensor, MaskerError> {
        let (samples, queries) = (self.samples, self.queries);
        let asked: Vec<&RegionQuery> = self
            .query_schedule
            .order()
            .iter()
            .skip(at.step * self.per_step)
            .take(self.per_step)
            .map(|&i| &queries[i])
            .collect();
        let x: Vec<f32> = batch
            .iter()
            .flat_map(|&i| samples[i].features.iter().copied())
            .collect();
        let y: Vec<u32> = batch.iter().map(|&i| samples[i].label).collect();
        let w: Vec<f32> = batch
            .iter()
            .map(|&i| (samples[i].cells as f32).sqrt())
            .collect();
        let x = Tensor::from_vec(x, (batch.len(), REGION_FEATURES), &Device::Cpu)?;
        let logits = self.head.forward(&x)?.0;
        let mut l = weighted_cross_entropy(&logits, &y, &w)?;
        let class_loss = f64::from(l.to_scalar::<f32>()?);
        if !asked.is_empty() {
            let (choice, ranked_first) = self.head.choice_loss(samples, &asked)?;
            tally.query_loss += f64::from(choice.to_scalar::<f32>()?) * asked.len() as f64;
            tally.query_right += ranked_first;
            l = (l + choice.affine(self.query_weight, 0.0)?)?;
        }
        let predicted: Vec<u32> = logits.argmax(D::Minus1)?.to_vec1()?;
        tally.right += predicted
            .iter()
            .zip(batch)
            .filter(|(p, &i)| **p == samples[i].label)
            .count();
        tally.loss += class_loss * batch.len() as f64;
        Ok(l)
    }

    fn non_finite(&self, at: StepAt, loss: f64) -> MaskerError {
        MaskerError::NonFiniteLoss {
            component: REGION_COMPONENT,
            epoch: at.epoch,
            step: at.step,
            loss,
        }
    }

    fn finish_epoch(&mut self, tally: RegionTally, end: EpochEnd) -> RegionEpoch {
        let n = self.samples.len().max(1) as f64;
        let asked = self.queries.len().max(1) as f64;
        RegionEpoch {
            epoch: end.epoch,
            loss: tally.loss / n,
            accuracy: tally.right as f64 / n,
            query_loss: tally.query_loss / asked,
            query_accuracy: tally.query_right as f64 / asked,
        }
    }
}

fn checkpoint(e: NnError) -> MaskerError {
    MaskerError::Checkpoint(e)
}
