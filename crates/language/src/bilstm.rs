//! Bidirectional LSTM over padded batches, with padding masked in the recurrence.
//!
//! Shape contract: input (B, T, I) and a prefix mask (B, T) of 1.0 (token) / 0.0 (pad); output
//! (B, T, 2H) with the forward direction in `[.., .., 0..H]` and the backward direction in
//! `[.., .., H..2H]`. Padded positions output zeros, the forward state stops at each sequence's
//! end and the backward direction starts at its last token, exactly as a packed sequence does
//! (the public HACR code runs the recurrence over the pads; hacr-model.md P1).
//!
//! Two kernels compute the same function:
//! - [`LstmKernel::Composed`]: candle ops step by step; autograd does the backward pass. It is the
//!   reference the fused kernel is tested against.
//! - [`LstmKernel::Fused`]: one candle custom op ([`fused_bilstm`]) running both directions'
//!   input projections and recurrences, with its own backward-through-time. CPU only.
//!
//! All weights live in one tensor, `params`, laid out as [`FusedDims`] says:
//! `[W_ih fwd, W_ih bwd, W_hh fwd, W_hh bwd, b fwd, b bwd]`, each weight row-major as PyTorch
//! stores `weight_ih_l0` / `weight_hh_l0` (gate order i, f, g, o) and each `b` standing for
//! PyTorch's `bias_ih_l0 + bias_hh_l0`. One tensor lets the fused op read and write its
//! parameters and their gradient in place, with no gathering step on either pass.

use candle_core::{DType, Device, Module, Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

use crate::fused::{fused_bilstm, FusedDims};

/// Which implementation runs the recurrence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum LstmKernel {
    /// The fused custom op (CPU); falls back to `Composed` on other devices.
    #[default]
    Fused,
    /// Plain candle ops.
    Composed,
}

/// A one-layer bidirectional LSTM.
#[derive(Debug, Clone)]
pub struct BiLstm {
    params: Tensor,
    dims: FusedDims,
}

/// Builds a BiLSTM from `input` features to `hidden` per direction.
pub fn bilstm(input: usize, hidden: usize, vb: VarBuilder) -> Result<BiLstm> {
    let dims = FusedDims { input, hidden };
    // PyTorch's initialisation: U(-1/sqrt(H), 1/sqrt(H)) for every weight and bias.
    let bound = 1.0 / (hidden as f64).sqrt();
    let init = Init::Uniform {
        lo: -bound,
        up: bound,
    };
    let params = vb.get_with_hints(dims.n_params(), "params", init)?;
    Ok(BiLstm { params, dims })
}

fn sigmoid(x: &Tensor) -> Result<Tensor> {
    (x.neg()?.exp()? + 1.0)?.recip()
}

impl BiLstm {
    /// Hidden size per direction.
    pub fn hidden(&self) -> usize {
        self.dims.hidden
    }

    /// Runs both directions over `x` (B, T, I) with the prefix `mask` (B, T).
    pub fn forward(&self, x: &Tensor, mask: &Tensor, kernel: LstmKernel) -> Result<Tensor> {
        match (kernel, x.device()) {
            (LstmKernel::Fused, Device::Cpu) => fused_bilstm(
                x,
                &self.params,
                &mask.to_dtype(DType::F32)?,
                self.dims.hidden,
            ),
            _ => self.forward_composed(x, mask),
        }
    }

    /// A part of the flat parameters with the given shape.
    fn part(&self, range: std::ops::Range<usize>, shape: &[usize]) -> Result<Tensor> {
        self.params
            .narrow(0, range.start, range.len())?
            .reshape(shape)
    }

    /// Input projections of both directions at once: (B, T, 8H).
    fn input_gates(&self, x: &Tensor) -> Result<Tensor> {
        let FusedDims { input, hidden } = self.dims;
        let w_ih = self.dims.w_ih(0).start..self.dims.w_ih(1).end;
        let w = self.part(w_ih, &[8 * hidden, input])?;
        let bias = self.dims.bias(0).start..self.dims.bias(1).end;
        let b = self.part(bias, &[8 * hidden])?;
        let (b_size, t_size, i_size) = x.dims3()?;
        let flat = x.reshape((b_size * t_size, i_size))?;
        let gates = flat.matmul(&w.t()?)?.broadcast_add(&b)?;
        gates.reshape((b_size, t_size, 8 * hidden))
    }

    /// The reference: the recurrence written with candle ops, one time step at a time.
    fn forward_composed(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b_size, t_size, _) = x.dims3()?;
        let h_size = self.dims.hidden;
        let gates = self.input_gates(x)?;
        let mask = mask.to_dtype(x.dtype())?;
        let mut outputs = Vec::with_capacity(2);
        for d in 0..2 {
            let gx = gates.narrow(D::Minus1, d * 4 * h_size, 4 * h_size)?;
            let w_hh_t = self.part(self.dims.w_hh(d), &[4 * h_size, h_size])?.t()?;
            let mut h = Tensor::zeros((b_size, h_size), x.dtype(), x.device())?;
            let mut c = h.clone();
            let mut per_step = vec![None; t_size];
            for s in 0..t_size {
                let t = if d == 0 { s } else { t_size - 1 - s };
                let g = (gx.narrow(1, t, 1)?.squeeze(1)? + h.matmul(&w_hh_t)?)?;
                let i = sigmoid(&g.narrow(1, 0, h_size)?)?;
                let f = sigmoid(&g.narrow(1, h_size, h_size)?)?;
                let gg = g.narrow(1, 2 * h_size, h_size)?.tanh()?;
                let o = sigmoid(&g.narrow(1, 3 * h_size, h_size)?)?;
                let c_new = ((&f * &c)? + (&i * &gg)?)?;
                let h_new = (&o * c_new.tanh()?)?;
                let m = mask.narrow(1, t, 1)?;
                let keep = (1.0 - &m)?;
                c = (c_new.broadcast_mul(&m)? + c.broadcast_mul(&keep)?)?;
                let h_out = h_new.broadcast_mul(&m)?;
                h = (&h_out + h.broadcast_mul(&keep)?)?;
                per_step[t] = Some(h_out);
            }
            let steps: Vec<Tensor> = per_step.into_iter().flatten().collect();
            outputs.push(Tensor::stack(&steps, 1)?);
        }
        Tensor::cat(&outputs, 2)
    }
}

/// A linear layer applied to the last dimension of a tensor of any rank.
pub(crate) fn linear_nd(layer: &candle_nn::Linear, x: &Tensor) -> Result<Tensor> {
    let dims = x.dims().to_vec();
    let last = *dims.last().unwrap_or(&1);
    let flat = x.reshape(((), last))?;
    let y = layer.forward(&flat)?;
    let mut out_dims = dims;
    if let Some(l) = out_dims.last_mut() {
        *l = y.dim(1)?;
    }
    y.reshape(out_dims)
}
