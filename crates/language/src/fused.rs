//! The fused BiLSTM recurrence: a candle custom op with its own backward-through-time.
//!
//! Inputs: the input-gate pre-activations of both directions `gx` (B, T, 8H) (forward
//! direction in `0..4H`, backward in `4H..8H`, gate order i, f, g, o, biases included), the
//! recurrent weights `w_hh` (2, 4H, H) and a prefix mask (B, T). Output (B, T, 2H).
//!
//! Per direction and time step, one `gemm` adds `h_{t-1} W_hh^T` to the step's gate rows, then
//! the gates are activated in place. The forward pass keeps the activated gates and the cell
//! states; the backward pass walks time in reverse with one `gemm` per step for the gradient
//! that flows to `h_{t-1}`, and computes `dW_hh` afterwards as a single `gemm` over all steps.
//! The two directions run side by side on rayon. Rows past a sequence's end neither update the
//! state nor output anything, so gradients pass through them unchanged.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use gemm::Parallelism;

/// The recurrence of both directions; see the module documentation for shapes.
pub fn fused_recurrence(gx: &Tensor, w_hh: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let (_, _, g8) = gx.dims3()?;
    let (two, g4, hidden) = w_hh.dims3()?;
    if two != 2 || g4 != 4 * hidden || g8 != 8 * hidden {
        candle_core::bail!("fused bilstm: gx {:?} and w_hh {:?} do not fit", gx.dims(), w_hh.dims());
    }
    let gx = gx.contiguous()?;
    let w_hh = w_hh.contiguous()?;
    if gx.track_op() || w_hh.track_op() {
        gx.apply_op3(&w_hh, mask, FusedBiLstm { hidden, save: true, saved: Mutex::new(None) })
    } else {
        gx.apply_op3_no_bwd(&w_hh, mask, &FusedBiLstm { hidden, save: false, saved: Mutex::new(None) })
    }
}

struct FusedBiLstm {
    hidden: usize,
    /// Keep what the backward pass needs (only when a gradient will be asked for).
    save: bool,
    saved: Mutex<Option<Saved>>,
}

/// What the backward pass needs, indexed by processing step `s` (time `t` = `s` forward, `T-1-s`
/// backward), then batch row, then unit.
struct Saved {
    lengths: Vec<usize>,
    dirs: [DirSaved; 2],
}

#[derive(Default)]
struct DirSaved {
    /// Activated gates (i, f, g, o), (T, B, 4H); zero on padded rows.
    gates: Vec<f32>,
    /// Cell state after the step, (T, B, H).
    c: Vec<f32>,
    /// Hidden and cell state before the step, (T, B, H) each.
    h_prev: Vec<f32>,
    c_prev: Vec<f32>,
}

struct Dims {
    b: usize,
    t: usize,
    h: usize,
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
    for row in mask.chunks(t).take(b) {
        let len = row.iter().take_while(|&&m| m != 0.0).count();
        if row[len..].iter().any(|&m| m != 0.0) {
            candle_core::bail!("fused bilstm: the mask must be a prefix of ones in every row");
        }
        lengths.push(len);
    }
    Ok(lengths)
}

fn parallelism() -> Parallelism {
    let threads = rayon::current_num_threads();
    if threads > 2 {
        Parallelism::Rayon(threads / 2)
    } else {
        Parallelism::None
    }
}

/// `dst (m x n) = [dst +] lhs (m x k) * rhs (k x n)`, each operand given by its slice and its
/// row and column strides. Bounds are checked before the unsafe call.
#[allow(clippy::too_many_arguments)]
fn matmul(
    (m, n, k): (usize, usize, usize),
    dst: &mut [f32],
    (dst_rs, dst_cs): (usize, usize),
    lhs: &[f32],
    (lhs_rs, lhs_cs): (usize, usize),
    rhs: &[f32],
    (rhs_rs, rhs_cs): (usize, usize),
    accumulate: bool,
) {
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs;
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    assert!(last(m, n, dst_rs, dst_cs) < dst.len(), "matmul: dst too small");
    assert!(last(m, k, lhs_rs, lhs_cs) < lhs.len(), "matmul: lhs too small");
    assert!(last(k, n, rhs_rs, rhs_cs) < rhs.len(), "matmul: rhs too small");
    // SAFETY: every index the kernel touches is below the last index checked above, and `dst`
    // is an exclusive borrow that does not alias `lhs` or `rhs`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            dst_cs as isize,
            dst_rs as isize,
            accumulate,
            lhs.as_ptr(),
            lhs_cs as isize,
            lhs_rs as isize,
            rhs.as_ptr(),
            rhs_cs as isize,
            rhs_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism(),
        );
    }
}

#[inline]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn time_of(d: usize, s: usize, t: usize) -> usize {
    if d == 0 {
        s
    } else {
        t - 1 - s
    }
}

/// Forward recurrence of direction `d`; returns its output (B, T, H) and what backward needs.
fn forward_direction(d: usize, gx: &[f32], w_hh: &[f32], lengths: &[usize], dims: &Dims, save: bool) -> (Vec<f32>, DirSaved) {
    let Dims { b, t, h } = *dims;
    let g4 = 4 * h;
    let w = &w_hh[d * g4 * h..(d + 1) * g4 * h];
    let mut out = vec![0f32; b * t * h];
    let mut hs = vec![0f32; b * h];
    let mut cs = vec![0f32; b * h];
    let mut gates = vec![0f32; b * g4];
    let mut saved = DirSaved::default();
    if save {
        saved.gates = vec![0f32; t * b * g4];
        saved.c = vec![0f32; t * b * h];
        saved.h_prev = vec![0f32; t * b * h];
        saved.c_prev = vec![0f32; t * b * h];
    }
    for s in 0..t {
        let time = time_of(d, s, t);
        for row in 0..b {
            let src = (row * t + time) * 8 * h + d * g4;
            gates[row * g4..(row + 1) * g4].copy_from_slice(&gx[src..src + g4]);
        }
        if s > 0 {
            // gates += h W_hh^T: W_hh is (4H, H) row-major, so W_hh^T has strides (1, H).
            matmul((b, g4, h), &mut gates, (g4, 1), &hs, (h, 1), w, (1, h), true);
        }
        if save {
            saved.h_prev[s * b * h..(s + 1) * b * h].copy_from_slice(&hs);
            saved.c_prev[s * b * h..(s + 1) * b * h].copy_from_slice(&cs);
        }
        for row in 0..b {
            let g = &mut gates[row * g4..(row + 1) * g4];
            if time >= lengths[row] {
                g.fill(0.0);
                continue;
            }
            let (gi, rest) = g.split_at_mut(h);
            let (gf, rest) = rest.split_at_mut(h);
            let (gg, go) = rest.split_at_mut(h);
            let c_row = &mut cs[row * h..(row + 1) * h];
            let h_row = &mut hs[row * h..(row + 1) * h];
            let out_row = &mut out[(row * t + time) * h..(row * t + time + 1) * h];
            for k in 0..h {
                let i = sigmoid(gi[k]);
                let f = sigmoid(gf[k]);
                let g_ = gg[k].tanh();
                let o = sigmoid(go[k]);
                gi[k] = i;
                gf[k] = f;
                gg[k] = g_;
                go[k] = o;
                let c = f * c_row[k] + i * g_;
                c_row[k] = c;
                let hv = o * c.tanh();
                h_row[k] = hv;
                out_row[k] = hv;
            }
        }
        if save {
            saved.gates[s * b * g4..(s + 1) * b * g4].copy_from_slice(&gates);
            saved.c[s * b * h..(s + 1) * b * h].copy_from_slice(&cs);
        }
    }
    (out, saved)
}

/// Backward recurrence of direction `d`: returns d(gx) for this direction as (T, B, 4H) by step,
/// and dW_hh (4H, H).
fn backward_direction(d: usize, dout: &[f32], w_hh: &[f32], lengths: &[usize], dims: &Dims, saved: &DirSaved) -> (Vec<f32>, Vec<f32>) {
    let Dims { b, t, h } = *dims;
    let g4 = 4 * h;
    let w = &w_hh[d * g4 * h..(d + 1) * g4 * h];
    let mut dgates = vec![0f32; t * b * g4];
    let mut dh_next = vec![0f32; b * h];
    let mut dc_next = vec![0f32; b * h];
    let mut dh_prev = vec![0f32; b * h];
    for s in (0..t).rev() {
        let time = time_of(d, s, t);
        let dg_step = &mut dgates[s * b * g4..(s + 1) * b * g4];
        for row in 0..b {
            if time >= lengths[row] {
                continue;
            }
            let base = s * b + row;
            let gates = &saved.gates[base * g4..(base + 1) * g4];
            let c = &saved.c[base * h..(base + 1) * h];
            let c_prev = &saved.c_prev[base * h..(base + 1) * h];
            let dout_row = &dout[((row * t + time) * 2 + d) * h..((row * t + time) * 2 + d + 1) * h];
            let dg = &mut dg_step[row * g4..(row + 1) * g4];
            let dh_row = &dh_next[row * h..(row + 1) * h];
            let dc_row = &mut dc_next[row * h..(row + 1) * h];
            for k in 0..h {
                let (i, f, g_, o) = (gates[k], gates[h + k], gates[2 * h + k], gates[3 * h + k]);
                let dh = dout_row[k] + dh_row[k];
                let tc = c[k].tanh();
                let dc = dc_row[k] + dh * o * (1.0 - tc * tc);
                dg[k] = dc * g_ * i * (1.0 - i);
                dg[h + k] = dc * c_prev[k] * f * (1.0 - f);
                dg[2 * h + k] = dc * i * (1.0 - g_ * g_);
                dg[3 * h + k] = dh * tc * o * (1.0 - o);
                dc_row[k] = dc * f;
            }
        }
        if s == 0 {
            break;
        }
        // dh_{t-1} = dG W_hh for rows that ran this step; padded rows pass dh through.
        matmul((b, h, g4), &mut dh_prev, (h, 1), dg_step, (g4, 1), w, (h, 1), false);
        for row in 0..b {
            if time < lengths[row] {
                dh_next[row * h..(row + 1) * h].copy_from_slice(&dh_prev[row * h..(row + 1) * h]);
            }
        }
    }
    // dW_hh = sum over steps of dG_s^T h_{s-1}: one (4H x TB) * (TB x H) product.
    let mut dw = vec![0f32; g4 * h];
    matmul((g4, h, t * b), &mut dw, (h, 1), &dgates, (1, g4), &saved.h_prev, (h, 1), false);
    (dgates, dw)
}

impl FusedBiLstm {
    fn dims(&self, l_gx: &Layout) -> Result<Dims> {
        let (b, t, _) = l_gx.shape().dims3()?;
        Ok(Dims { b, t, h: self.hidden })
    }
}

impl CustomOp3 for FusedBiLstm {
    fn name(&self) -> &'static str {
        "fused-bilstm"
    }

    fn cpu_fwd(
        &self,
        s_gx: &CpuStorage,
        l_gx: &Layout,
        s_w: &CpuStorage,
        l_w: &Layout,
        s_mask: &CpuStorage,
        l_mask: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let dims = self.dims(l_gx)?;
        let gx = slice_f32(s_gx, l_gx, "gx")?;
        let w = slice_f32(s_w, l_w, "w_hh")?;
        let mask = slice_f32(s_mask, l_mask, "mask")?;
        if l_mask.shape().dims2()? != (dims.b, dims.t) {
            candle_core::bail!("fused bilstm: mask {:?} does not match gx {:?}", l_mask.shape(), l_gx.shape());
        }
        let lengths = lengths_of(mask, dims.b, dims.t)?;
        let save = self.save;
        let ((out_f, saved_f), (out_b, saved_b)) = rayon::join(
            || forward_direction(0, gx, w, &lengths, &dims, save),
            || forward_direction(1, gx, w, &lengths, &dims, save),
        );
        let Dims { b, t, h } = dims;
        let mut out = vec![0f32; b * t * 2 * h];
        for (pos, chunk) in out.chunks_mut(2 * h).enumerate() {
            chunk[..h].copy_from_slice(&out_f[pos * h..(pos + 1) * h]);
            chunk[h..].copy_from_slice(&out_b[pos * h..(pos + 1) * h]);
        }
        if save {
            *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some(Saved { lengths, dirs: [saved_f, saved_b] });
        }
        Ok((CpuStorage::F32(out), Shape::from((b, t, 2 * h))))
    }

    fn bwd(&self, gx: &Tensor, w_hh: &Tensor, mask: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, t, _) = gx.dims3()?;
        let dims = Dims { b, t, h: self.hidden };
        let h = self.hidden;
        let mut guard = self.saved.lock().unwrap_or_else(|e| e.into_inner());
        if guard.is_none() {
            // The forward pass ran without saving (or its state was consumed): recompute it.
            let gx_v = gx.flatten_all()?.to_vec1::<f32>()?;
            let w_v = w_hh.flatten_all()?.to_vec1::<f32>()?;
            let lengths = lengths_of(&mask.flatten_all()?.to_vec1::<f32>()?, b, t)?;
            let (_, saved_f) = forward_direction(0, &gx_v, &w_v, &lengths, &dims, true);
            let (_, saved_b) = forward_direction(1, &gx_v, &w_v, &lengths, &dims, true);
            *guard = Some(Saved { lengths, dirs: [saved_f, saved_b] });
        }
        let saved = guard.as_ref().expect("saved state was just filled");
        let dout = grad.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let w = w_hh.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let ((dg_f, dw_f), (dg_b, dw_b)) = rayon::join(
            || backward_direction(0, &dout, &w, &saved.lengths, &dims, &saved.dirs[0]),
            || backward_direction(1, &dout, &w, &saved.lengths, &dims, &saved.dirs[1]),
        );
        let g4 = 4 * h;
        let mut dgx = vec![0f32; b * t * 2 * g4];
        for (d, dg) in [&dg_f, &dg_b].into_iter().enumerate() {
            for s in 0..t {
                let time = time_of(d, s, t);
                for row in 0..b {
                    let dst = (row * t + time) * 2 * g4 + d * g4;
                    dgx[dst..dst + g4].copy_from_slice(&dg[(s * b + row) * g4..(s * b + row + 1) * g4]);
                }
            }
        }
        let mut dw = dw_f;
        dw.extend_from_slice(&dw_b);
        let dgx = Tensor::from_vec(dgx, (b, t, 2 * g4), gx.device())?;
        let dw = Tensor::from_vec(dw, (2, g4, h), w_hh.device())?;
        Ok((Some(dgx), Some(dw), None))
    }
}
