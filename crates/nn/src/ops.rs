//! Tensor functions composed of candle ops in a form that stays finite where the textbook one
//! overflows; autograd gives their gradients.

use candle_core::{Result, Tensor};

/// `log(sigmoid(a))` elementwise, finite for every finite `a`: `min(a, 0) - ln(1 + exp(-|a|))`.
/// The textbook `sigmoid(a).log()` gives minus infinity in `f32` from about `a = -89` on (where
/// `exp(-a)` overflows); here `exp` only ever sees arguments at most 0. The gradient is
/// `sigmoid(-a)`, except at exactly `a = 0`, where candle gives the minimum half of the gradient
/// for each of its equal sides and the result is 1 rather than 0.5.
pub fn log_sigmoid(a: &Tensor) -> Result<Tensor> {
    let tail = (a.abs()?.neg()?.exp()? + 1.0)?.log()?;
    a.minimum(0f32)? - tail
}
