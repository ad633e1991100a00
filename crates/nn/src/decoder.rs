//! Pieces the language-conditioned decoders (the master and the interaction policies) share:
//! seeded dropout, attention over token encodings queried by a decoder state, and VL-Ground
//! (dynamic filters from the attended language applied to a view's features).

use candle_core::{DType, Device, Tensor, D};
use hacr_types::{fnv1a_64, SeededRng};

/// Dropout masks drawn from a seeded stream (candle's own dropout draws from an unseeded
/// generator), so a training run replays exactly; `None` in its place means inference.
#[derive(Debug)]
pub struct Dropout<'a> {
    /// The drop probability.
    pub p: f32,
    /// The stream the masks are drawn from.
    pub rng: &'a mut SeededRng,
}

impl Dropout<'_> {
    /// Zeroes each element with probability `p` and scales the rest by `1 / (1 - p)`.
    pub fn apply(&mut self, x: &Tensor) -> candle_core::Result<Tensor> {
        if self.p <= 0.0 {
            return Ok(x.clone());
        }
        let keep = 1.0 / (1.0 - self.p);
        let values: Vec<f32> = (0..x.elem_count())
            .map(|_| {
                if self.rng.unit_f64() < f64::from(self.p) {
                    0.0
                } else {
                    keep
                }
            })
            .collect();
        x.mul(&Tensor::from_vec(values, x.shape(), x.device())?)
    }
}

/// Scaled dot-product attention of one query per row over its tokens: `keys` (B, L, A),
/// `query` (B, A), `tokens` (B, L, E) and an additive `pad` mask (B, L) (0 on tokens, a large
/// negative value on padding) give the attended encoding (B, E).
pub fn attend(
    keys: &Tensor,
    query: &Tensor,
    tokens: &Tensor,
    pad: &Tensor,
) -> candle_core::Result<Tensor> {
    let (_, _, a) = keys.dims3()?;
    let scores = keys
        .matmul(&query.unsqueeze(2)?)?
        .squeeze(2)?
        .affine(1.0 / (a as f64).sqrt(), 0.0)?;
    let weights = candle_nn::ops::softmax(&(scores + pad)?, D::Minus1)?;
    weights.unsqueeze(1)?.matmul(tokens)?.squeeze(1)
}

/// VL-Ground: `raw` (B, F C), the filters a linear layer made from the attended language, is
/// squashed by tanh and each of its `filters` rows normalised to unit length; their responses
/// at every cell of `features` (B, C, K), over sqrt(C), are the grounded view (B, F K).
pub fn vl_ground(raw: &Tensor, features: &Tensor, filters: usize) -> candle_core::Result<Tensor> {
    let (b, c, k) = features.dims3()?;
    let bank = raw.tanh()?.reshape((b, filters, c))?;
    let norm = bank.sqr()?.sum_keepdim(2)?.affine(1.0, 1e-12)?.sqrt()?;
    bank.broadcast_div(&norm)?
        .matmul(features)?
        .affine(1.0 / (c as f64).sqrt(), 0.0)?
        .reshape((b, filters * k))
}

/// A (B, T) index tensor from rows of equal length.
pub fn index_tensor(rows: &[Vec<u32>], device: &Device) -> candle_core::Result<Tensor> {
    let t = rows.first().map_or(0, Vec::len);
    let flat: Vec<u32> = rows.iter().flatten().copied().collect();
    Tensor::from_vec(flat, (rows.len(), t), device)
}

/// The additive attention mask of a (B, L) 0/1 token mask: 0 on tokens, -1e30 on padding.
pub fn pad_mask(mask: &Tensor) -> candle_core::Result<Tensor> {
    (mask.to_dtype(candle_core::DType::F32)? - 1.0)? * 1e30
}

/// Cross-entropy of (B, T, K) logits against (B, T) labels, averaged over the positions where
/// `mask` is 1 (0 when there are none), and how many of those the arg-max gets right.
pub fn masked_cross_entropy(
    logits: &Tensor,
    labels: &Tensor,
    mask: &Tensor,
) -> candle_core::Result<(Tensor, f64)> {
    let log_p = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let picked = log_p.gather(&labels.unsqueeze(2)?, 2)?.squeeze(2)?;
    let count = mask.sum_all()?.to_scalar::<f32>()?;
    let loss = (picked.mul(mask)?.sum_all()?.neg()? / f64::from(count.max(1.0)))?;
    let right = logits
        .argmax(D::Minus1)?
        .eq(labels)?
        .to_dtype(DType::F32)?
        .mul(mask)?
        .sum_all()?
        .to_scalar::<f32>()?;
    Ok((loss, f64::from(right)))
}

/// The augmentation copy trajectory `key` uses in `epoch`: one draw per trajectory and epoch,
/// so every frame of a trajectory shares its channel order (1 copy: always the original).
pub fn copy_for(seed: u64, epoch: usize, key: &str, copies: usize) -> usize {
    if copies <= 1 {
        return 0;
    }
    SeededRng::derive(seed ^ fnv1a_64(key.as_bytes()), 0x636f_7079 + epoch as u64).below(copies)
}
