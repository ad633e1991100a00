//! Visual features for hacr's policies.
//!
//! - [`VisualEncoder`] over [`CompactEncoder`]: the default encoder for rendered frames, 64x7x7
//!   features from a 300x300 frame (see [`encoder`] for the sizes and why), pre-trained on the
//!   per-cell class occupancy of rendered frames ([`occupancy`]) and frozen.
//! - [`ChannelShuffle`]: the paper's RGB channel-order augmentation, one permutation per
//!   trajectory.
//! - [`CacheWriter`], [`FeatureCache`]: the resumable f16 safetensors cache of expert
//!   trajectories' panoramas, views in hacr-types' one `View` order.
//! - [`ResNet18Trunk`]: torchvision's ResNet-18 up to layer4 (512x7x7 from 224x224) for real
//!   ALFRED frames, loaded from a user-supplied safetensors file, with [`imagenet_input`].
//! - [`Backbone`]: either encoder behind one `encode`.
//! - [`PresenceProbe`] and [`probe_report`]: a linear probe on frozen features ("is a class in
//!   view?") and its held-out figures (accuracy, balanced accuracy, [`auc`]).
//!
//! This crate knows nothing of language or the simulator: frames and instance classes come in
//! as plain pixels.
//!
//! ```
//! use hacr_types::RgbFrame;
//! use hacr_vision::{ChannelShuffle, EncoderConfig, VisualEncoder};
//!
//! let encoder = VisualEncoder::untrained(EncoderConfig::default(), 1)?;
//! let frame = RgbFrame { size: 300, pixels: vec![[90, 120, 200]; 300 * 300] };
//! let features = encoder.encode(&[&frame], ChannelShuffle::IDENTITY)?;
//! assert_eq!(features.dims(), &[1, 64, 7, 7]);
//! # Ok::<(), hacr_vision::VisionError>(())
//! ```

mod augment;
mod backbone;
mod cache;
pub mod encoder;
mod error;
mod pretrain;
mod probe;
pub mod resnet;

pub use augment::{ChannelShuffle, CHANNEL_ORDERS};
pub use backbone::Backbone;
pub use cache::{
    entry_name, CacheConfig, CacheDtype, CacheWriter, FeatureCache, IndexEntry, CACHE_CONFIG_FILE,
    INDEX_FILE,
};
pub use encoder::{
    encoder_pixels, occupancy, CompactEncoder, EncoderConfig, FrozenEncoder, Sampling, CELLS,
    ENCODER_INPUT, GRID,
};
pub use error::VisionError;
pub use pretrain::{AuxReport, AuxSample, PretrainConfig, PretrainEpoch, VisualEncoder, COMPONENT};
pub use probe::{
    auc, aux_table, flatten_features, probe_report, probe_table, threshold_figures, PresenceProbe,
    ProbeConfig, ProbeFrame, ProbeReport,
};
pub use resnet::{imagenet_input, ResNet18Trunk};
