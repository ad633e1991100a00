//! The fused BiLSTM: one candle custom op running both directions' input projections and whole
//! recurrences, with its own backward-through-time.
//!
//! Inputs: `x` (B, T, I), the flat parameter vector laid out as [`FusedDims`] says and a prefix
//! mask (B, T).
//! Output (B, T, 2H), forward direction first. Gate order i, f, g, o (PyTorch's).
//!
//! Per direction, one product ([`hacr_nn::sgemm`]) adds `x W_ih^T` for all time steps to the
//! bias; then, step by step, a second adds `h_{t-1} W_hh^T` and one pass activates the gates and
//! updates the state ([`crate::cell`]). Everything a step produces is written where the backward
//! pass will read it (step-major buffers), so nothing is copied. The backward pass walks the steps
//! in reverse with one product per step, `dG [W_ih | W_hh]`, giving `dx_t` and the gradient
//! reaching `h_{t-1}` together, then forms `dW_hh` and `dW_ih` with one product each over all
//! steps from a single packing of `dG^T`, writing straight into the parameter gradient.
//! The two directions run side by side on two threads. Rows past a sequence's end neither update
//! the state nor output anything, so gradients pass through them unchanged.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use hacr_nn::pool::Buf;
use hacr_nn::sgemm::{sgemm_both, sgemm_range, PackedA, PackedB, View};
use hacr_nn::storage::{slice_f32, with_f32};

use crate::cell::{lstm_row, lstm_row_backward};

/// The op's name in the errors of its operand checks.
const OP: &str = "fused bilstm";

/// Sizes of a fused BiLSTM, and the layout of its flat parameter vector:
/// `[W_ih fwd, W_ih bwd, W_hh fwd, W_hh bwd, b fwd, b bwd]`.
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

    /// Where direction `d`'s `W_ih` (4H x I, row-major) lies in the flat vector.
    pub fn w_ih(self, d: usize) -> std::ops::Range<usize> {
        let size = 4 * self.hidden * self.input;
        d * size..(d + 1) * size
    }

    /// Where direction `d`'s `W_hh` (4H x H, row-major) lies in the flat vector.
    pub fn w_hh(self, d: usize) -> std::ops::Range<usize> {
        let start = 2 * 4 * self.hidden * self.input;
        let size = 4 * self.hidden * self.hidden;
        start + d * size..start + (d + 1) * size
    }

    /// Where direction `d`'s bias (4H) lies in the flat vector.
    pub fn bias(self, d: usize) -> std::ops::Range<usize> {
        let start = 2 * 4 * self.hidden * (self.input + self.hidden);
        start + d * 4 * self.hidden..start + (d + 1) * 4 * self.hidden
    }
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

/// One direction's forward pass. Every buffer is step-major: position `p = s * B + row` holds
/// batch row `row` at step `s` (time `s` forwards, `T - 1 - s` backwards).
struct DirSaved {
    /// The inputs in step order, (T B, I).
    x: Buf,
    /// Activated gates (i, f, g, o), (T B, 4H); unspecified on padded rows.
    gates: Buf,
    /// Hidden and cell states before each step and after the last, ((T + 1) B, H) each.
    h: Buf,
    c: Buf,
}

#[derive(Clone, Copy)]
struct Shape3 {
    b: usize,
    t: usize,
    dims: FusedDims,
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

/// Forward recurrence of direction `d` over `x` (B, T, I).
fn forward_direction(
    d: usize,
    x: &[f32],
    params: &[f32],
    lengths: &[usize],
    sh: Shape3,
) -> DirSaved {
    let Shape3 { b, t, dims } = sh;
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    let (bt, bh) = (b * t, b * h);
    let mut xs = Buf::scratch(bt * i_size);
    for s in 0..t {
        let time = time_of(d, s, t);
        for row in 0..b {
            let (src, dst) = ((row * t + time) * i_size, (s * b + row) * i_size);
            xs[dst..dst + i_size].copy_from_slice(&x[src..src + i_size]);
        }
    }
    // [W_ih^T; W_hh^T] ((I + H) x 4H), packed once for all steps: each step's gates are one
    // product [x_t | h_{t-1}] [W_ih^T; W_hh^T], written where the backward pass reads them.
    let (w_ih, w_hh) = (&params[dims.w_ih(d)], &params[dims.w_hh(d)]);
    let w_t = PackedB::from_column_parts(g4, &[(w_ih, i_size, i_size), (w_hh, h, h)]);
    let bias = &params[dims.bias(d)];
    let mut gates = Buf::scratch(bt * g4);
    let mut hs = Buf::scratch((t + 1) * bh);
    let mut cs = Buf::scratch((t + 1) * bh);
    hs[..bh].fill(0.0);
    cs[..bh].fill(0.0);
    for s in 0..t {
        let time = time_of(d, s, t);
        let g_step = &mut gates[s * b * g4..(s + 1) * b * g4];
        let xh = PackedA::from_parts(
            b,
            &[
                (&xs[s * b * i_size..], i_size, i_size),
                (&hs[s * bh..], h, h),
            ],
        );
        // h_0 = 0: the first step needs only the input part.
        let ks = if s == 0 { 0..i_size } else { 0..i_size + h };
        sgemm_range(&xh, &w_t, ks, g4, g_step, g4, false);
        let (h_done, h_rest) = hs.split_at_mut((s + 1) * bh);
        let (c_done, c_rest) = cs.split_at_mut((s + 1) * bh);
        let (h_prev, h_next) = (&h_done[s * bh..], &mut h_rest[..bh]);
        let (c_prev, c_next) = (&c_done[s * bh..], &mut c_rest[..bh]);
        c_next.copy_from_slice(c_prev);
        for row in 0..b {
            let r = row * h..(row + 1) * h;
            if time >= lengths[row] {
                h_next[r.clone()].copy_from_slice(&h_prev[r]);
                continue;
            }
            lstm_row(
                &mut g_step[row * g4..(row + 1) * g4],
                bias,
                &mut c_next[r.clone()],
                &mut h_next[r],
            );
        }
    }
    DirSaved {
        x: xs,
        gates,
        h: hs,
        c: cs,
    }
}

/// Where one direction's parameter gradients go (slices of the flat gradient vector).
struct DirGrads<'a> {
    w_ih: &'a mut [f32],
    w_hh: &'a mut [f32],
    bias: &'a mut [f32],
}

/// Backward pass of direction `d`: fills `grads` and returns this direction's part of `dx`
/// (B, T, I).
fn backward_direction(
    d: usize,
    dout: &[f32],
    params: &[f32],
    lengths: &[usize],
    sh: Shape3,
    saved: &DirSaved,
    grads: DirGrads<'_>,
) -> Buf {
    let Shape3 { b, t, dims } = sh;
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    let (bt, hi) = (b * t, h + i_size);
    // [W_ih | W_hh] (4H x (I + H)): one product per step gives dx_t and dh_{t-1} together; the
    // first step (h_0 = 0, no gradient wanted) takes the dx_t columns only.
    let w_cat = packed_w_cat(d, params, dims);
    let mut dgates = Buf::scratch(bt * g4);
    let mut dx = Buf::scratch(bt * i_size);
    let mut prod = Buf::scratch(b * hi);
    let mut dh_next = Buf::zeros(b * h);
    let mut dc = Buf::zeros(b * h);
    for s in (0..t).rev() {
        let time = time_of(d, s, t);
        let dg_step = &mut dgates[s * b * g4..(s + 1) * b * g4];
        for row in 0..b {
            let dg = &mut dg_step[row * g4..(row + 1) * g4];
            if time >= lengths[row] {
                dg.fill(0.0);
                continue;
            }
            let pos = row * t + time;
            let p = s * b + row;
            lstm_row_backward(
                &saved.gates[p * g4..(p + 1) * g4],
                &saved.c[(p + b) * h..(p + b + 1) * h],
                &saved.c[p * h..(p + 1) * h],
                &dout[(pos * 2 + d) * h..(pos * 2 + d + 1) * h],
                &dh_next[row * h..(row + 1) * h],
                &mut dc[row * h..(row + 1) * h],
                dg,
            );
        }
        let dg_rows = PackedA::new(View::rows(dg_step, g4), b, g4);
        let cols = if s == 0 { i_size } else { hi };
        sgemm_range(&dg_rows, &w_cat, 0..g4, cols, &mut prod, hi, false);
        // Padded rows have dG = 0: their dx_t is zero and dh passes through unchanged.
        for row in 0..b {
            let pos = row * t + time;
            let out_row = &prod[row * hi..(row + 1) * hi];
            dx[pos * i_size..(pos + 1) * i_size].copy_from_slice(&out_row[..i_size]);
            if s > 0 && time < lengths[row] {
                dh_next[row * h..(row + 1) * h].copy_from_slice(&out_row[i_size..]);
            }
        }
    }
    weight_grads(&dgates, sh, saved, grads);
    dx
}

/// Direction `d`'s `[W_ih | W_hh]` (4H x (I + H)), packed as the right operand of the backward
/// pass's per-step product.
fn packed_w_cat(d: usize, params: &[f32], dims: FusedDims) -> PackedB {
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    let hi = h + i_size;
    let (w_hh, w_ih) = (&params[dims.w_hh(d)], &params[dims.w_ih(d)]);
    let mut w_rows = Buf::scratch(g4 * hi);
    for (j, row) in w_rows.chunks_mut(hi).enumerate() {
        row[..i_size].copy_from_slice(&w_ih[j * i_size..(j + 1) * i_size]);
        row[i_size..].copy_from_slice(&w_hh[j * h..(j + 1) * h]);
    }
    PackedB::new(View::rows(&w_rows, hi), g4, hi)
}

/// One direction's parameter gradients from its gate gradients `dgates` ((T B, 4H), step-major):
/// `dW = dG^T [h_prev | x]` over all positions, `dG^T` packed once for both products, and the
/// bias gradient, the sum of the rows of `dG`.
fn weight_grads(dgates: &[f32], sh: Shape3, saved: &DirSaved, grads: DirGrads<'_>) {
    let Shape3 { b, t, dims } = sh;
    let (h, i_size, g4) = (dims.hidden, dims.input, 4 * dims.hidden);
    let bt = b * t;
    let dg_t = PackedA::new(
        View {
            data: dgates,
            rs: 1,
            cs: g4,
        },
        g4,
        bt,
    );
    let h_prev = PackedB::new(View::rows(&saved.h[..bt * h], h), bt, h);
    // The first step's h_prev is zero: its positions (the first B) add nothing to dW_hh.
    sgemm_range(&dg_t, &h_prev, b..bt, h, grads.w_hh, h, false);
    let x_steps = PackedB::new(View::rows(&saved.x, i_size), bt, i_size);
    sgemm_both(&dg_t, &x_steps, grads.w_ih, i_size, false);
    grads.bias.fill(0.0);
    for row in dgates.chunks(g4) {
        for (acc, v) in grads.bias.iter_mut().zip(row) {
            *acc += v;
        }
    }
}

/// Runs `a` on this thread and `b` on a second one, returning both results.
///
/// A scoped thread rather than rayon: the caller is usually not a rayon worker, so `rayon::join`
/// would park it and wake two workers, and on a two-core machine any thread left spinning (candle's
/// own pool spins between ops) then takes time from the recurrence. Starting a thread costs tens of
/// microseconds, against tens of milliseconds of work per direction.
fn side_by_side<A: Send, B: Send>(
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    std::thread::scope(|scope| {
        let other = scope.spawn(b);
        let first = a();
        let second = other
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (first, second)
    })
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
        let x = slice_f32(s_x, l_x, OP, "x")?;
        let params = slice_f32(s_p, l_p, OP, "params")?;
        let mask = slice_f32(s_mask, l_mask, OP, "mask")?;
        if l_mask.shape().dims2()? != (b, t) {
            candle_core::bail!(
                "fused bilstm: mask {:?} does not match x {:?}",
                l_mask.shape(),
                l_x.shape()
            );
        }
        let lengths = lengths_of(mask, b, t)?;
        let (fwd, bwd) = side_by_side(
            || forward_direction(0, x, params, &lengths, sh),
            || forward_direction(1, x, params, &lengths, sh),
        );
        let h = self.dims.hidden;
        let mut out = vec![0f32; b * t * 2 * h];
        for (d, dir) in [&fwd, &bwd].into_iter().enumerate() {
            for s in 0..t {
                let time = time_of(d, s, t);
                for (row, &len) in lengths.iter().enumerate() {
                    if time < len {
                        let state = (s + 1) * b + row;
                        let pos = row * t + time;
                        out[(pos * 2 + d) * h..(pos * 2 + d + 1) * h]
                            .copy_from_slice(&dir.h[state * h..(state + 1) * h]);
                    }
                }
            }
        }
        if self.save {
            *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some(Saved {
                lengths,
                dirs: [fwd, bwd],
            });
        }
        Ok((CpuStorage::F32(out), Shape::from((b, t, 2 * h))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        params: &Tensor,
        _mask: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, t, i_size) = x.dims3()?;
        let sh = Shape3 {
            b,
            t,
            dims: self.dims,
        };
        let guard = self.saved.lock().unwrap_or_else(|e| e.into_inner());
        let Some(saved) = guard.as_ref() else {
            candle_core::bail!("fused bilstm: backward pass without a saved forward pass");
        };
        let dims = self.dims;
        let mut dparams = vec![0f32; dims.n_params()];
        let dx = with_f32(grad, OP, "grad", |dout| {
            with_f32(params, OP, "params", |p| {
                // Split the flat gradient into each direction's disjoint parts.
                let (w_ih, rest) = dparams.split_at_mut(dims.w_ih(1).end);
                let (w_hh, bias) = rest.split_at_mut(dims.w_hh(1).end - dims.w_ih(1).end);
                let (w_ih_f, w_ih_b) = w_ih.split_at_mut(dims.w_ih(0).len());
                let (w_hh_f, w_hh_b) = w_hh.split_at_mut(dims.w_hh(0).len());
                let (bias_f, bias_b) = bias.split_at_mut(dims.bias(0).len());
                let run = |d: usize, w_ih, w_hh, bias| {
                    let grads = DirGrads { w_ih, w_hh, bias };
                    backward_direction(d, dout, p, &saved.lengths, sh, &saved.dirs[d], grads)
                };
                let (dx_f, dx_b) = side_by_side(
                    || run(0, w_ih_f, w_hh_f, bias_f),
                    || run(1, w_ih_b, w_hh_b, bias_b),
                );
                let mut dx = dx_f.into_vec();
                for (a, v) in dx.iter_mut().zip(dx_b.iter()) {
                    *a += v;
                }
                Ok(dx)
            })
        })?;
        let dx = Tensor::from_vec(dx, (b, t, i_size), x.device())?;
        let dparams = Tensor::from_vec(dparams, dims.n_params(), params.device())?;
        Ok((Some(dx), Some(dparams), None))
    }
}
