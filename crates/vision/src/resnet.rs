//! The ResNet-18 convolutional trunk and the ImageNet preprocessing that feeds it.
//!
//! The trunk is torchvision's `resnet18` without its average pool and classifier, so it maps a
//! (B, 3, 224, 224) image batch to a (B, 512, 7, 7) feature map. Its tensors carry torchvision's
//! names (`conv1.weight`, `layer2.0.downsample.1.running_var`, ...), so a safetensors file
//! converted from torchvision's state dict loads as it is. BatchNorm always runs in eval mode.

use std::path::Path;

use candle_core::{DType, Device, Module, ModuleT, Tensor, D};
use candle_nn::{batch_norm, conv2d_no_bias, BatchNorm, Conv2d, Conv2dConfig, VarBuilder};

use hacr_types::RgbFrame;

use crate::VisionError;

/// The epsilon torchvision's BatchNorm layers use.
const BN_EPS: f64 = 1e-5;

/// The side of the square image the trunk is meant to see.
const INPUT_SIZE: usize = 224;

/// The per-channel ImageNet mean of RGB values scaled to [0, 1].
const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];

/// The per-channel ImageNet standard deviation of RGB values scaled to [0, 1].
const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The input and output channels of layer1 to layer4; each layer but the first halves the
/// spatial size in its first block.
const LAYERS: [(usize, usize); 4] = [(64, 64), (64, 128), (128, 256), (256, 512)];

/// The number of BasicBlocks in each layer of ResNet-18.
const BLOCKS_PER_LAYER: usize = 2;

/// Builds a convolution without bias, as every convolution in ResNet is.
fn conv(
    c_in: usize,
    c_out: usize,
    kernel: usize,
    stride: usize,
    padding: usize,
    vb: VarBuilder,
) -> candle_core::Result<Conv2d> {
    let config = Conv2dConfig {
        stride,
        padding,
        ..Default::default()
    };
    conv2d_no_bias(c_in, c_out, kernel, config, vb)
}

/// A ResNet BasicBlock: two 3x3 convolutions with a residual connection.
#[derive(Debug)]
struct BasicBlock {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
    /// The 1x1 convolution and BatchNorm that reshape the residual when the block changes the
    /// channel count or the stride.
    downsample: Option<(Conv2d, BatchNorm)>,
}

impl BasicBlock {
    /// Builds a block whose first convolution has the given stride.
    fn new(c_in: usize, c_out: usize, stride: usize, vb: VarBuilder) -> candle_core::Result<Self> {
        let downsample = if stride != 1 || c_in != c_out {
            let vb = vb.pp("downsample");
            Some((
                conv(c_in, c_out, 1, stride, 0, vb.pp("0"))?,
                batch_norm(c_out, BN_EPS, vb.pp("1"))?,
            ))
        } else {
            None
        };
        Ok(Self {
            conv1: conv(c_in, c_out, 3, stride, 1, vb.pp("conv1"))?,
            bn1: batch_norm(c_out, BN_EPS, vb.pp("bn1"))?,
            conv2: conv(c_out, c_out, 3, 1, 1, vb.pp("conv2"))?,
            bn2: batch_norm(c_out, BN_EPS, vb.pp("bn2"))?,
            downsample,
        })
    }

    /// Runs the block on a (B, C, H, W) tensor.
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let y = self.conv1.forward(x)?;
        let y = self.bn1.forward_t(&y, false)?.relu()?;
        let y = self.conv2.forward(&y)?;
        let y = self.bn2.forward_t(&y, false)?;
        let residual = match &self.downsample {
            Some((conv, bn)) => bn.forward_t(&conv.forward(x)?, false)?,
            None => x.clone(),
        };
        (y + residual)?.relu()
    }
}

/// The convolutional part of torchvision's ResNet-18, from `conv1` to the end of `layer4`.
#[derive(Debug)]
pub struct ResNet18Trunk {
    conv1: Conv2d,
    bn1: BatchNorm,
    /// The blocks of layer1 to layer4, in order.
    blocks: Vec<BasicBlock>,
}

impl ResNet18Trunk {
    /// Builds the trunk from a `VarBuilder` that uses torchvision's tensor names.
    ///
    /// Tensors the trunk does not use, such as `fc.weight`, are ignored.
    pub fn new(vb: VarBuilder) -> candle_core::Result<Self> {
        let mut blocks = Vec::with_capacity(LAYERS.len() * BLOCKS_PER_LAYER);
        for (layer, &(c_in, c_out)) in LAYERS.iter().enumerate() {
            let vb = vb.pp(format!("layer{}", layer + 1));
            for index in 0..BLOCKS_PER_LAYER {
                let (block_in, stride) = match (index, layer) {
                    (0, 0) => (c_in, 1),
                    (0, _) => (c_in, 2),
                    _ => (c_out, 1),
                };
                blocks.push(BasicBlock::new(block_in, c_out, stride, vb.pp(index))?);
            }
        }
        Ok(Self {
            conv1: conv(3, 64, 7, 2, 3, vb.pp("conv1"))?,
            bn1: batch_norm(64, BN_EPS, vb.pp("bn1"))?,
            blocks,
        })
    }

    /// Loads the trunk onto the CPU in f32 from a safetensors file with torchvision's names.
    ///
    /// Every tensor listed by [`expected_tensors`] must be present with its shape; the error
    /// names the file and the first tensor that is missing or has the wrong shape. Extra
    /// tensors, such as the classifier's `fc.weight` and `fc.bias`, are ignored.
    pub fn load(path: &Path) -> Result<Self, VisionError> {
        let weights_error = |message: String| VisionError::Weights {
            path: path.to_path_buf(),
            message,
        };
        let tensors = candle_core::safetensors::load(path, &Device::Cpu)
            .map_err(|err| weights_error(format!("cannot read safetensors file: {err}")))?;
        for (name, shape) in expected_tensors() {
            match tensors.get(&name) {
                None => {
                    return Err(weights_error(format!(
                        "tensor {name} is missing (expected shape {shape:?})"
                    )))
                }
                Some(tensor) if tensor.dims() != shape.as_slice() => {
                    return Err(weights_error(format!(
                        "tensor {name} has shape {:?}, expected {shape:?}",
                        tensor.dims()
                    )))
                }
                Some(_) => {}
            }
        }
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &Device::Cpu);
        Ok(Self::new(vb)?)
    }

    /// Runs the trunk on a (B, 3, H, W) image batch and returns the (B, 512, H/32, W/32)
    /// feature map, which is (B, 512, 7, 7) for 224x224 images.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let x = self.conv1.forward(x)?;
        let x = self.bn1.forward_t(&x, false)?.relu()?;
        // Torchvision's max pool pads with negative infinity. Repeating the edge value instead
        // gives the same maximum, because every window that reaches the padding also covers
        // the edge pixel it copies.
        let mut x = x
            .pad_with_same(D::Minus1, 1, 1)?
            .pad_with_same(D::Minus2, 1, 1)?
            .max_pool2d_with_stride(3, 2)?;
        for block in &self.blocks {
            x = block.forward(&x)?;
        }
        Ok(x)
    }
}

/// Lists every tensor the trunk reads, with its shape, in torchvision's naming.
///
/// The list covers `conv1`, `bn1` and `layer1` to `layer4`; it leaves out `fc` and the
/// BatchNorm `num_batches_tracked` counters, which the trunk does not use.
pub fn expected_tensors() -> Vec<(String, Vec<usize>)> {
    fn push_bn(out: &mut Vec<(String, Vec<usize>)>, prefix: &str, channels: usize) {
        for field in ["weight", "bias", "running_mean", "running_var"] {
            out.push((format!("{prefix}.{field}"), vec![channels]));
        }
    }
    let mut out = vec![("conv1.weight".to_string(), vec![64, 3, 7, 7])];
    push_bn(&mut out, "bn1", 64);
    for (layer, &(c_in, c_out)) in LAYERS.iter().enumerate() {
        for index in 0..BLOCKS_PER_LAYER {
            let prefix = format!("layer{}.{index}", layer + 1);
            let block_in = if index == 0 { c_in } else { c_out };
            out.push((
                format!("{prefix}.conv1.weight"),
                vec![c_out, block_in, 3, 3],
            ));
            push_bn(&mut out, &format!("{prefix}.bn1"), c_out);
            out.push((format!("{prefix}.conv2.weight"), vec![c_out, c_out, 3, 3]));
            push_bn(&mut out, &format!("{prefix}.bn2"), c_out);
            if index == 0 && layer > 0 {
                out.push((
                    format!("{prefix}.downsample.0.weight"),
                    vec![c_out, c_in, 1, 1],
                ));
                push_bn(&mut out, &format!("{prefix}.downsample.1"), c_out);
            }
        }
    }
    out
}

/// One output coordinate's bilinear interpolation: the two source indices and the weight of
/// the second one.
#[derive(Debug, Clone, Copy)]
struct Tap {
    lo: usize,
    hi: usize,
    frac: f32,
}

/// Computes the bilinear taps that resize an axis of `src_len` pixels to `dst_len` pixels.
///
/// The mapping follows PyTorch's `interpolate(mode="bilinear", align_corners=False)`: output
/// pixel centres are mapped onto the input, and coordinates before the first input centre are
/// clamped to it.
fn bilinear_taps(src_len: usize, dst_len: usize) -> Vec<Tap> {
    let scale = src_len as f32 / dst_len as f32;
    (0..dst_len)
        .map(|dst| {
            let src = ((dst as f32 + 0.5) * scale - 0.5).max(0.0);
            let lo = (src.floor() as usize).min(src_len - 1);
            let hi = (lo + 1).min(src_len - 1);
            Tap {
                lo,
                hi,
                frac: src - lo as f32,
            }
        })
        .collect()
}

/// Turns RGB frames into a normalised (B, 3, 224, 224) f32 batch for [`ResNet18Trunk`].
///
/// Each frame is resized to 224x224 with bilinear interpolation (align-corners false), scaled
/// to [0, 1] and normalised with the ImageNet mean and standard deviation. Frames of any size
/// are accepted; a frame whose pixel count is not `size * size`, or whose size is zero, is an
/// error.
pub fn imagenet_input(frames: &[&RgbFrame], device: &Device) -> candle_core::Result<Tensor> {
    let plane = INPUT_SIZE * INPUT_SIZE;
    let mut data = vec![0f32; frames.len() * 3 * plane];
    for (frame_index, frame) in frames.iter().enumerate() {
        let size = frame.size;
        if size == 0 || frame.pixels.len() != size * size {
            candle_core::bail!(
                "frame {frame_index} has {} pixels, expected size {size} squared and non-zero",
                frame.pixels.len()
            );
        }
        let taps = bilinear_taps(size, INPUT_SIZE);
        let out = &mut data[frame_index * 3 * plane..(frame_index + 1) * 3 * plane];
        for (y, ty) in taps.iter().enumerate() {
            let row_lo = &frame.pixels[ty.lo * size..(ty.lo + 1) * size];
            let row_hi = &frame.pixels[ty.hi * size..(ty.hi + 1) * size];
            for (x, tx) in taps.iter().enumerate() {
                for channel in 0..3 {
                    let at = |row: &[[u8; 3]], i: usize| f32::from(row[i][channel]);
                    let top = at(row_lo, tx.lo) * (1.0 - tx.frac) + at(row_lo, tx.hi) * tx.frac;
                    let bottom = at(row_hi, tx.lo) * (1.0 - tx.frac) + at(row_hi, tx.hi) * tx.frac;
                    let value = (top * (1.0 - ty.frac) + bottom * ty.frac) / 255.0;
                    out[channel * plane + y * INPUT_SIZE + x] =
                        (value - IMAGENET_MEAN[channel]) / IMAGENET_STD[channel];
                }
            }
        }
    }
    Tensor::from_vec(data, (frames.len(), 3, INPUT_SIZE, INPUT_SIZE), device)
}
