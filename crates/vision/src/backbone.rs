//! One interface over the two encoders: frames in, (B, C, 7, 7) feature maps out.

use std::path::Path;

use candle_core::{Device, Tensor};
use hacr_types::RgbFrame;

use crate::{imagenet_input, ChannelShuffle, ResNet18Trunk, VisionError, VisualEncoder};

/// The encoder a feature cache is built with.
// One backbone is shared by a whole run (behind an `Arc`), never kept in bulk: the size of its
// largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Backbone {
    /// The compact encoder pre-trained on rendered frames (64x7x7).
    Compact(VisualEncoder),
    /// ResNet-18 with user-supplied weights (512x7x7 from 224x224 ImageNet-normalised input).
    ResNet18(ResNet18Trunk),
    /// No vision: zeros of `channels x 7 x 7` whatever the frame (the paper's no-vision
    /// ablation, Table 4), so a network trained and run on it learns from language alone.
    Blank {
        /// Channels of the (all-zero) feature map.
        channels: usize,
    },
}

impl Backbone {
    /// ResNet-18 from a safetensors file with torchvision's names.
    pub fn resnet18(path: &Path) -> Result<Backbone, VisionError> {
        Ok(Backbone::ResNet18(ResNet18Trunk::load(path)?))
    }

    /// Channels of the feature map.
    pub fn channels(&self) -> usize {
        match self {
            Backbone::Compact(e) => e.config().channels,
            Backbone::ResNet18(_) => 512,
            Backbone::Blank { channels } => *channels,
        }
    }

    /// The side at which a view should be rendered for this backbone (the compact encoder's
    /// [`EncoderConfig::view_side`](crate::EncoderConfig::view_side); the camera's 300 for
    /// ResNet-18, which resizes it; the encoder's input size for the blank one).
    pub fn view_side(&self) -> usize {
        match self {
            Backbone::Compact(e) => e.config().view_side(),
            Backbone::ResNet18(_) => hacr_types::FRAME_SIZE,
            Backbone::Blank { .. } => crate::encoder::ENCODER_INPUT,
        }
    }

    /// Feature maps (B, channels, 7, 7) of frames with their channels reordered by `shuffle`.
    pub fn encode(
        &self,
        frames: &[&RgbFrame],
        shuffle: ChannelShuffle,
    ) -> Result<Tensor, VisionError> {
        match self {
            Backbone::Compact(e) => e.encode(frames, shuffle),
            Backbone::ResNet18(trunk) => {
                let shuffled: Vec<RgbFrame>;
                let frames: Vec<&RgbFrame> = if shuffle.is_identity() {
                    frames.to_vec()
                } else {
                    shuffled = frames.iter().map(|f| shuffle.frame(f)).collect();
                    shuffled.iter().collect()
                };
                let x = imagenet_input(&frames, &Device::Cpu)?;
                Ok(trunk.forward(&x)?.detach())
            }
            Backbone::Blank { channels } => Ok(Tensor::zeros(
                (frames.len(), *channels, 7, 7),
                candle_core::DType::F32,
                &Device::Cpu,
            )?),
        }
    }
}
