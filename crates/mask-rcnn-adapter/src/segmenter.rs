//! A small fully convolutional segmenter for rendered frames: each output cell gets one of the
//! vocabulary's classes (background included); the connected regions of one arg-max class are
//! the region proposals, and a queried class scores each proposal by its mean probability.
//!
//! The 300x300 frame is brought to 150x150, either by a stride-2 convolution over the full
//! frame ([`SegmenterConfig::full_stem`], the default: the renderer's per-class textures have a
//! period of a few pixels, which 2x2 averaging blurs) or by averaging 2x2 blocks (the first
//! checkpoints); two stride-2 convolutions bring it to 38x38,
//! two dilated convolutions (dilation 2 and 4) widen the context, and a decoder at 75x75 joins
//! the upsampled context with the first layer's features before a 1x1 head over the classes.
//! One output cell covers 4x4 frame pixels. Sizes were chosen so a training step of 16 frames
//! stays well under a second on 2 cores.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;

use hacr_nn::conv::{cell_cross_entropy, upsample2, Conv};
use serde::{Deserialize, Serialize};

use hacr_types::{
    InstanceFrame, Mask, ObjectClass, RgbFrame, ScoredMask, FRAME_SIZE, NO_INSTANCE,
    N_OBJECT_CLASSES,
};

use hacr_nn::log_sigmoid;

/// Side of the averaged-down input of a segmenter without a full-resolution layer, pixels.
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
    /// Channels of a stride-2 layer over the full 300x300 frame in front of the stem; 0 averages
    /// the frame down to 150x150 instead (absent from a checkpoint's config, it reads as 0, which
    /// is how the checkpoints written before it was added were built).
    #[serde(default)]
    pub full_stem: usize,
    /// Also predict, per output cell, whether it borders another instance of its class (one more
    /// 1x1 output), and cut the proposals along those cells, so that instances of one class side
    /// by side (a row of cabinet doors, stacked drawers, slices) come apart instead of making one
    /// connected region (absent from a checkpoint's config: no).
    #[serde(default)]
    pub boundaries: bool,
}

impl SegmenterConfig {
    /// Side of the network's input, pixels: the full frame with a full-resolution layer, else
    /// [`INPUT_SIZE`].
    pub fn input_side(&self) -> usize {
        if self.full_stem > 0 {
            FRAME_SIZE
        } else {
            INPUT_SIZE
        }
    }
}

impl Default for SegmenterConfig {
    fn default() -> SegmenterConfig {
        SegmenterConfig {
            stem: 32,
            context: 64,
            decoder: 48,
            full_stem: 16,
            boundaries: false,
        }
    }
}

/// The segmenter's layers; tensor names follow the fields (`stem.weight`, `down.weight`, ...).
#[derive(Debug, Clone)]
pub struct Segmenter {
    full: Option<Conv>,
    stem: Conv,
    down: Conv,
    context1: Conv,
    context2: Conv,
    decoder: Conv,
    head: Conv,
    boundary: Option<Conv>,
}

impl Segmenter {
    /// Builds the layers from `vb` (fresh or loaded weights).
    pub fn new(config: SegmenterConfig, vb: VarBuilder) -> Result<Segmenter> {
        let SegmenterConfig {
            stem,
            context,
            decoder,
            full_stem,
            boundaries,
        } = config;
        let full = (full_stem > 0)
            .then(|| Conv::new(&vb, "full", (3, full_stem, 3), 2, 1, true))
            .transpose()?;
        let stem_in = if full_stem > 0 { full_stem } else { 3 };
        Ok(Segmenter {
            full,
            stem: Conv::new(&vb, "stem", (stem_in, stem, 3), 2, 1, true)?,
            down: Conv::new(&vb, "down", (stem, context, 3), 2, 1, true)?,
            context1: Conv::new(&vb, "context1", (context, context, 3), 1, 2, true)?,
            context2: Conv::new(&vb, "context2", (context, context, 3), 1, 4, true)?,
            decoder: Conv::new(&vb, "decoder", (context + stem, decoder, 1), 1, 1, true)?,
            head: Conv::new(&vb, "head", (decoder, N_OBJECT_CLASSES, 1), 1, 1, false)?,
            boundary: boundaries
                .then(|| Conv::new(&vb, "boundary", (decoder, 1, 1), 1, 1, false))
                .transpose()?,
        })
    }

    /// Class logits (B, classes, 75, 75) for input frames (B, 3, side, side) scaled to [0, 1],
    /// where the side is the configuration's [`SegmenterConfig::input_side`], and with
    /// [`SegmenterConfig::boundaries`] the boundary logits (B, 1, 75, 75).
    pub fn forward(&self, x: &Tensor) -> Result<(Tensor, Option<Tensor>)> {
        let s = match &self.full {
            Some(full) => self.stem.forward(&full.forward(x)?)?,
            None => self.stem.forward(x)?,
        };
        let c = self.down.forward(&s)?;
        let c = self.context1.forward(&c)?;
        let c = self.context2.forward(&c)?;
        // Twice the context grid, cropped to the stem's 75x75.
        let up = upsample2(&c, s.dim(2)?, s.dim(3)?)?;
        let d = self.decoder.forward(&Tensor::cat(&[&up, &s], 1)?)?;
        let boundary = self.boundary.as_ref().map(|b| b.forward(&d)).transpose()?;
        Ok((self.head.forward(&d)?, boundary))
    }
}

/// A 300x300 frame as the network's input of side `side` (a divisor of the frame's): averages of
/// blocks of pixels, channels first, scaled to [0, 1].
pub fn input_pixels(frame: &RgbFrame, side: usize) -> Vec<f32> {
    let (n, step) = (side, frame.size / side);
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

/// The training target of a 300x300 instance frame: each output cell's class index, read at the
/// centre of its 4x4 block.
pub fn cell_labels(truth: &InstanceFrame) -> Vec<u32> {
    cell_instances(&truth.ids, truth.size)
        .into_iter()
        .map(|id| truth.class_of(id).map_or(0, |c| c.index() as u32))
        .collect()
}

/// The instance id of each output cell of a 300x300 instance frame, read at the centre of its
/// block of pixels (row-major).
pub fn cell_instances(instance: &[u32], size: usize) -> Vec<u32> {
    let step = size / OUTPUT_SIZE;
    (0..OUTPUT_SIZE * OUTPUT_SIZE)
        .map(|i| {
            let (r, c) = (i / OUTPUT_SIZE, i % OUTPUT_SIZE);
            instance[(r * step + step / 2) * size + c * step + step / 2]
        })
        .collect()
}

/// The boundary targets of a 300x300 instance frame: whether each output cell's instance (read
/// at the centre of its block, as [`cell_labels`] reads classes) differs from that of a
/// 4-neighbour cell of the same class other than background. Both sides of a border between two
/// instances of a class are marked.
pub fn cell_boundaries(truth: &InstanceFrame) -> Vec<bool> {
    let ids = cell_instances(&truth.ids, truth.size);
    let classes: Vec<u32> = ids
        .iter()
        .map(|&id| truth.class_of(id).map_or(0, |c| c.index() as u32))
        .collect();
    (0..ids.len())
        .map(|i| {
            classes[i] != 0
                && neighbours(i, OUTPUT_SIZE).any(|j| classes[j] == classes[i] && ids[j] != ids[i])
        })
        .collect()
}

/// The true instances of an instance frame as region proposals: the output cells of each
/// instance `keep` accepts, a cell going to the instance at the centre of its block (as
/// [`cell_labels`] reads classes), in the order of the instance ids. Given to the masker in place
/// of the segmenter's regions, they separate its outlining errors from its naming and choosing.
pub fn instance_regions(truth: &InstanceFrame, keep: impl Fn(u32) -> bool) -> Vec<Vec<usize>> {
    let mut regions: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, id) in cell_instances(&truth.ids, truth.size)
        .into_iter()
        .enumerate()
    {
        if id != NO_INSTANCE && keep(id) {
            regions.entry(id).or_default().push(i);
        }
    }
    regions.into_values().collect()
}

/// The 4-neighbours of cell `i` of a `side` x `side` grid.
fn neighbours(i: usize, side: usize) -> impl Iterator<Item = usize> {
    let (r, c) = (i / side, i % side);
    [
        (r > 0).then(|| i - side),
        (r + 1 < side).then(|| i + side),
        (c > 0).then(|| i - 1),
        (c + 1 < side).then(|| i + 1),
    ]
    .into_iter()
    .flatten()
}

/// Stacks frames' input pixels of side `side` into a (B, 3, side, side) tensor.
pub fn input_batch(pixels: &[&[f32]], side: usize, device: &Device) -> Result<Tensor> {
    let flat: Vec<f32> = pixels.iter().flat_map(|p| p.iter().copied()).collect();
    Tensor::from_vec(flat, (pixels.len(), 3, side, side), device)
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
            for j in neighbours(i, side) {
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
///
/// With per-cell `boundary` probabilities (75 x 75), the cells above one half are cut out
/// first, so the regions of the other cells split where instances meet; then each cut cell
/// joins a region of its class that it touches (the regions grow one ring of cells at a time,
/// a cell touched by several joining the first region in proposal order), and the cut cells no
/// region reaches make regions of their own.
pub fn proposals(probs: &[f32], boundary: Option<&[f32]>) -> Vec<Vec<usize>> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let best: Vec<usize> = (0..cells)
        .map(|i| {
            (0..N_OBJECT_CLASSES)
                .max_by(|&a, &b| probs[a * cells + i].total_cmp(&probs[b * cells + i]))
                .unwrap_or(0)
        })
        .collect();
    let Some(boundary) = boundary else {
        return labelled_regions(&best, OUTPUT_SIZE);
    };
    let cut: Vec<bool> = (0..cells).map(|i| boundary[i] > 0.5).collect();
    let inner: Vec<usize> = (0..cells)
        .map(|i| if cut[i] { 0 } else { best[i] })
        .collect();
    let mut regions = labelled_regions(&inner, OUTPUT_SIZE);
    let mut owner = vec![usize::MAX; cells];
    for (j, region) in regions.iter().enumerate() {
        for &i in region {
            owner[i] = j;
        }
    }
    let mut ring: Vec<(usize, usize)> = regions
        .iter()
        .enumerate()
        .flat_map(|(j, r)| r.iter().map(move |&i| (j, i)))
        .collect();
    while !ring.is_empty() {
        let mut next = Vec::new();
        for (j, i) in ring {
            for n in neighbours(i, OUTPUT_SIZE) {
                if cut[n] && owner[n] == usize::MAX && best[n] == best[i] && best[n] != 0 {
                    owner[n] = j;
                    regions[j].push(n);
                    next.push((j, n));
                }
            }
        }
        ring = next;
    }
    let left: Vec<usize> = (0..cells)
        .map(|i| {
            if owner[i] == usize::MAX && cut[i] {
                best[i]
            } else {
                0
            }
        })
        .collect();
    regions.extend(labelled_regions(&left, OUTPUT_SIZE));
    regions
}

/// Per-cell boundary probabilities (75 x 75, row-major) of one frame's boundary logits (1, 1,
/// 75, 75).
pub fn boundary_probabilities(logits: &Tensor) -> Result<Vec<f32>> {
    candle_nn::ops::sigmoid(logits)?.flatten_all()?.to_vec1()
}

/// How much more a boundary cell weighs in [`boundary_loss`] than another object cell. Borders
/// between instances of a class are a few cells in a hundred of an object; unweighted, the loss
/// is met by predicting none. A cut too many costs little, as a partial cut leaves the region
/// connected around it.
pub const BOUNDARY_POSITIVE_WEIGHT: f32 = 5.0;

/// Weighted mean binary cross-entropy, (1 - y) a - ln(sigmoid(a)), of boundary logits
/// (B, 1, 75, 75) against per-cell targets (B * 75 * 75), over the cells whose class `labels`
/// (B * 75 * 75) is not background, boundary cells weighing [`BOUNDARY_POSITIVE_WEIGHT`].
pub fn boundary_loss(logits: &Tensor, targets: &[bool], labels: &[u32]) -> Result<Tensor> {
    let a = logits.flatten_all()?;
    let device = logits.device();
    let not: Vec<f32> = targets.iter().map(|&t| f32::from(u8::from(!t))).collect();
    let w: Vec<f32> = targets
        .iter()
        .zip(labels)
        .map(|(&t, &l)| match (l, t) {
            (0, _) => 0.0,
            (_, true) => BOUNDARY_POSITIVE_WEIGHT,
            (_, false) => 1.0,
        })
        .collect();
    let total: f32 = w.iter().sum();
    let not = Tensor::from_vec(not, targets.len(), device)?;
    let w = Tensor::from_vec(w, targets.len(), device)?;
    (((&a * &not)? - log_sigmoid(&a)?)? * w)?
        .sum_all()?
        .affine(1.0 / f64::from(total.max(1.0)), 0.0)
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
    mean_scored(probs, &proposals(probs, None), class, size)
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
    let labelled = |j: usize| labelled_with(row(j), k);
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

/// Whether a proposal whose class probabilities are `row` is labelled with class index `k`: no
/// class is more probable (a tie labels it with every class tied).
pub fn labelled_with(row: &[f32], k: usize) -> bool {
    row.iter().all(|&p| p <= row[k])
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
