//! The learned masker: training the segmenter on rendered frames, saving and loading it, and
//! answering [`ObjectMasker`] queries with it.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;

use hacr_nn::checkpoint::{open_checkpoint, save_checkpoint, EpochSaver};
use hacr_nn::{seeded_var_builder, EpochEnd, EpochLoop, NnError, StepAt, TrainSteps};
use hacr_types::{
    InstanceFrame, Manifest, Mask, ObjectClass, ObjectMasker, Observation, RgbFrame, ScoredMask,
    FRAME_SIZE, N_OBJECT_CLASSES,
};

use crate::regions::{query_aims, region_features, RegionHead, AIM_POWER};
use crate::segmenter::{
    balanced_weights, boundary_loss, boundary_probabilities, cell_boundaries, cell_labels,
    input_batch, input_pixels, instance_regions, loss, mean_scored, predictions, probabilities,
    proposals, ranked_candidates, region_mask, region_means, Segmenter, SegmenterConfig,
    OUTPUT_SIZE,
};
use crate::MaskerError;

/// The checkpoint component name, and the prefix of its tensor names.
pub const COMPONENT: &str = "masker";

/// The score under which the masker drops a candidate that is not its best: the test-time
/// detection threshold of detectron2's Mask R-CNN configurations
/// (`MODEL.ROI_HEADS.SCORE_THRESH_TEST`, 0.05). With a region classifier that has an aim, the
/// candidates other than the aimed-at instance score far below it, so the choice rule's
/// nearest-centroid step is left the instances the masker believes in.
pub const DEFAULT_THRESHOLD: f32 = 0.05;

/// One training frame: the RGB frame and its per-cell class labels. Frames are kept as bytes
/// (as many bytes as a 150x150 input takes in floats) and turned into the network's input one
/// batch at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct SegSample {
    /// The 300x300 RGB frame.
    pub frame: RgbFrame,
    /// `cell_boundaries` of its instance frame; needed only by a segmenter with boundaries
    /// (empty otherwise).
    pub boundaries: Vec<bool>,
    /// `cell_labels` of its instance frame.
    pub labels: Vec<u32>,
}

impl SegSample {
    /// The training sample of a rendered view: its RGB frame, the per-cell classes of its
    /// ground-truth instances and, when `boundaries`, which cells border another instance of
    /// their class.
    pub fn new(frame: RgbFrame, truth: &InstanceFrame, boundaries: bool) -> SegSample {
        SegSample {
            frame,
            labels: cell_labels(truth),
            boundaries: if boundaries {
                cell_boundaries(truth)
            } else {
                Vec::new()
            },
        }
    }
}

/// How to train the segmenter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaskerTrainConfig {
    /// Passes over the samples.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate (the last epoch runs at a tenth of it).
    pub lr: f64,
    /// Seeds the weights and the sample order.
    pub seed: u64,
    /// Classes are weighted by the inverse square root of their share of the training cells,
    /// capped at this (0 weights every cell alike). Background fills most cells, small objects
    /// few, and it is the small objects an interaction most often needs.
    #[serde(default)]
    pub class_weight_cap: f32,
}

impl Default for MaskerTrainConfig {
    fn default() -> MaskerTrainConfig {
        MaskerTrainConfig {
            epochs: 4,
            batch: 16,
            lr: 2e-3,
            seed: 1,
            class_weight_cap: 10.0,
        }
    }
}

/// What one epoch did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaskerEpoch {
    /// Epoch index from 0.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Share of cells whose arg-max class is right, over the epoch.
    pub cell_accuracy: f64,
    /// Share of object (non-background) cells whose arg-max class is right.
    pub object_cell_accuracy: f64,
}

/// A trained segmenter with its configuration, and optionally the region classifier that
/// scores its proposals (without one, a proposal scores its mean probability of the class).
/// A clone shares the weights (candle's tensors are reference-counted), so each worker of a
/// parallel evaluation can hold its own masker cheaply.
#[derive(Clone)]
pub struct LearnedMasker {
    model: Segmenter,
    config: SegmenterConfig,
    varmap: VarMap,
    regions: Option<RegionHead>,
    threshold: f32,
    aim_power: f32,
}

impl std::fmt::Debug for LearnedMasker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedMasker")
            .field("config", &self.config)
            .field("regions", &self.regions.is_some())
            .field("threshold", &self.threshold)
            .field("aim_power", &self.aim_power)
            .finish_non_exhaustive()
    }
}

impl LearnedMasker {
    /// A fresh, untrained segmenter whose weights are seeded by `seed`.
    pub fn untrained(config: SegmenterConfig, seed: u64) -> Result<LearnedMasker, MaskerError> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, seed, &Device::Cpu);
        let model = Segmenter::new(config, vb.pp(COMPONENT)).map_err(tensor)?;
        Ok(LearnedMasker {
            model,
            config,
            varmap,
            regions: None,
            threshold: DEFAULT_THRESHOLD,
            aim_power: AIM_POWER,
        })
    }

    /// Trains on `samples`, calling `progress(epoch, step, steps, loss)` after every step, and
    /// returns each epoch's figures. Fails on a non-finite loss, naming the epoch and step.
    pub fn train(
        &mut self,
        samples: &[SegSample],
        train: MaskerTrainConfig,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<Vec<MaskerEpoch>, MaskerError> {
        let epoch_loop = self.epoch_loop(samples, train)?;
        let mut adam = epoch_loop.adam(&self.varmap)?;
        let mut steps = self.steps(samples, train);
        epoch_loop.run(&mut steps, &mut adam, Vec::new(), progress, |_, _| Ok(()))
    }

    /// Trains as [`LearnedMasker::train`] does, leaving `dir` a complete checkpoint after every
    /// epoch (weights, config, optimizer state, the manifest with `training_data` and the
    /// epoch's figures, and `train_state.json` last). With `resume` and a finished epoch in `dir`, it
    /// loads them and goes on after the last finished epoch, giving the weights an uninterrupted
    /// run gives; a run of another configuration or on other samples is refused, naming what
    /// differs. Returns every epoch's figures (resumed ones included) and how many were resumed.
    pub fn train_into(
        &mut self,
        dir: &Path,
        samples: &[SegSample],
        train: MaskerTrainConfig,
        resume: bool,
        training_data: &BTreeMap<String, serde_json::Value>,
        progress: impl FnMut(usize, usize, usize, f64),
    ) -> Result<(Vec<MaskerEpoch>, usize), MaskerError> {
        let epoch_loop = self.epoch_loop(samples, train)?;
        let mut adam = epoch_loop.adam(&self.varmap)?;
        let saver = EpochSaver {
            dir,
            component: COMPONENT,
            config: &self.config,
            train,
            samples: samples.len(),
            training_data,
        };
        let done = saver.start(resume, &self.varmap, &mut adam)?;
        let resumed = done.len();
        let mut steps = self.steps(samples, train);
        let epochs = epoch_loop.run(&mut steps, &mut adam, done, progress, |adam, epochs| {
            let metrics = epochs
                .last()
                .copied()
                .map_or_else(BTreeMap::new, epoch_metrics);
            Ok(saver.save(&self.varmap, adam, epochs, metrics)?)
        })?;
        Ok((epochs, resumed))
    }

    /// The epoch loop over `samples` under `train`, after checking that a segmenter with
    /// boundaries has every sample's boundary targets.
    fn epoch_loop(
        &self,
        samples: &[SegSample],
        train: MaskerTrainConfig,
    ) -> Result<EpochLoop, MaskerError> {
        let cells = OUTPUT_SIZE * OUTPUT_SIZE;
        if self.config.boundaries {
            if let Some(i) = samples.iter().position(|s| s.boundaries.len() != cells) {
                return Err(MaskerError::Training(format!(
                    "component {COMPONENT}: sample {i} has {} boundary targets, a segmenter with boundaries needs {cells}",
                    samples[i].boundaries.len()
                )));
            }
        }
        Ok(EpochLoop {
            samples: samples.len(),
            epochs: train.epochs,
            batch: train.batch,
            lr: train.lr,
            seed: train.seed,
            order_stream: 17,
        })
    }

    /// The segmenter's side of the epoch loop over `samples`, with the class weights `train`
    /// asks for.
    fn steps<'a>(&'a self, samples: &'a [SegSample], train: MaskerTrainConfig) -> MaskerSteps<'a> {
        let weights = (train.class_weight_cap > 0.0).then(|| {
            balanced_weights(
                samples.iter().flat_map(|s| s.labels.iter().copied()),
                train.class_weight_cap,
            )
        });
        MaskerSteps {
            model: &self.model,
            samples,
            weights,
            side: self.config.input_side(),
        }
    }

    /// Writes `<dir>/{model.safetensors, config.json, manifest.json}` (the manifest last).
    pub fn save(
        &self,
        dir: &Path,
        training_data: BTreeMap<String, serde_json::Value>,
        metrics: BTreeMap<String, f64>,
    ) -> Result<(), MaskerError> {
        let manifest = Manifest::new(COMPONENT, String::new(), training_data, metrics);
        save_checkpoint(dir, &self.varmap, &self.config, &manifest).map_err(to_checkpoint)
    }

    /// Loads a checkpoint written by [`LearnedMasker::save`], checking its manifest and every
    /// tensor's name and shape.
    pub fn load(dir: &Path) -> Result<LearnedMasker, MaskerError> {
        let checkpoint = open_checkpoint::<SegmenterConfig>(dir, COMPONENT, None)?;
        let config = checkpoint.config;
        let (model, varmap) = checkpoint.load(|c, vb| Segmenter::new(*c, vb.pp(COMPONENT)))?;
        Ok(LearnedMasker {
            model,
            config,
            varmap,
            regions: None,
            threshold: DEFAULT_THRESHOLD,
            aim_power: AIM_POWER,
        })
    }

    /// The segmenter's layer sizes and options.
    pub fn config(&self) -> SegmenterConfig {
        self.config
    }

    /// Scores proposals with `head` from now on (`None`: by the mean class probability).
    pub fn set_regions(&mut self, head: Option<RegionHead>) {
        self.regions = head;
    }

    /// Leaves out candidates scoring under `threshold` from now on, but for the best-scored one
    /// ([`DEFAULT_THRESHOLD`] until set; 0 keeps every labelled proposal). Applies to
    /// region-classifier scores; the mean-probability scoring keeps every labelled proposal.
    pub fn set_threshold(&mut self, threshold: f32) {
        self.threshold = threshold;
    }

    /// Raises the region classifier's aims to `power` from now on ([`AIM_POWER`] until set; 1
    /// takes them as trained, 0 ignores them).
    pub fn set_aim_power(&mut self, power: f32) {
        self.aim_power = power;
    }

    /// Whether a region classifier scores the proposals.
    pub fn has_regions(&self) -> bool {
        self.regions.is_some()
    }

    /// The candidate instances of `class` in a frame, highest score first: the segmenter's
    /// region proposals labelled `class` and the best-scored one
    /// ([`ranked_candidates`](crate::segmenter::ranked_candidates)), scored by the region
    /// classifier's probability of `class` when there is one (times its aim, as
    /// [`query_aims`] tempers it and leaves out proposals that do not compete for the class),
    /// else by the region's mean probability of it
    /// ([`instances_of`](crate::segmenter::instances_of)).
    pub fn candidates(
        &self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        Ok(self.candidates_and_regions(frame, class)?.0)
    }

    /// [`LearnedMasker::candidates`], and every region proposal of the frame whatever its
    /// class, as full-resolution masks (for measuring how often the segmenter outlines a target
    /// that the scoring then misses).
    pub fn candidates_and_proposals(
        &self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<(Vec<ScoredMask>, Vec<Mask>), MaskerError> {
        let (candidates, regions) = self.candidates_and_regions(frame, class)?;
        let masks = regions.iter().map(|r| region_mask(r, frame.size)).collect();
        Ok((candidates, masks))
    }

    /// The candidates, and the proposals (output cells) they were chosen from.
    fn candidates_and_regions(
        &self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<(Vec<ScoredMask>, Vec<Vec<usize>>), MaskerError> {
        let (probs, regions) = self.proposals(frame)?;
        let candidates = self.score_regions(frame, &probs, &regions, class)?;
        Ok((candidates, regions))
    }

    /// The candidates of `class` among given regions (output-cell indices) instead of the
    /// segmenter's own proposals, scored as [`LearnedMasker::candidates`] scores those: what the
    /// scoring reaches when the outlines are right (a diagnostic: give it the true instances).
    pub fn candidates_of_regions(
        &self,
        frame: &RgbFrame,
        class: ObjectClass,
        regions: &[Vec<usize>],
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        let cells = OUTPUT_SIZE * OUTPUT_SIZE;
        for (region, cells_of) in regions.iter().enumerate() {
            if let Some(&cell) = cells_of.iter().find(|&&i| i >= cells) {
                return Err(MaskerError::RegionCell {
                    region,
                    cell,
                    cells,
                });
            }
        }
        let probs = self.cell_probabilities(frame)?;
        self.score_regions(frame, &probs, regions, class)
    }

    fn score_regions(
        &self,
        frame: &RgbFrame,
        probs: &[f32],
        regions: &[Vec<usize>],
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        let Some(head) = &self.regions else {
            return Ok(mean_scored(probs, regions, class, frame.size));
        };
        let features = all_region_features(probs, frame, regions);
        let (class_probs, aim) = head.predict(&features, regions.len())?;
        let aim = aim.map(|a| query_aims(&features, &class_probs, &a, class, self.aim_power));
        Ok(ranked_candidates(
            regions,
            &class_probs,
            aim.as_deref(),
            self.threshold,
            class,
            frame.size,
        ))
    }

    /// The highest probability of `class` among the frame's region proposals (the region
    /// classifier's when there is one, else the region's mean probability), without the aim
    /// that weighs which instance to act on; `None` without proposals. The evidence that the
    /// class shows, for the MANIPULATE gate: a candidate's score, times its aim, is near 0
    /// whether or not the object shows (docs/results/agent.md).
    pub fn presence_in(
        &self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<Option<f32>, MaskerError> {
        let (probs, regions) = self.proposals(frame)?;
        let class_probs = match &self.regions {
            Some(head) => {
                let features = all_region_features(&probs, frame, &regions);
                head.predict(&features, regions.len())?.0
            }
            None => regions
                .iter()
                .flat_map(|r| region_means(&probs, r))
                .collect(),
        };
        Ok(class_probs
            .chunks(N_OBJECT_CLASSES)
            .take(regions.len())
            .map(|row| row[class.index()])
            .reduce(f32::max))
    }

    /// Per-cell class probabilities of a 300x300 frame (classes x 75 x 75).
    pub fn cell_probabilities(&self, frame: &RgbFrame) -> Result<Vec<f32>, MaskerError> {
        Ok(self.cell_outputs(frame)?.0)
    }

    /// The per-cell class probabilities of a 300x300 frame and its region proposals (cut along
    /// the predicted boundaries, with [`SegmenterConfig::boundaries`]).
    pub fn proposals(&self, frame: &RgbFrame) -> Result<(Vec<f32>, Vec<Vec<usize>>), MaskerError> {
        let (probs, boundary) = self.cell_outputs(frame)?;
        let regions = proposals(&probs, boundary.as_deref());
        Ok((probs, regions))
    }

    /// Per-cell class probabilities, and boundary probabilities with boundaries.
    fn cell_outputs(&self, frame: &RgbFrame) -> Result<(Vec<f32>, Option<Vec<f32>>), MaskerError> {
        check_size(frame)?;
        let side = self.config.input_side();
        let pixels = input_pixels(frame, side);
        let x = input_batch(&[&pixels], side, &Device::Cpu).map_err(tensor)?;
        let (logits, boundary) = self.model.forward(&x).map_err(tensor)?;
        let probs = probabilities(&logits).map_err(tensor)?;
        let boundary = boundary
            .map(|b| boundary_probabilities(&b))
            .transpose()
            .map_err(tensor)?;
        Ok((probs, boundary))
    }
}

impl ObjectMasker for LearnedMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        self.candidates(&observation.rgb, class)
    }

    fn instances_and_regions(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<(Vec<ScoredMask>, Vec<Mask>), MaskerError> {
        self.candidates_and_proposals(&observation.rgb, class)
    }

    fn presence(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Option<f32>, MaskerError> {
        self.presence_in(&observation.rgb, class)
    }
}

/// The learned masker scoring the true instances of the view in place of its segmenter's
/// proposals (each output cell going to the instance at its centre, as the training labels
/// read them): the hit rate the scoring and the choice rule reach when the outlines are right,
/// which separates outlining errors from naming and choosing ones. With `class_only`, only the
/// instances of the queried class are offered, so the outlines and the naming are right and
/// what remains is the choice among the instances. It reads the observation's ground-truth
/// instances, as the oracle does.
#[derive(Debug, Clone)]
pub struct TrueProposals {
    /// The masker whose scoring is measured.
    pub masker: LearnedMasker,
    /// Offer only the instances of the queried class.
    pub class_only: bool,
}

impl ObjectMasker for TrueProposals {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        Ok(self.instances_and_regions(observation, class)?.0)
    }

    fn instances_and_regions(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<(Vec<ScoredMask>, Vec<Mask>), MaskerError> {
        let truth = observation
            .instances
            .as_ref()
            .ok_or(MaskerError::NoInstances)?;
        let regions = if self.class_only {
            instance_regions(truth, |id| truth.class_of(id) == Some(class))
        } else {
            instance_regions(truth, |_| true)
        };
        let candidates = self
            .masker
            .candidates_of_regions(&observation.rgb, class, &regions)?;
        let masks = regions.iter().map(|r| region_mask(r, FRAME_SIZE)).collect();
        Ok((candidates, masks))
    }
}

impl MaskerEpoch {
    /// Epochs as a table.
    pub fn table(epochs: &[MaskerEpoch]) -> hacr_types::Table {
        let mut table =
            hacr_types::Table::new(&["epoch", "loss", "cells right", "object cells right"]);
        for e in epochs {
            let accuracy = [e.cell_accuracy, e.object_cell_accuracy].map(hacr_types::percent);
            table.row(
                [
                    vec![e.epoch.to_string(), format!("{:.4}", e.loss)],
                    accuracy.to_vec(),
                ]
                .concat(),
            );
        }
        table
    }
}

/// The figures of an epoch as manifest metrics.
pub fn epoch_metrics(epoch: MaskerEpoch) -> BTreeMap<String, f64> {
    BTreeMap::from([
        ("loss".to_string(), epoch.loss),
        ("cell_accuracy".to_string(), epoch.cell_accuracy),
        (
            "object_cell_accuracy".to_string(),
            epoch.object_cell_accuracy,
        ),
    ])
}

fn check_size(frame: &RgbFrame) -> Result<(), MaskerError> {
    if frame.size == FRAME_SIZE {
        Ok(())
    } else {
        Err(MaskerError::FrameSize {
            expected: FRAME_SIZE,
            got: frame.size,
        })
    }
}

/// The region classifier's input: each region's features, one after the other.
fn all_region_features(probs: &[f32], frame: &RgbFrame, regions: &[Vec<usize>]) -> Vec<f32> {
    regions
        .iter()
        .flat_map(|r| region_features(probs, frame, r))
        .collect()
}

fn tensor(e: candle_core::Error) -> MaskerError {
    MaskerError::Tensor(e)
}

/// The segmenter's side of the shared epoch loop: each batch's frames, their cross-entropy (and
/// boundary loss) and the cells they get right.
struct MaskerSteps<'a> {
    model: &'a Segmenter,
    samples: &'a [SegSample],
    /// The class weights of the loss (`None`: every cell alike).
    weights: Option<Vec<f32>>,
    /// The side of the network's input.
    side: usize,
}

/// The cells an epoch scored and got right, all of them and the object cells alone.
#[derive(Default)]
struct CellTally {
    right: usize,
    cells: usize,
    object_right: usize,
    object_cells: usize,
}

impl TrainSteps for MaskerSteps<'_> {
    type Error = MaskerError;
    type Running = CellTally;
    type Epoch = MaskerEpoch;

    fn start_epoch(&mut self, _epoch: usize) -> CellTally {
        CellTally::default()
    }

    fn loss(
        &mut self,
        _at: StepAt,
        batch: &[usize],
        tally: &mut CellTally,
    ) -> Result<Tensor, MaskerError> {
        let samples = self.samples;
        let pixels = batch
            .iter()
            .map(|&i| {
                check_size(&samples[i].frame)?;
                Ok(input_pixels(&samples[i].frame, self.side))
            })
            .collect::<Result<Vec<Vec<f32>>, MaskerError>>()?;
        let pixels: Vec<&[f32]> = pixels.iter().map(Vec::as_slice).collect();
        let labels: Vec<u32> = batch
            .iter()
            .flat_map(|&i| samples[i].labels.iter().copied())
            .collect();
        let x = input_batch(&pixels, self.side, &Device::Cpu)?;
        let y = Tensor::new(labels.as_slice(), &Device::Cpu)?;
        let (logits, boundary) = self.model.forward(&x)?;
        let mut l = loss(&logits, &y, self.weights.as_deref())?;
        if let Some(boundary) = &boundary {
            let targets: Vec<bool> = batch
                .iter()
                .flat_map(|&i| samples[i].boundaries.iter().copied())
                .collect();
            l = (l + boundary_loss(boundary, &targets, &labels)?)?;
        }
        for (p, t) in predictions(&logits)?.iter().zip(&labels) {
            tally.cells += 1;
            tally.right += usize::from(p == t);
            if *t != 0 {
                tally.object_cells += 1;
                tally.object_right += usize::from(p == t);
            }
        }
        Ok(l)
    }

    fn non_finite(&self, at: StepAt, loss: f64) -> MaskerError {
        MaskerError::NonFiniteLoss {
            component: COMPONENT,
            epoch: at.epoch,
            step: at.step,
            loss,
        }
    }

    fn finish_epoch(&mut self, tally: CellTally, end: EpochEnd) -> MaskerEpoch {
        MaskerEpoch {
            epoch: end.epoch,
            loss: end.mean_loss,
            cell_accuracy: tally.right as f64 / tally.cells.max(1) as f64,
            object_cell_accuracy: tally.object_right as f64 / tally.object_cells.max(1) as f64,
        }
    }
}

fn to_checkpoint(e: NnError) -> MaskerError {
    MaskerError::Checkpoint(e)
}
