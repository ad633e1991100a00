//! The instruction encoder of HACR (paper §3.1, §3.2.1): embedding, BiLSTM, self-attention pooling.
//!
//! Shape contract: token ids (B, T) u32 and a prefix mask (B, T) in, per-token encodings
//! (B, T, 2H) and a pooled encoding (B, 2H) out (2H = 1024 at the paper's size). Padded positions
//! are masked three times: their embeddings are zeroed, the recurrence skips them, and their
//! attention scores are pushed to -1e30 so their weights are exactly zero after the softmax.

use candle_core::{DType, Device, Result, Tensor, D};
use candle_nn::{Embedding, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::bilstm::{bilstm, linear_nd, BiLstm, LstmKernel};

/// Sizes of the encoder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EncoderConfig {
    /// Word vocabulary size.
    pub vocab_size: usize,
    /// Embedding width (paper: 100).
    pub embedding: usize,
    /// LSTM hidden size per direction (paper: 512).
    pub hidden: usize,
    /// Recurrence implementation.
    #[serde(default)]
    pub kernel: LstmKernel,
}

impl EncoderConfig {
    /// Width of the encodings: both directions.
    pub fn output_size(&self) -> usize {
        2 * self.hidden
    }
}

/// Token ids of a batch of texts, padded to the longest, with their mask.
#[derive(Debug, Clone)]
pub struct TokenBatch {
    /// (B, T) u32 ids; 0 on padding.
    pub ids: Tensor,
    /// (B, T) f32: 1 on tokens, 0 on padding.
    pub mask: Tensor,
}

impl TokenBatch {
    /// Pads `sequences` to `max(longest, min_len, 1)` tokens.
    pub fn new(sequences: &[&[u32]], min_len: usize, device: &Device) -> Result<TokenBatch> {
        let t = sequences
            .iter()
            .map(|s| s.len())
            .max()
            .unwrap_or(0)
            .max(min_len)
            .max(1);
        let b = sequences.len();
        let mut ids = vec![0u32; b * t];
        let mut mask = vec![0f32; b * t];
        for (row, seq) in sequences.iter().enumerate() {
            ids[row * t..row * t + seq.len()].copy_from_slice(seq);
            mask[row * t..row * t + seq.len()].fill(1.0);
        }
        Ok(TokenBatch {
            ids: Tensor::from_vec(ids, (b, t), device)?,
            mask: Tensor::from_vec(mask, (b, t), device)?,
        })
    }
}

/// What the encoder returns.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// (B, T, 2H) per-token encodings; zero on padding.
    pub tokens: Tensor,
    /// (B, 2H) attention-pooled encoding.
    pub pooled: Tensor,
    /// (B, T) attention weights; zero on padding.
    pub attention: Tensor,
}

/// Embedding, BiLSTM and attention pooling. Tensors: `embedding.weight`, `lstm.*`,
/// `attention.weight` (the paper's `w`, no bias).
#[derive(Debug, Clone)]
pub struct InstructionEncoder {
    embedding: Embedding,
    lstm: BiLstm,
    attention: Linear,
    kernel: LstmKernel,
}

/// Builds an encoder under `vb`.
pub fn instruction_encoder(config: &EncoderConfig, vb: VarBuilder) -> Result<InstructionEncoder> {
    let embedding = candle_nn::embedding(config.vocab_size, config.embedding, vb.pp("embedding"))?;
    let lstm = bilstm(config.embedding, config.hidden, vb.pp("lstm"))?;
    // No bias: the softmax is shift-invariant, so a bias would never receive a gradient.
    let attention = candle_nn::linear_no_bias(config.output_size(), 1, vb.pp("attention"))?;
    Ok(InstructionEncoder {
        embedding,
        lstm,
        attention,
        kernel: config.kernel,
    })
}

impl InstructionEncoder {
    /// Encodes a batch.
    pub fn forward(&self, batch: &TokenBatch) -> Result<Encoded> {
        self.forward_with(batch, self.kernel)
    }

    /// Encodes a batch with an explicit recurrence kernel (tests compare the two).
    pub fn forward_with(&self, batch: &TokenBatch, kernel: LstmKernel) -> Result<Encoded> {
        let mask = batch.mask.to_dtype(DType::F32)?;
        let embedded = candle_nn::Module::forward(&self.embedding, &batch.ids)?
            .broadcast_mul(&mask.unsqueeze(2)?)?;
        let tokens = self.lstm.forward(&embedded, &mask, kernel)?;
        let scores = linear_nd(&self.attention, &tokens)?.squeeze(2)?;
        let scores = (scores + ((&mask - 1.0)? * 1e30)?)?;
        let attention = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let pooled = attention.unsqueeze(1)?.matmul(&tokens)?.squeeze(1)?;
        Ok(Encoded {
            tokens,
            pooled,
            attention,
        })
    }
}
