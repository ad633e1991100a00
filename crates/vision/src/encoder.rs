//! The compact encoder for rendered frames and its auxiliary pre-training target.
//!
//! The paper's backbone is ImageNet ResNet-18 (512x7x7 from 224x224). Without pretrained
//! weights, hacr learns a much smaller encoder from rendered frames: the 300x300 frame is
//! brought to 100x100 (by default one ray per input pixel, so a view can be rendered at 100x100
//! directly; the first encoders averaged each 3x3 block), four stride-2 3x3 convolutions (3 -> 24 -> 48 -> 64 -> 64) bring it
//! to 7x7, and one 3x3 context convolution gives the 64x7x7 feature map, the same 7x7 grid the
//! paper's VL-Ground filters read. 64 channels rather than 512 keep a forward pass near 15 M
//! multiply-adds per frame, so the five views of every expert step of ALFRED's train split can
//! be encoded on 2 cores in well under two hours, and a cache of them in f16 stays near 10 GB
//! (512 channels would be 80 GB).
//!
//! Pre-training target: which object classes occupy each cell of the 7x7 grid (a class occupies
//! a cell when it covers at least 1/32 of the cell's pixels in the instance frame), predicted by
//! a 1x1 head over the features with a per-(cell, class) logistic loss. The head is discarded
//! after pre-training; the encoder is frozen.

use candle_core::{Device, Result, Tensor};
use candle_nn::VarBuilder;
use hacr_nn::conv::{Conv, ConvScratch, FrozenConv};
use hacr_types::{RgbFrame, N_OBJECT_CLASSES};
use serde::{Deserialize, Serialize};

use crate::{ChannelShuffle, VisionError};

/// Side of the encoder's input, pixels.
pub const ENCODER_INPUT: usize = 100;
/// Side of the feature grid.
pub const GRID: usize = 7;
/// Cells of the feature grid.
pub const CELLS: usize = GRID * GRID;
/// A class occupies a cell when it covers at least this share of the cell's pixels.
pub const OCCUPANCY_SHARE: f64 = 1.0 / 32.0;

/// How a frame larger than the encoder's input is brought to its 100x100.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// Each input pixel is the mean of its block of the frame (the first encoders' input: a
    /// 300x300 frame must be rendered whole).
    Box,
    /// Each input pixel is the frame's pixel at the centre of its block: the ray through the
    /// input pixel's centre, so a view rendered at 100x100 gives the same input as the 300x300
    /// frame of the same view, at a ninth of the rendering.
    Point,
}

impl Sampling {
    /// What a configuration written before the field existed used.
    fn legacy() -> Sampling {
        Sampling::Box
    }
}

/// Channel widths of the compact encoder, and how it samples its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EncoderConfig {
    /// Output channels of the four stride-2 convolutions (100 -> 50 -> 25 -> 13 -> 7).
    pub widths: [usize; 4],
    /// Channels of the feature map (the 7x7 context convolution's output).
    pub channels: usize,
    /// How larger frames are brought to the input size; a configuration without the field
    /// reads as [`Sampling::Box`], the rule its checkpoint was trained with.
    #[serde(default = "Sampling::legacy")]
    pub sampling: Sampling,
}

impl Default for EncoderConfig {
    fn default() -> EncoderConfig {
        EncoderConfig {
            widths: [24, 48, 64, 64],
            channels: 64,
            sampling: Sampling::Point,
        }
    }
}

impl EncoderConfig {
    /// The side at which a view should be rendered for this encoder: its input size when it
    /// samples points (a larger render would give the same input), else the camera's 300.
    pub fn view_side(&self) -> usize {
        match self.sampling {
            Sampling::Point => ENCODER_INPUT,
            Sampling::Box => hacr_types::FRAME_SIZE,
        }
    }
}

/// The encoder's layers and its auxiliary head; tensor names follow the fields (`conv1.weight`,
/// ..., `context.weight`, `aux.weight`).
#[derive(Debug, Clone)]
pub struct CompactEncoder {
    convs: [Conv; 4],
    context: Conv,
    aux: Conv,
    config: EncoderConfig,
}

impl CompactEncoder {
    /// Builds the layers from `vb` (fresh or loaded weights).
    pub fn new(config: EncoderConfig, vb: VarBuilder) -> Result<CompactEncoder> {
        let w = config.widths;
        let conv =
            |name: &str, cin: usize, cout: usize| Conv::new(&vb, name, (cin, cout, 3), 2, 1, true);
        Ok(CompactEncoder {
            convs: [
                conv("conv1", 3, w[0])?,
                conv("conv2", w[0], w[1])?,
                conv("conv3", w[1], w[2])?,
                conv("conv4", w[2], w[3])?,
            ],
            context: Conv::new(&vb, "context", (w[3], config.channels, 3), 1, 1, true)?,
            aux: Conv::new(
                &vb,
                "aux",
                (config.channels, N_OBJECT_CLASSES, 1),
                1,
                1,
                false,
            )?,
            config,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> EncoderConfig {
        self.config
    }

    /// Feature maps (B, channels, 7, 7) of input frames (B, 3, 100, 100) scaled to [0, 1].
    pub fn features(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for conv in &self.convs {
            h = conv.forward(&h)?;
        }
        self.context.forward(&h)
    }

    /// The layers' current weights as plain numbers, for encoding frame by frame.
    pub fn freeze(&self) -> Result<FrozenEncoder> {
        let mut layers = Vec::with_capacity(5);
        for conv in &self.convs {
            layers.push(conv.freeze()?);
        }
        layers.push(self.context.freeze()?);
        Ok(FrozenEncoder { layers })
    }

    /// Occupancy logits (B, classes, 7, 7) of feature maps.
    pub fn aux_logits(&self, features: &Tensor) -> Result<Tensor> {
        self.aux.forward(features)
    }
}

/// The encoder's layers as plain numbers ([`CompactEncoder::freeze`]): [`CompactEncoder::features`]
/// of one frame at a time, bit for bit, without a graph. Each thread keeps its own buffers, so
/// encoding a frame allocates only its output.
#[derive(Debug, Clone)]
pub struct FrozenEncoder {
    layers: Vec<FrozenConv>,
}

/// One thread's activations and columns.
#[derive(Default)]
struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    conv: ConvScratch,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

impl FrozenEncoder {
    /// Channels of the feature map.
    pub fn channels(&self) -> usize {
        self.layers.last().map_or(0, FrozenConv::out_channels)
    }

    /// The (channels, 7, 7) features, flattened, of one frame's [`encoder_pixels`].
    pub fn features(&self, pixels: &[u8]) -> Vec<f32> {
        let n = ENCODER_INPUT;
        SCRATCH.with(|scratch| {
            let scratch = &mut *scratch.borrow_mut();
            let Scratch { a, b, conv } = scratch;
            a.clear();
            a.extend(pixels.iter().map(|&v| f32::from(v) / 255.0));
            let mut shape = (3, n, n);
            for layer in &self.layers {
                shape = layer.forward_frame(a, shape, b, conv);
                std::mem::swap(a, b);
            }
            a[..shape.0 * shape.1 * shape.2].to_vec()
        })
    }
}

/// The encoder's input for one frame: brought to 100x100 by `sampling`, channels first (R, G,
/// B after `shuffle`), one byte per value. Frames smaller than 100x100 are refused.
pub fn encoder_pixels(
    frame: &RgbFrame,
    shuffle: ChannelShuffle,
    sampling: Sampling,
) -> std::result::Result<Vec<u8>, VisionError> {
    let s = frame.size;
    if s < ENCODER_INPUT || frame.pixels.len() != s * s {
        return Err(VisionError::FrameSize {
            min: ENCODER_INPUT,
            got: s,
        });
    }
    let n = ENCODER_INPUT;
    let mut out = vec![0u8; 3 * n * n];
    let mut put = |r: usize, c: usize, pixel: [u8; 3]| {
        let pixel = shuffle.pixel(pixel);
        for k in 0..3 {
            out[k * n * n + r * n + c] = pixel[k];
        }
    };
    for r in 0..n {
        let (r0, r1) = (r * s / n, (r + 1) * s / n);
        for c in 0..n {
            let (c0, c1) = (c * s / n, (c + 1) * s / n);
            match sampling {
                // The pixel whose centre is the block's centre: (2r + 1) s / 2n, rounded down.
                Sampling::Point => put(
                    r,
                    c,
                    frame.pixels[(2 * r + 1) * s / (2 * n) * s + (2 * c + 1) * s / (2 * n)],
                ),
                Sampling::Box => {
                    let mut sum = [0u32; 3];
                    for rr in r0..r1 {
                        for p in &frame.pixels[rr * s + c0..rr * s + c1] {
                            for k in 0..3 {
                                sum[k] += u32::from(p[k]);
                            }
                        }
                    }
                    let count = ((r1 - r0) * (c1 - c0)) as u32;
                    put(r, c, sum.map(|v| ((v + count / 2) / count) as u8));
                }
            }
        }
    }
    Ok(out)
}

/// A batch (B, 3, 100, 100) of [`encoder_pixels`], scaled to [0, 1].
pub fn pixels_batch(frames: &[&[u8]], device: &Device) -> Result<Tensor> {
    let n = ENCODER_INPUT;
    let data: Vec<f32> = frames
        .iter()
        .flat_map(|f| f.iter().map(|&v| f32::from(v) / 255.0))
        .collect();
    Tensor::from_vec(data, (frames.len(), 3, n, n), device)
}

/// The occupied (class, cell) pairs of a frame whose pixels have the object classes `classes`
/// (row-major, `size` x `size`, 0 for no object), as sorted indices `class * 49 + cell`.
/// Background (class 0) never occupies a cell.
pub fn occupancy(classes: &[u32], size: usize) -> Vec<u16> {
    let mut counts = std::collections::BTreeMap::<(u32, usize), usize>::new();
    for r in 0..size {
        let gr = r * GRID / size;
        for c in 0..size {
            let class = classes[r * size + c];
            if class != 0 {
                *counts
                    .entry((class, gr * GRID + c * GRID / size))
                    .or_default() += 1;
            }
        }
    }
    let mut out: Vec<u16> = counts
        .into_iter()
        .filter(|&((_, cell), count)| {
            let (gr, gc) = (cell / GRID, cell % GRID);
            let rows = (gr + 1) * size / GRID - gr * size / GRID;
            let cols = (gc + 1) * size / GRID - gc * size / GRID;
            count as f64 >= OCCUPANCY_SHARE * (rows * cols) as f64
        })
        .map(|((class, cell), _)| (class as usize * CELLS + cell) as u16)
        .collect();
    out.sort_unstable();
    out
}

/// Dense (B, classes, 7, 7) targets of occupancy lists.
pub fn occupancy_batch(lists: &[&[u16]], device: &Device) -> Result<Tensor> {
    let per = N_OBJECT_CLASSES * CELLS;
    let mut data = vec![0f32; lists.len() * per];
    for (b, list) in lists.iter().enumerate() {
        for &i in *list {
            data[b * per + usize::from(i)] = 1.0;
        }
    }
    Tensor::from_vec(data, (lists.len(), N_OBJECT_CLASSES, GRID, GRID), device)
}

/// Mean logistic loss of logits against 0/1 targets, positives weighted by `positive_weight`:
/// `w y softplus(-x) + (1 - y) softplus(x)`, with `softplus(x) = max(x, 0) + log(1 + exp(-|x|))`
/// and `softplus(-x) = softplus(x) - x`.
pub fn logistic_loss(logits: &Tensor, targets: &Tensor, positive_weight: f64) -> Result<Tensor> {
    let softplus = (logits.relu()? + (logits.abs()?.neg()?.exp()? + 1.0)?.log()?)?;
    let coefficient = ((targets * (positive_weight - 1.0))? + 1.0)?;
    ((softplus * coefficient)? - ((logits * targets)? * positive_weight)?)?.mean_all()
}
