//! A small fully convolutional segmenter for rendered frames: each output cell gets one of the
//! vocabulary's classes (background included); the connected regions of one arg-max class are
//! the region proposals, and a queried class scores each proposal by its mean probability.
//!
//! The 300x300 frame is averaged down to 150x150; two stride-2 convolutions bring it to 38x38,
//! two dilated convolutions (dilation 2 and 4) widen the context, and a decoder at 75x75 joins
//! the upsampled context with the first layer's features before a 1x1 head over the classes.
//! One output cell covers 4x4 frame pixels. Sizes were chosen so a training step of 16 frames
//! stays well under a second on 2 cores.

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;

use hacr_nn::conv::{cell_cross_entropy, upsample2, Conv};
use serde::{Deserialize, Serialize};

use hacr_types::{Mask, ObjectClass, RgbFrame, ScoredMask, FRAME_SIZE, N_OBJECT_CLASSES};

/// Side of the network's input, pixels.
pub const INPUT_SIZE: usize = 150;
/// Side of the network's output grid; each cell covers `FRAME_SIZE / OUTPUT_SIZE` pixels.
pub const OUTPUT_SIZE: usize = 75;

/// Channel widths of the segmenter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmenterConfig {
    /// Channels of the first (75x75) layer.
    pub stem: usize,
    /// Channels of the 38x38 context layers.
    pub context: usize,
    /// Channels of the 75x75 decoder.
    pub decoder: usize,
}

impl Default for SegmenterConfig {
    fn default() -> SegmenterConfig {
        SegmenterConfig {
            stem: 32,
            context: 64,
            decoder: 48,
        }
    }
}

/// The segmenter's layers; tensor names follow the fields (`stem.weight`, `down.weight`, ...).
#[derive(Debug, Clone)]
pub struct Segmenter {
    stem: Conv,
    down: Conv,
    context1: Conv,
    context2: Conv,
    decoder: Conv,
    head: Conv,
}

impl Segmenter {
    /// Builds the layers from `vb` (fresh or loaded weights).
    pub fn new(config: SegmenterConfig, vb: VarBuilder) -> Result<Segmenter> {
        let SegmenterConfig {
            stem,
            context,
            decoder,
        } = config;
        Ok(Segmenter {
            stem: Conv::new(&vb, "stem", (3, stem, 3), 2, 1, true)?,
            down: Conv::new(&vb, "down", (stem, context, 3), 2, 1, true)?,
            context1: Conv::new(&vb, "context1", (context, context, 3), 1, 2, true)?,
            context2: Conv::new(&vb, "context2", (context, context, 3), 1, 4, true)?,
            decoder: Conv::new(&vb, "decoder", (context + stem, decoder, 1), 1, 1, true)?,
            head: Conv::new(&vb, "head", (decoder, N_OBJECT_CLASSES, 1), 1, 1, false)?,
        })
    }

    /// Class logits (B, classes, 75, 75) for input frames (B, 3, 150, 150) scaled to [0, 1].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let s = self.stem.forward(x)?;
        let c = self.down.forward(&s)?;
        let c = self.context1.forward(&c)?;
        let c = self.context2.forward(&c)?;
        // Twice the context grid, cropped to the stem's 75x75.
        let up = upsample2(&c, s.dim(2)?, s.dim(3)?)?;
        let d = self.decoder.forward(&Tensor::cat(&[&up, &s], 1)?)?;
        self.head.forward(&d)
    }
}

/// A 300x300 frame as the network's input: 2x2 averages, channels first, scaled to [0, 1].
pub fn input_pixels(frame: &RgbFrame) -> Vec<f32> {
    let (n, step) = (INPUT_SIZE, frame.size / INPUT_SIZE);
    let mut out = vec![0f32; 3 * n * n];
    let scale = 1.0 / (255.0 * (step * step) as f32);
    for r in 0..n {
        for c in 0..n {
            let mut sum = [0u32; 3];
            for dr in 0..step {
                for dc in 0..step {
                    let p = frame.pixels[(r * step + dr) * frame.size + c * step + dc];
                    for k in 0..3 {
                        sum[k] += u32::from(p[k]);
                    }
                }
            }
            for k in 0..3 {
                out[k * n * n + r * n + c] = sum[k] as f32 * scale;
            }
        }
    }
    out
}

/// The training target of a 300x300 instance frame: each output cell's class, read at the
/// centre of its 4x4 block (`class_of(instance)` maps an instance id to its class index).
pub fn cell_labels(instance: &[u32], size: usize, class_of: impl Fn(u32) -> u32) -> Vec<u32> {
    let step = size / OUTPUT_SIZE;
    let mut out = vec![0u32; OUTPUT_SIZE * OUTPUT_SIZE];
    for r in 0..OUTPUT_SIZE {
        for c in 0..OUTPUT_SIZE {
            let id = instance[(r * step + step / 2) * size + c * step + step / 2];
            out[r * OUTPUT_SIZE + c] = class_of(id);
        }
    }
    out
}

/// Stacks frames' input pixels into a (B, 3, 150, 150) tensor.
pub fn input_batch(pixels: &[&[f32]], device: &Device) -> Result<Tensor> {
    let flat: Vec<f32> = pixels.iter().flat_map(|p| p.iter().copied()).collect();
    Tensor::from_vec(flat, (pixels.len(), 3, INPUT_SIZE, INPUT_SIZE), device)
}

/// Per-cell probabilities (classes x 75 x 75, row-major) of one frame's logits (1, classes,
/// 75, 75).
pub fn probabilities(logits: &Tensor) -> Result<Vec<f32>> {
    candle_nn::ops::softmax(&logits.squeeze(0)?, 0)?
        .to_dtype(DType::F32)?
        .flatten_all()?
        .to_vec1()
}

/// The 4-connected regions of the set cells of a `side` x `side` grid (row-major), each as its
/// cell indices, in the order of their first cell.
pub fn connected_regions(set: &[bool], side: usize) -> Vec<Vec<usize>> {
    let labels: Vec<usize> = set.iter().map(|&s| usize::from(s)).collect();
    labelled_regions(&labels, side)
}

/// The 4-connected regions of cells sharing one nonzero label on a `side` x `side` grid
/// (row-major), each as its cell indices, in the order of their first cell. Label 0 is left out.
pub fn labelled_regions(labels: &[usize], side: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; labels.len()];
    let mut regions = Vec::new();
    for start in 0..labels.len() {
        let label = labels[start];
        if seen[start] || label == 0 {
            continue;
        }
        let mut region = Vec::new();
        let mut stack = vec![start];
        seen[start] = true;
        while let Some(i) = stack.pop() {
            region.push(i);
            let (r, c) = (i / side, i % side);
            let neighbours = [
                (r > 0).then(|| i - side),
                (r + 1 < side).then(|| i + side),
                (c > 0).then(|| i - 1),
                (c + 1 < side).then(|| i + 1),
            ];
            for j in neighbours.into_iter().flatten() {
                if !seen[j] && labels[j] == label {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        regions.push(region);
    }
    regions
}

/// The region proposals of one frame's per-cell probabilities (classes x 75 x 75): the
/// 4-connected regions of cells that share one arg-max class other than background.
pub fn proposals(probs: &[f32]) -> Vec<Vec<usize>> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let best: Vec<usize> = (0..cells)
        .map(|i| {
            (0..N_OBJECT_CLASSES)
                .max_by(|&a, &b| probs[a * cells + i].total_cmp(&probs[b * cells + i]))
                .unwrap_or(0)
        })
        .collect();
    labelled_regions(&best, OUTPUT_SIZE)
}

/// The mean probability of each class over a region of cells, in per-cell probabilities
/// (classes x 75 x 75).
pub fn region_means(probs: &[f32], region: &[usize]) -> Vec<f32> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let n = region.len().max(1) as f32;
    (0..N_OBJECT_CLASSES)
        .map(|k| region.iter().map(|&i| probs[k * cells + i]).sum::<f32>() / n)
        .collect()
}

/// The candidate instances of `class` in one frame's per-cell probabilities, highest score
/// first: the region proposals, scored by their mean probability of `class`, kept as
/// [`ranked_candidates`] says.
///
/// The best-scored proposal is kept even when another class wins it: the segmenter outlines
/// objects more reliably than it names them, and a target it half mistakes for a look-alike
/// class still scores above regions that show something else. On 800 interactions of 400 train
/// trajectories that hit 66.4% where the regions the class wins alone hit 57.6%.
pub fn instances_of(probs: &[f32], class: ObjectClass, size: usize) -> Vec<ScoredMask> {
    mean_scored(probs, &proposals(probs), class, size)
}

/// [`instances_of`] among the given proposals `regions` of `probs`.
pub(crate) fn mean_scored(
    probs: &[f32],
    regions: &[Vec<usize>],
    class: ObjectClass,
    size: usize,
) -> Vec<ScoredMask> {
    let means: Vec<f32> = regions
        .iter()
        .flat_map(|r| region_means(probs, r))
        .collect();
    ranked_candidates(regions, &means, None, 0.0, class, size)
}

/// The most candidates a query returns. Torchvision's Mask R-CNN keeps at most 100 detections
/// per image (`box_detections_per_img`); a trained segmenter makes about as many proposals, an
/// untrained one thousands, and each candidate carries a full-frame mask.
pub const MAX_CANDIDATES: usize = 100;

/// Candidates of `class` from proposals and their class probabilities (one row of
/// `N_OBJECT_CLASSES` per proposal): the proposals whose most probable class is `class`, as a
/// detector labels its detections, and the one that scores `class` highest whatever its label;
/// scored by their probability of `class` (times their `aim`, one per proposal, when given),
/// highest first (ties in proposal order), at most [`MAX_CANDIDATES`], each with its mask over
/// `size` x `size` pixels. Labelled proposals scoring under `threshold` are left out, as a
/// detector drops its weak detections; the best-scored proposal always stays.
///
/// Keeping only labelled proposals besides the best matters to the instance choice rule's
/// nearest-centroid step, which ignores scores: among every proposal it would take any
/// fragment near the previous mask.
pub fn ranked_candidates(
    regions: &[Vec<usize>],
    class_probs: &[f32],
    aim: Option<&[f32]>,
    threshold: f32,
    class: ObjectClass,
    size: usize,
) -> Vec<ScoredMask> {
    let k = class.index();
    let rows = regions.len().min(class_probs.len() / N_OBJECT_CLASSES);
    let row = |j: usize| &class_probs[j * N_OBJECT_CLASSES..(j + 1) * N_OBJECT_CLASSES];
    let score = |j: usize| row(j)[k] * aim.map_or(1.0, |a| a[j]);
    let mut order: Vec<usize> = (0..rows).collect();
    order.sort_by(|&a, &b| score(b).total_cmp(&score(a)));
    let labelled = |j: usize| row(j).iter().all(|&p| p <= row(j)[k]);
    let mut kept: Vec<usize> = order
        .iter()
        .enumerate()
        .filter(|&(rank, &j)| rank == 0 || (labelled(j) && score(j) >= threshold))
        .map(|(_, &j)| j)
        .collect();
    kept.truncate(MAX_CANDIDATES);
    kept.into_iter()
        .map(|j| ScoredMask {
            class,
            mask: region_mask(&regions[j], size),
            score: score(j),
        })
        .collect()
}

/// The `size` x `size` pixel mask of a region of output cells.
pub fn region_mask(region: &[usize], size: usize) -> Mask {
    let mut mask = Mask::empty(size);
    for &i in region {
        let (r, c) = (i / OUTPUT_SIZE, i % OUTPUT_SIZE);
        let (r0, r1) = (r * size / OUTPUT_SIZE, (r + 1) * size / OUTPUT_SIZE);
        let (c0, c1) = (c * size / OUTPUT_SIZE, (c + 1) * size / OUTPUT_SIZE);
        for rr in r0..r1 {
            for cc in c0..c1 {
                mask.set(rr, cc, true);
            }
        }
    }
    mask
}

/// Cross-entropy of logits (B, classes, 75, 75) against per-cell labels (B * 75 * 75), with
/// optional class weights (a weighted mean).
pub fn loss(logits: &Tensor, labels: &Tensor, weights: Option<&[f32]>) -> Result<Tensor> {
    cell_cross_entropy(logits, labels, weights)
}

/// Class weights that balance the classes of `labels`: the inverse square root of each class's
/// share of the cells, scaled to a mean of 1 over the cells and capped at `cap` (classes never
/// seen get the cap).
pub fn balanced_weights(labels: impl Iterator<Item = u32>, cap: f32) -> Vec<f32> {
    let mut count = vec![0u64; N_OBJECT_CLASSES];
    for l in labels {
        count[l as usize] += 1;
    }
    let total: u64 = count.iter().sum();
    let raw: Vec<f64> = count
        .iter()
        .map(|&c| {
            if c == 0 {
                0.0
            } else {
                (total as f64 / c as f64).sqrt()
            }
        })
        .collect();
    let mean = count
        .iter()
        .zip(&raw)
        .map(|(&c, &w)| c as f64 * w)
        .sum::<f64>()
        / total.max(1) as f64;
    raw.iter()
        .map(|&w| {
            if w == 0.0 {
                cap
            } else {
                ((w / mean) as f32).min(cap)
            }
        })
        .collect()
}

/// Arg-max class of each cell of logits (B, classes, 75, 75), flattened.
pub fn predictions(logits: &Tensor) -> Result<Vec<u32>> {
    logits.argmax(1)?.flatten_all()?.to_vec1()
}

// The frame divides evenly into input pixels and output cells.
const _: () =
    assert!(FRAME_SIZE.is_multiple_of(INPUT_SIZE) && FRAME_SIZE.is_multiple_of(OUTPUT_SIZE));
