//! Language for hacr: ALFRED's tokenizer, a train-only vocabulary, and the instruction encoder
//! (embedding, BiLSTM, self-attention pooling) with padding masked everywhere.
//!
//! The types that matter:
//! - [`tokenize`] and [`Vocab`]: text to token ids (`<pad>` = 0, `<unk>` = 1).
//! - [`InstructionEncoder`]: (B, T) ids to (B, T, 2H) token encodings and a (B, 2H) pooled one.
//! - [`BiLstm`] with two kernels computing the same function: the fused custom op with its own
//!   backward pass (default on CPU) and the composed reference.
//! - [`FusedLstmCell`]: one LSTM step as a fused custom op, for decoders fed by their own state.
//! - [`TextClassifier`], [`train_epoch`], [`predict`]: the classifier the PCC and OEM are made of.
//! - [`Adam`] and [`seeded_var_builder`] from hacr-nn, which also holds the checkpoint functions
//!   and the numeric pieces the fused BiLSTM is built on (its matrix kernel, activations and
//!   scratch buffers: `hacr_nn::sgemm`, `act` and `pool`); the BiLSTM's own loops stay here.
//!
//! ```
//! use candle_core::Device;
//! use candle_nn::VarMap;
//! use hacr_language::{instruction_encoder, seeded_var_builder, EncoderConfig, LstmKernel, TokenBatch, Vocab};
//!
//! let vocab = Vocab::build(["pick up the apple", "walk to the fridge"], 1);
//! let config = EncoderConfig { vocab_size: vocab.len(), embedding: 8, hidden: 4, kernel: LstmKernel::Fused };
//! let varmap = VarMap::new();
//! let encoder = instruction_encoder(&config, seeded_var_builder(&varmap, 1, &Device::Cpu))?;
//! let ids = vocab.encode("Pick up the apple.");
//! let batch = TokenBatch::new(&[ids.as_slice()], 0, &Device::Cpu)?;
//! let encoded = encoder.forward(&batch)?;
//! assert_eq!(encoded.pooled.dims(), &[1, 8]);
//! # Ok::<(), candle_core::Error>(())
//! ```
//!
//! This crate knows nothing of vision or the simulator.

mod bilstm;
mod cell;
mod classifier;
mod encoder;
mod error;
mod fused;
mod fused_cell;
mod metrics;
mod run;
mod tokenize;
mod vocab;

pub use bilstm::{bilstm, BiLstm, LstmKernel};
pub use classifier::{
    epoch_batches, init_classifier, predict, probabilities, text_classifier, train_epoch,
    train_step, ClassifierConfig, EpochReport, LabeledText, TextClassifier, TrainConfig,
};
pub use encoder::{instruction_encoder, Encoded, EncoderConfig, InstructionEncoder, TokenBatch};
pub use error::LanguageError;
pub use fused::{fused_bilstm, FusedDims};
pub use fused_cell::{lstm_cell_composed, FusedLstmCell};
pub use hacr_nn::{adam_for, seeded_var_builder, Adam, AdamConfig};
pub use metrics::{ClassReport, ClassificationReport, Confusion};
pub use run::{
    encode_all, fast_preset, standard_preset, train_text_classifier, ClassifierCheckpointConfig,
    ClassifierTraining, LoadedClassifier, ModelSizes, Progress, TrainJob, TrainOutcome,
};
pub use tokenize::tokenize;
pub use vocab::{Vocab, PAD, UNK};
