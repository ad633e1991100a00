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
//! Weights use PyTorch's names and gate order (i, f, g, o): `weight_ih_l0`, `weight_hh_l0`,
//! `bias_ih_l0`, `bias_hh_l0` and the same with `_reverse`.

use candle_core::{DType, Device, Module, Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

use crate::fused::{fused_bilstm, pack_params};

/// Which implementation runs the recurrence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum LstmKernel {
    /// The fused custom op (CPU); falls back to `Composed` on other devices.
    #[default]
    Fused,
    /// Plain candle ops.
    Composed,
}

/// The weights of one direction.
#[derive(Debug, Clone)]
struct Direction {
    weight_ih: Tensor,
    weight_hh: Tensor,
    bias_ih: Tensor,
    bias_hh: Tensor,
}

/// A one-layer bidirectional LSTM.
#[derive(Debug, Clone)]
pub struct BiLstm {
    directions: [Direction; 2],
    hidden: usize,
}

fn direction(input: usize, hidden: usize, suffix: &str, vb: &VarBuilder) -> Result<Direction> {
    // PyTorch's initialisation: U(-1/sqrt(H), 1/sqrt(H)) for every weight and bias.
    let bound = 1.0 / (hidden as f64).sqrt();
    let init = Init::Uniform {
        lo: -bound,
        up: bound,
    };
    Ok(Direction {
        weight_ih: vb.get_with_hints(
            (4 * hidden, input),
            &format!("weight_ih_l0{suffix}"),
            init,
        )?,
        weight_hh: vb.get_with_hints(
            (4 * hidden, hidden),
            &format!("weight_hh_l0{suffix}"),
            init,
        )?,
        bias_ih: vb.get_with_hints(4 * hidden, &format!("bias_ih_l0{suffix}"), init)?,
        bias_hh: vb.get_with_hints(4 * hidden, &format!("bias_hh_l0{suffix}"), init)?,
    })
}

/// Builds a BiLSTM from `input` features to `hidden` per direction.
pub fn bilstm(input: usize, hidden: usize, vb: VarBuilder) -> Result<BiLstm> {
    Ok(BiLstm {
        directions: [
            direction(input, hidden, "", &vb)?,
            direction(input, hidden, "_reverse", &vb)?,
        ],
        hidden,
    })
}

fn sigmoid(x: &Tensor) -> Result<Tensor> {
    (x.neg()?.exp()? + 1.0)?.recip()
}

impl BiLstm {
    /// Hidden size per direction.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Runs both directions over `x` (B, T, I) with the prefix `mask` (B, T).
    pub fn forward(&self, x: &Tensor, mask: &Tensor, kernel: LstmKernel) -> Result<Tensor> {
        match (kernel, x.device()) {
            (LstmKernel::Fused, Device::Cpu) => self.forward_fused(x, mask),
            _ => self.forward_composed(x, mask),
        }
    }

    /// Input projections of both directions at once: (B, T, 8H).
    fn input_gates(&self, x: &Tensor) -> Result<Tensor> {
        let [f, r] = &self.directions;
        let w = Tensor::cat(&[&f.weight_ih, &r.weight_ih], 0)?;
        let b = Tensor::cat(&[(&f.bias_ih + &f.bias_hh)?, (&r.bias_ih + &r.bias_hh)?], 0)?;
        let (b_size, t_size, i_size) = x.dims3()?;
        let flat = x.reshape((b_size * t_size, i_size))?;
        let gates = flat.matmul(&w.t()?)?.broadcast_add(&b)?;
        gates.reshape((b_size, t_size, 8 * self.hidden))
    }

    fn forward_fused(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let [f, r] = &self.directions;
        let params = pack_params(
            [&f.weight_ih, &r.weight_ih],
            [&f.weight_hh, &r.weight_hh],
            [&(&f.bias_ih + &f.bias_hh)?, &(&r.bias_ih + &r.bias_hh)?],
        )?;
        fused_bilstm(x, &params, &mask.to_dtype(DType::F32)?, self.hidden)
    }

    /// The reference: the recurrence written with candle ops, one time step at a time.
    fn forward_composed(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b_size, t_size, _) = x.dims3()?;
        let h_size = self.hidden;
        let gates = self.input_gates(x)?;
        let mask = mask.to_dtype(x.dtype())?;
        let mut outputs = Vec::with_capacity(2);
        for (d, dir) in self.directions.iter().enumerate() {
            let gx = gates.narrow(D::Minus1, d * 4 * h_size, 4 * h_size)?;
            let w_hh_t = dir.weight_hh.t()?;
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
