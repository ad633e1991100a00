//! Training plumbing shared by hacr's learned levels, which must not know each other (the
//! language and vision crates both train, and neither may depend on the other):
//!
//! - [`Adam`] with state that saves and restores exactly, so runs resume bit for bit.
//! - [`seeded_var_builder`]: candle's `VarBuilder` over a `VarMap` whose initial values come
//!   from hacr's seeded generator (candle's CPU generator cannot be seeded).
//! - [`checkpoint`]: `<run>/<component>/{model.safetensors, config.json, manifest.json}`,
//!   written atomically and checked tensor by tensor on load, with `vocab.json` beside them for
//!   a model that reads words (checked against the manifest on load and on resume).
//! - [`conv`]: an im2col convolution, nearest upsampling and a per-cell cross-entropy as candle
//!   custom ops with their own backward passes (candle's conv2d backward is several times
//!   slower on the CPU).
//! - [`EpochSchedule`]: each epoch's learning rate and seeded sample order; [`EpochLoop`]: the
//!   epoch loop of every resumable trainer (batches, Adam steps, progress, a save after every
//!   epoch), the model's side given by [`TrainSteps`].
//! - [`log_sigmoid`]: `log(sigmoid(a))` without overflow, for logistic losses.
//! - [`decoder`]: what the language-conditioned decoders share: seeded dropout, attention
//!   queried by a decoder state, VL-Ground.
//!
//! And the numeric pieces hand-written kernels are made of (the fused BiLSTM of hacr-language
//! is one): [`sgemm`], packed single-precision matrix products (an AVX-512 kernel, the `gemm`
//! crate elsewhere); [`act`], vectorisable `exp`, sigmoid and tanh with
//! [`avx512_dispatch!`], which compiles a loop a second time for AVX-512; [`pool`], scratch
//! buffers reused across calls; and [`storage`], `f32` slices of candle's CPU storage.

pub mod act;
mod adam;
pub mod checkpoint;
pub mod conv;
pub mod curves;
pub mod decoder;
mod epoch_loop;
mod error;
mod ops;
pub mod pool;
mod schedule;
mod seeded;
pub mod sgemm;
pub mod storage;

pub use adam::{adam_for, Adam, AdamConfig};
pub use epoch_loop::{EpochEnd, EpochLoop, StepAt, TrainSteps};
pub use error::NnError;
pub use ops::log_sigmoid;
pub use schedule::EpochSchedule;
pub use seeded::{detached_var_builder, seeded_var_builder};
