//! The fused BiLSTM: one candle custom op running both directions' input projections and whole
//! recurrences, with its own backward-through-time.
//!
//! Inputs: `x` (B, T, I), the flat parameter vector of [`pack_params`] and a prefix mask (B, T).
//! Output (B, T, 2H), forward direction first. Gate order i, f, g, o (PyTorch's).
//!
//! Per direction and time step, two products ([`crate::sgemm`]) add `x_t W_ih^T` and
//! `h_{t-1} W_hh^T` to the bias, then one pass activates the gates and updates the state
//! ([`crate::act`]). The forward pass keeps the activated gates and the cell states; the backward
//! pass walks time in reverse with one product per step for the gradient reaching `h_{t-1}`,
//! then forms `dW_hh`, `dW_ih`, the bias gradient and `dx` with one product each over all steps.
//! The two directions run side by side on rayon. Rows past a sequence's end neither update the
//! state nor output anything, so gradients pass through them unchanged.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use crate::act::{lstm_row, lstm_row_backward};
use crate::pool::Buf;
use crate::sgemm::{sgemm, sgemm_packed, PackedB, View};

/// Sizes of a fused BiLSTM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FusedDims {
    /// Input features.
    pub input: usize,
    /// Hidden units per direction.
    pub hidden: usize,
}

impl FusedDims {
    /// Length of the flat parameter vector.
    pub fn n_params(self) -> usize {
        let g4 = 4 * self.hidden;
        2 * g4 * self.input + 2 * g4 * self.hidden + 2 * g4
    }

    fn w_ih(self, d: usize) -> std::ops::Range<usize> {
        let size = 4 * self.hidden * self.input;
        d * size..(d + 1) * size
    }

    fn w_hh(self, d: usize) -> std::ops::Range<usize> {
        let start = 2 * 4 * self.hidden * self.input;
        let size = 4 * self.hidden * self.hidden;
        start + d * size..start + (d + 1) * size
    }

    fn bias(self, d: usize) -> std::ops::Range<usize> {
        let start = 2 * 4 * self.hidden * (self.input + self.hidden);
        start + d * 4 * self.hidden..start + (d + 1) * 4 * self.hidden
    }
}

/// The flat parameter vector: `[W_ih fwd, W_ih bwd, W_hh fwd, W_hh bwd, b fwd, b bwd]`, each
/// weight row-major as PyTorch stores it and each `b = b_ih + b_hh`.
pub fn pack_params(w_ih: [&Tensor; 2], w_hh: [&Tensor; 2], bias: [&Tensor; 2]) -> Result<Tensor> {
    let parts = [
        w_ih[0].flatten_all()?,
        w_ih[1].flatten_all()?,
        w_hh[0].flatten_all()?,
        w_hh[1].flatten_all()?,
        bias[0].flatten_all()?,
        bias[1].flatten_all()?,
    ];
    Tensor::cat(&parts, 0)
}

/// Runs the fused BiLSTM; see the module documentation for shapes.
pub fn fused_bilstm(x: &Tensor, params: &Tensor, mask: &Tensor, hidden: usize) -> Result<Tensor> {
    let (_, _, input) = x.dims3()?;
    let dims = FusedDims { input, hidden };
    if params.dims1()? != dims.n_params() {
        candle_core::bail!(
            "fused bilstm: {} parameters, expected {} for input {input} and hidden {hidden}",
            params.dims1()?,
            dims.n_params()
        );
    }
    let x = x.contiguous()?;
    let params = params.contiguous()?;
    let mask = mask.contiguous()?;
    if x.track_op() || params.track_op() {
        x.apply_op3(
            &params,
            &mask,
            FusedBiLstm {
                dims,
                save: true,
                saved: Mutex::new(None),
            },
        )
    } else {
        x.apply_op3_no_bwd(
            &params,
            &mask,
            &FusedBiLstm {
                dims,
                save: false,
                saved: Mutex::new(None),
            },
        )
    }
}

struct FusedBiLstm {
    dims: FusedDims,
    /// Keep what the backward pass needs (only when a gradient will be asked for).
    save: bool,
    saved: Mutex<Option<Saved>>,
}

struct Saved {
    lengths: Vec<usize>,
    dirs: [DirSaved; 2],
}

/// Per direction, rows indexed `b * T + t` like `x`.
struct DirSaved {
    /// Activated gates (i, f, g, o), (B T, 4H); zero on padded rows.
    gates: Buf,
    /// Cell state after the step, (B T, H).
    c: Buf,
    /// Hidden and cell state before the step, (B T, H) each.
    h_prev: Buf,
    c_prev: Buf,
}

#[derive(Clone, Copy)]
struct Shape3 {
    b: usize,
    t: usize,
    dims: FusedDims,
}

fn slice_f32<'a>(storage: &'a CpuStorage, layout: &Layout, name: &str) -> Result<&'a [f32]> {
    let data = match storage {
        CpuStorage::F32(data) => data.as_slice(),
        _ => candle_core::bail!("fused bilstm: {name} must be f32"),
    };
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => candle_core::bail!("fused bilstm: {name} must be contiguous"),
    }
}

fn lengths_of(mask: &[f32], b: usize, t: usize) -> Result<Vec<usize>> {
    let mut lengths = Vec::with_capacity(b);
    for row in mask.chunks(t.max(1)).take(b) {
        let len = row.iter().take_while(|&&m| m != 0.0).count();
        if row[len..].iter().any(|&m| m != 0.0) {
            candle_core::bail!("fused bilstm: the mask must be a prefix of ones in every row");
        }
        lengths.push(len);
    }
    Ok(lengths)
}

fn time_of(d: usize, s: usize, t: usize) -> usize {
    if d == 0 {
        s
    } else {
        t - 1 - s
    }
}

/// Forward recurrence of direction `d`: its output (B, T, H) and what backward needs.
fn forward_direction(
    d: usize,
    x: &[f32],
    params: &[f32],
    lengths: &[usize],
    sh: Shape3,
    save: bool,
) -> (Buf, DirSaved) {
    let Shape3 { b, t, dims } = sh;
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    // W^T as strided views of the row-major weights, packed once for all time steps.
    let w_ih_t = PackedB::new(
        View {
            data: &params[dims.w_ih(d)],
            rs: 1,
            cs: i_size,
        },
        i_size,
        g4,
    );
    let w_hh_t = PackedB::new(
        View {
            data: &params[dims.w_hh(d)],
            rs: 1,
            cs: h,
        },
        h,
        g4,
    );
    let bias = &params[dims.bias(d)];
    let mut out = Buf::zeros(b * t * h);
    let mut hs = vec![0f32; b * h];
    let mut cs = vec![0f32; b * h];
    let mut gates = Buf::zeros(b * g4);
    // Without saving, the buffers are empty and never written.
    let n = |len: usize| Buf::zeros(if save { len } else { 0 });
    let mut saved = DirSaved {
        gates: n(b * t * g4),
        c: n(b * t * h),
        h_prev: n(b * t * h),
        c_prev: n(b * t * h),
    };
    for s in 0..t {
        let time = time_of(d, s, t);
        for row in gates.chunks_mut(g4) {
            row.copy_from_slice(bias);
        }
        // Rows b of x at this time step: offset time * I, stride T * I.
        let x_t = View {
            data: &x[time * i_size..],
            rs: t * i_size,
            cs: 1,
        };
        sgemm_packed(b, x_t, &w_ih_t, &mut gates, g4, true);
        if s > 0 {
            sgemm_packed(b, View::rows(&hs, h), &w_hh_t, &mut gates, g4, true);
        }
        for row in 0..b {
            let pos = row * t + time;
            if save {
                saved.h_prev[pos * h..(pos + 1) * h].copy_from_slice(&hs[row * h..(row + 1) * h]);
                saved.c_prev[pos * h..(pos + 1) * h].copy_from_slice(&cs[row * h..(row + 1) * h]);
            }
            if time >= lengths[row] {
                continue;
            }
            let g = &mut gates[row * g4..(row + 1) * g4];
            lstm_row(
                g,
                &mut cs[row * h..(row + 1) * h],
                &mut hs[row * h..(row + 1) * h],
            );
            out[pos * h..(pos + 1) * h].copy_from_slice(&hs[row * h..(row + 1) * h]);
            if save {
                saved.gates[pos * g4..(pos + 1) * g4].copy_from_slice(g);
                saved.c[pos * h..(pos + 1) * h].copy_from_slice(&cs[row * h..(row + 1) * h]);
            }
        }
    }
    (out, saved)
}

/// Gradients of one direction.
struct DirGrads {
    dx: Buf,
    dw_ih: Buf,
    dw_hh: Buf,
    dbias: Vec<f32>,
}

fn backward_direction(
    d: usize,
    dout: &[f32],
    x: &[f32],
    params: &[f32],
    lengths: &[usize],
    sh: Shape3,
    saved: &DirSaved,
) -> DirGrads {
    let Shape3 { b, t, dims } = sh;
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    let w_hh = PackedB::new(View::rows(&params[dims.w_hh(d)], h), g4, h);
    let w_ih = &params[dims.w_ih(d)];
    let mut dgates = Buf::zeros(b * t * g4);
    let mut dg_step = Buf::zeros(b * g4);
    let mut dh_next = vec![0f32; b * h];
    let mut dh_prev = vec![0f32; b * h];
    let mut dc = vec![0f32; b * h];
    let mut dh = vec![0f32; h];
    for s in (0..t).rev() {
        let time = time_of(d, s, t);
        for row in 0..b {
            let dg = &mut dg_step[row * g4..(row + 1) * g4];
            if time >= lengths[row] {
                dg.fill(0.0);
                continue;
            }
            let pos = row * t + time;
            let dout_row = &dout[(pos * 2 + d) * h..(pos * 2 + d + 1) * h];
            for (k, v) in dh.iter_mut().enumerate() {
                *v = dout_row[k] + dh_next[row * h + k];
            }
            lstm_row_backward(
                &saved.gates[pos * g4..(pos + 1) * g4],
                &saved.c[pos * h..(pos + 1) * h],
                &saved.c_prev[pos * h..(pos + 1) * h],
                &dh,
                &mut dc[row * h..(row + 1) * h],
                dg,
            );
            dgates[pos * g4..(pos + 1) * g4].copy_from_slice(dg);
        }
        if s == 0 {
            break;
        }
        // dh_{t-1} = dG W_hh for rows that ran this step; padded rows pass dh through.
        sgemm_packed(b, View::rows(&dg_step, g4), &w_hh, &mut dh_prev, h, false);
        for row in 0..b {
            if time < lengths[row] {
                dh_next[row * h..(row + 1) * h].copy_from_slice(&dh_prev[row * h..(row + 1) * h]);
            }
        }
    }
    let bt = b * t;
    // dG^T as a strided view: element (gate j, position p) = dgates[p * 4H + j].
    let dg_t = View {
        data: &dgates,
        rs: 1,
        cs: g4,
    };
    let mut dw_hh = Buf::zeros(g4 * h);
    sgemm(
        g4,
        h,
        bt,
        dg_t,
        View::rows(&saved.h_prev, h),
        &mut dw_hh,
        h,
        false,
    );
    let mut dw_ih = Buf::zeros(g4 * i_size);
    sgemm(
        g4,
        i_size,
        bt,
        dg_t,
        View::rows(x, i_size),
        &mut dw_ih,
        i_size,
        false,
    );
    let mut dbias = vec![0f32; g4];
    for row in dgates.chunks(g4) {
        for (acc, v) in dbias.iter_mut().zip(row) {
            *acc += v;
        }
    }
    let mut dx = Buf::zeros(bt * i_size);
    sgemm(
        bt,
        i_size,
        g4,
        View::rows(&dgates, g4),
        View::rows(w_ih, i_size),
        &mut dx,
        i_size,
        false,
    );
    DirGrads {
        dx,
        dw_ih,
        dw_hh,
        dbias,
    }
}

impl CustomOp3 for FusedBiLstm {
    fn name(&self) -> &'static str {
        "fused-bilstm"
    }

    fn cpu_fwd(
        &self,
        s_x: &CpuStorage,
        l_x: &Layout,
        s_p: &CpuStorage,
        l_p: &Layout,
        s_mask: &CpuStorage,
        l_mask: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, t, _) = l_x.shape().dims3()?;
        let sh = Shape3 {
            b,
            t,
            dims: self.dims,
        };
        let x = slice_f32(s_x, l_x, "x")?;
        let params = slice_f32(s_p, l_p, "params")?;
        let mask = slice_f32(s_mask, l_mask, "mask")?;
        if l_mask.shape().dims2()? != (b, t) {
            candle_core::bail!(
                "fused bilstm: mask {:?} does not match x {:?}",
                l_mask.shape(),
                l_x.shape()
            );
        }
        let lengths = lengths_of(mask, b, t)?;
        let save = self.save;
        let ((out_f, saved_f), (out_b, saved_b)) = rayon::join(
            || forward_direction(0, x, params, &lengths, sh, save),
            || forward_direction(1, x, params, &lengths, sh, save),
        );
        let h = self.dims.hidden;
        let mut out = vec![0f32; b * t * 2 * h];
        for (pos, chunk) in out.chunks_mut(2 * h).enumerate() {
            chunk[..h].copy_from_slice(&out_f[pos * h..(pos + 1) * h]);
            chunk[h..].copy_from_slice(&out_b[pos * h..(pos + 1) * h]);
        }
        if save {
            *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some(Saved {
                lengths,
                dirs: [saved_f, saved_b],
            });
        }
        Ok((CpuStorage::F32(out), Shape::from((b, t, 2 * h))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        params: &Tensor,
        mask: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, t, i_size) = x.dims3()?;
        let sh = Shape3 {
            b,
            t,
            dims: self.dims,
        };
        let x_v = x.flatten_all()?.to_vec1::<f32>()?;
        let p_v = params.flatten_all()?.to_vec1::<f32>()?;
        let mut guard = self.saved.lock().unwrap_or_else(|e| e.into_inner());
        if guard.is_none() {
            // The forward pass ran without saving: recompute it.
            let lengths = lengths_of(&mask.flatten_all()?.to_vec1::<f32>()?, b, t)?;
            let (_, saved_f) = forward_direction(0, &x_v, &p_v, &lengths, sh, true);
            let (_, saved_b) = forward_direction(1, &x_v, &p_v, &lengths, sh, true);
            *guard = Some(Saved {
                lengths,
                dirs: [saved_f, saved_b],
            });
        }
        let saved = guard.as_ref().expect("saved state was just filled");
        let dout = grad.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let (gf, gb) = rayon::join(
            || backward_direction(0, &dout, &x_v, &p_v, &saved.lengths, sh, &saved.dirs[0]),
            || backward_direction(1, &dout, &x_v, &p_v, &saved.lengths, sh, &saved.dirs[1]),
        );
        let mut dx = gf.dx.into_vec();
        for (a, v) in dx.iter_mut().zip(gb.dx.iter()) {
            *a += v;
        }
        let mut dparams = Vec::with_capacity(self.dims.n_params());
        for part in [
            &gf.dw_ih[..],
            &gb.dw_ih[..],
            &gf.dw_hh[..],
            &gb.dw_hh[..],
            &gf.dbias[..],
            &gb.dbias[..],
        ] {
            dparams.extend_from_slice(part);
        }
        let dx = Tensor::from_vec(dx, (b, t, i_size), x.device())?;
        let dparams = Tensor::from_vec(dparams, self.dims.n_params(), params.device())?;
        Ok((Some(dx), Some(dparams), None))
    }
}
