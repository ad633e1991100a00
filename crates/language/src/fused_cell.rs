//! The fused LSTM cell: one candle custom op per step of a recurrence, for decoders whose input
//! at step t depends on `h_{t-1}` (through attention over the instruction, for one), so the
//! inputs of a sequence are not known before it runs and the whole-sequence BiLSTM op
//! ([`crate::fused_bilstm`]) cannot be used.
//!
//! [`FusedLstmCell::new`] packs the weight `[W_ih | W_hh]` (4H, I + H) once for all the steps of
//! one sequence: `W^T` for the forward products at once, `W` for the backward products lazily,
//! on the first backward step. Each [`FusedLstmCell::step`] concatenates `[x | h | c]` into one
//! (B, I + 2H) operand and runs one op on it, the weight and the bias, whose output (B, 2H) is
//! `[h' | c']`: one product ([`hacr_nn::sgemm`]) gives the gates `[x | h] W^T`, and one pass per
//! batch row adds the bias, activates them and updates the state ([`crate::cell`]). Gate order
//! i, f, g, o (PyTorch's).
//!
//! The backward pass of one step turns the gradients of `h'` and `c'` into the pre-activation
//! gate gradients `dG` (B, 4H) and the gradient of `c`, and forms `d[x | h] = dG W` with one
//! product. The weight gradient is not formed per step: that would be T products of rank B.
//! Instead every step's backward stashes its `dG` and `[x | h]` in a buffer shared by all the
//! steps of the cell, keyed by step index, and returns no weight or bias gradient. Candle's
//! backward pass visits the nodes in reverse topological order, and every later step depends on
//! the first one (through `h` and `c`), so the first step's backward runs last: it stacks the
//! stashed steps step-major and forms `dW = sum_t dG_t^T [x | h]_t` with one product of rank
//! T B, and `db` as the sum of the rows of `dG`, and returns both. A step whose output did not
//! reach the loss is never visited and simply contributes nothing. The stash is emptied when the
//! first step emits the gradients, so another backward pass over the same graph collects anew.
//!
//! Hence the rules for callers: one [`FusedLstmCell`] per sequence, every step of it continuing
//! the recurrence started by its first step (a second, independent chain of steps on the same
//! cell could be visited after the first step and lose its weight gradient), and a new cell
//! after every optimizer update, since the cell holds a packed copy of the weight.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};

use hacr_nn::pool::Buf;
use hacr_nn::sgemm::{sgemm_both, sgemm_range, PackedA, PackedB, View};
use hacr_nn::storage::{slice_f32, with_f32};

use crate::cell::{lstm_row, lstm_row_backward};

/// The op's name in the errors of its operand checks.
const OP: &str = "fused lstm cell";

/// The weights of one LSTM cell prepared for a sequence of steps.
///
/// Build one per sequence (and again after every optimizer update: it holds a packed copy of the
/// weight); see the module documentation for why and for how the weight gradient is formed.
///
/// ```
/// use candle_core::{Device, Tensor};
/// use hacr_language::{lstm_cell_composed, FusedLstmCell};
///
/// let (b, i, h) = (2, 3, 4);
/// let dev = Device::Cpu;
/// let weight = Tensor::randn(0f32, 0.3, (4 * h, i + h), &dev)?;
/// let bias = Tensor::zeros(4 * h, candle_core::DType::F32, &dev)?;
/// let cell = FusedLstmCell::new(&weight, &bias)?;
/// let x = Tensor::randn(0f32, 1.0, (b, i), &dev)?;
/// let state = Tensor::zeros((b, h), candle_core::DType::F32, &dev)?;
/// let (h1, c1) = cell.step(&x, &state, &state)?;
/// let (h_ref, _) = lstm_cell_composed(&x, &state, &state, &weight, &bias)?;
/// assert_eq!(h1.dims(), &[b, h]);
/// assert!((h1 - h_ref)?.abs()?.max_all()?.to_scalar::<f32>()? < 1e-5);
/// # let _ = c1;
/// # Ok::<(), candle_core::Error>(())
/// ```
pub struct FusedLstmCell {
    weight: Tensor,
    bias: Tensor,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for FusedLstmCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FusedLstmCell")
            .field("input", &self.shared.input)
            .field("hidden", &self.shared.hidden)
            .field("steps", &self.shared.steps.load(Ordering::Relaxed))
            .finish()
    }
}

/// What all the steps of one cell share: the packed weight and the weight-gradient stash.
struct Shared {
    input: usize,
    hidden: usize,
    /// `W^T` ((I + H) x 4H), packed once for every forward product.
    w_t: PackedB,
    /// `W` (4H x (I + H)), packed on the first backward step for all the others.
    w: OnceLock<PackedB>,
    /// Steps taken so far: the next step's index.
    steps: AtomicUsize,
    /// Whether the weight and the bias want gradients (decided once, in [`FusedLstmCell::new`]).
    grad_weight: bool,
    grad_bias: bool,
    /// The steps whose backward has run since the first step last emitted the weight gradient.
    stash: Mutex<BTreeMap<usize, Stashed>>,
}

/// One step's share of the weight gradient.
struct Stashed {
    /// Pre-activation gate gradients, (B, 4H).
    dg: Buf,
    /// The step's `[x | h]`, (B, I + H).
    xh: Buf,
}

impl FusedLstmCell {
    /// `weight` (4H, I+H) = [W_ih | W_hh] row-major, gate order i, f, g, o (PyTorch's);
    /// `bias` (4H). Packs the weight once (W^T for the forward products; W for the backward
    /// products, lazily on the first backward) for all the steps of one sequence.
    ///
    /// Fails for a weight that is not a matrix of 4H rows with at least H + 1 columns, a bias of
    /// another length, or operands that are not `f32` on the CPU.
    pub fn new(weight: &Tensor, bias: &Tensor) -> Result<FusedLstmCell> {
        let (rows, cols) = match weight.dims() {
            &[rows, cols] => (rows, cols),
            _ => candle_core::bail!(
                "{OP}: weight {:?} must be a matrix (4H, I + H)",
                weight.shape()
            ),
        };
        if rows == 0 || rows % 4 != 0 || cols <= rows / 4 {
            candle_core::bail!(
                "{OP}: weight {:?} is not (4H, I + H) for any H > 0 and I > 0",
                weight.shape()
            );
        }
        let hidden = rows / 4;
        let input = cols - hidden;
        if bias.dims() != [rows] {
            candle_core::bail!(
                "{OP}: bias {:?} is not (4H) = ({rows}) for weight {:?}",
                bias.shape(),
                weight.shape()
            );
        }
        for (t, name) in [(weight, "weight"), (bias, "bias")] {
            if t.dtype() != DType::F32 {
                candle_core::bail!("{OP}: {name} must be f32, not {:?}", t.dtype());
            }
        }
        let weight = weight.contiguous()?;
        let bias = bias.contiguous()?;
        // The columns of W^T are the rows of W.
        let w_t = with_f32(&weight, OP, "weight", |w| {
            Ok(PackedB::from_column_parts(rows, &[(w, cols, cols)]))
        })?;
        let shared = Shared {
            input,
            hidden,
            w_t,
            w: OnceLock::new(),
            steps: AtomicUsize::new(0),
            grad_weight: weight.track_op(),
            grad_bias: bias.track_op(),
            stash: Mutex::new(BTreeMap::new()),
        };
        Ok(FusedLstmCell {
            weight,
            bias,
            shared: Arc::new(shared),
        })
    }

    /// Input features I.
    pub fn input(&self) -> usize {
        self.shared.input
    }

    /// Hidden units H.
    pub fn hidden(&self) -> usize {
        self.shared.hidden
    }

    /// One step: x (B, I), h (B, H), c (B, H) -> (h', c'), both (B, H). Gradients flow to x, h,
    /// c, weight and bias.
    ///
    /// Fails, naming the operand, when the shapes do not agree with each other or with the
    /// weight, or an operand is not `f32`.
    pub fn step(&self, x: &Tensor, h: &Tensor, c: &Tensor) -> Result<(Tensor, Tensor)> {
        let (input, hidden) = (self.shared.input, self.shared.hidden);
        let (b, x_cols) = dims2_of(x, "x")?;
        let (h_rows, h_cols) = dims2_of(h, "h")?;
        if x_cols + h_cols != self.weight.dims()[1] || 4 * h_cols != self.weight.dims()[0] {
            candle_core::bail!(
                "{OP}: weight {:?} is not (4H, I + H) = ({}, {}) for x {:?} and h {:?} \
                 (the cell was built for I = {input}, H = {hidden})",
                self.weight.shape(),
                4 * h_cols,
                x_cols + h_cols,
                x.shape(),
                h.shape()
            );
        }
        if h_rows != b {
            candle_core::bail!("{OP}: h {:?} does not match x {:?}", h.shape(), x.shape());
        }
        if c.dims() != h.dims() {
            candle_core::bail!("{OP}: c {:?} does not match h {:?}", c.shape(), h.shape());
        }
        for (t, name) in [(x, "x"), (h, "h"), (c, "c")] {
            if t.dtype() != DType::F32 {
                candle_core::bail!("{OP}: {name} must be f32, not {:?}", t.dtype());
            }
        }
        let xhc = Tensor::cat(&[x, h, c], 1)?;
        let index = self.shared.steps.fetch_add(1, Ordering::Relaxed);
        let save = xhc.track_op() || self.weight.track_op() || self.bias.track_op();
        let op = CellStep {
            shared: Arc::clone(&self.shared),
            index,
            saved: Mutex::new(None),
            save,
        };
        let out = if save {
            xhc.apply_op3(&self.weight, &self.bias, op)?
        } else {
            xhc.apply_op3_no_bwd(&self.weight, &self.bias, &op)?
        };
        Ok((out.narrow(1, 0, hidden)?, out.narrow(1, hidden, hidden)?))
    }
}

fn dims2_of(t: &Tensor, name: &str) -> Result<(usize, usize)> {
    match t.dims() {
        &[rows, cols] => Ok((rows, cols)),
        _ => candle_core::bail!("{OP}: {name} {:?} must be a matrix (B, n)", t.shape()),
    }
}

/// The same function from candle's own ops (the reference the tests compare against).
pub fn lstm_cell_composed(
    x: &Tensor,
    h: &Tensor,
    c: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
) -> Result<(Tensor, Tensor)> {
    let hidden = h.dim(1)?;
    let xh = Tensor::cat(&[x, h], 1)?;
    let gates = xh.matmul(&weight.t()?)?.broadcast_add(bias)?;
    let sigmoid = |t: Tensor| (t.neg()?.exp()? + 1.0)?.recip();
    let i = sigmoid(gates.narrow(1, 0, hidden)?)?;
    let f = sigmoid(gates.narrow(1, hidden, hidden)?)?;
    let g = gates.narrow(1, 2 * hidden, hidden)?.tanh()?;
    let o = sigmoid(gates.narrow(1, 3 * hidden, hidden)?)?;
    let c_new = ((f * c)? + (i * g)?)?;
    let h_new = (o * c_new.tanh()?)?;
    Ok((h_new, c_new))
}

/// One step of one cell, as a candle op on `([x | h | c], weight, bias)`.
struct CellStep {
    shared: Arc<Shared>,
    /// This step's position in the sequence (0 for the first step).
    index: usize,
    /// Keep what the backward pass needs (only when a gradient can be asked for).
    save: bool,
    /// The activated gates (i, f, g, o), (B, 4H). The rest of what the backward pass reads
    /// (`[x | h]`, `c` and `c'`) is in the operand and the output candle hands to it.
    saved: Mutex<Option<Buf>>,
}

impl CustomOp3 for CellStep {
    fn name(&self) -> &'static str {
        "fused-lstm-cell"
    }

    fn cpu_fwd(
        &self,
        s_xhc: &CpuStorage,
        l_xhc: &Layout,
        _s_w: &CpuStorage,
        _l_w: &Layout,
        s_bias: &CpuStorage,
        l_bias: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (input, h) = (self.shared.input, self.shared.hidden);
        let (g4, xh_len, xhc_len) = (4 * h, input + h, input + 2 * h);
        let (b, cols) = l_xhc.shape().dims2()?;
        if cols != xhc_len {
            candle_core::bail!(
                "{OP}: [x | h | c] {:?} is not (B, I + 2H) for I = {input}, H = {h}",
                l_xhc.shape()
            );
        }
        let xhc = slice_f32(s_xhc, l_xhc, OP, "[x | h | c]")?;
        let bias = slice_f32(s_bias, l_bias, OP, "bias")?;
        // The weight operand is only there for the gradient: the packed copy is used instead.
        let mut gates = Buf::scratch(b * g4);
        let xh = PackedA::new(View::rows(xhc, xhc_len), b, xh_len);
        sgemm_both(&xh, &self.shared.w_t, &mut gates, g4, false);
        let mut out = vec![0f32; b * 2 * h];
        for (row, (out_row, g_row)) in out.chunks_mut(2 * h).zip(gates.chunks_mut(g4)).enumerate() {
            let (h_out, c_out) = out_row.split_at_mut(h);
            c_out.copy_from_slice(&xhc[row * xhc_len + xh_len..(row + 1) * xhc_len]);
            lstm_row(g_row, bias, c_out, h_out);
        }
        if self.save {
            *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some(gates);
        }
        Ok((CpuStorage::F32(out), Shape::from((b, 2 * h))))
    }

    fn bwd(
        &self,
        xhc: &Tensor,
        weight: &Tensor,
        _bias: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let shared = &*self.shared;
        let (input, h) = (shared.input, shared.hidden);
        let (g4, xh_len, xhc_len) = (4 * h, input + h, input + 2 * h);
        let (b, _) = xhc.dims2()?;
        let guard = self.saved.lock().unwrap_or_else(|e| e.into_inner());
        let Some(gates) = guard.as_ref() else {
            candle_core::bail!("{OP}: backward pass without a saved forward pass");
        };
        let w = shared.packed_w(weight)?;
        let stash = shared.grad_weight || shared.grad_bias;
        let mut dg = Buf::scratch(b * g4);
        let mut dxhc = vec![0f32; b * xhc_len];
        let mut xh_copy = stash.then(|| Buf::scratch(b * xh_len));
        let dh_next = Buf::zeros(h);
        with_f32(xhc, OP, "[x | h | c]", |xhc| {
            with_f32(res, OP, "output", |out| {
                with_f32(grad, OP, "grad", |grad| {
                    for row in 0..b {
                        let (o, d) = (row * 2 * h, row * xhc_len);
                        // dc starts as the gradient of c' and ends as that of c.
                        let dc = &mut dxhc[d + xh_len..d + xhc_len];
                        dc.copy_from_slice(&grad[o + h..o + 2 * h]);
                        lstm_row_backward(
                            &gates[row * g4..(row + 1) * g4],
                            &out[o + h..o + 2 * h],
                            &xhc[d + xh_len..d + xhc_len],
                            &grad[o..o + h],
                            &dh_next,
                            dc,
                            &mut dg[row * g4..(row + 1) * g4],
                        );
                        if let Some(xh) = xh_copy.as_mut() {
                            xh[row * xh_len..(row + 1) * xh_len]
                                .copy_from_slice(&xhc[d..d + xh_len]);
                        }
                    }
                    Ok(())
                })
            })
        })?;
        drop(guard);
        // d[x | h] = dG W, written into the first I + H columns of each row of d[x | h | c].
        let dg_rows = PackedA::new(View::rows(&dg, g4), b, g4);
        sgemm_range(&dg_rows, w, 0..g4, xh_len, &mut dxhc, xhc_len, false);
        drop(dg_rows);
        let dxhc = Tensor::from_vec(dxhc, (b, xhc_len), xhc.device())?;
        let Some(xh) = xh_copy else {
            return Ok((Some(dxhc), None, None));
        };
        let mut steps = shared.stash.lock().unwrap_or_else(|e| e.into_inner());
        steps.insert(self.index, Stashed { dg, xh });
        if self.index != 0 {
            return Ok((Some(dxhc), None, None));
        }
        // The first step runs last: every stashed step is in, and the next pass starts afresh.
        let steps = std::mem::take(&mut *steps);
        let (dw, db) = shared.weight_grads(&steps);
        let dw = match dw {
            Some(dw) => Some(Tensor::from_vec(dw, (g4, xh_len), weight.device())?),
            None => None,
        };
        let db = match db {
            Some(db) => Some(Tensor::from_vec(db, g4, weight.device())?),
            None => None,
        };
        Ok((Some(dxhc), dw, db))
    }
}

impl Shared {
    /// `W` (4H x (I + H)) packed for the backward products, packing it on the first call.
    fn packed_w(&self, weight: &Tensor) -> Result<&PackedB> {
        if let Some(w) = self.w.get() {
            return Ok(w);
        }
        let (g4, xh_len) = (4 * self.hidden, self.input + self.hidden);
        let packed = with_f32(weight, OP, "weight", |w| {
            Ok(PackedB::new(View::rows(w, xh_len), g4, xh_len))
        })?;
        // Another thread may have packed it meanwhile; both copies hold the same values.
        let _ = self.w.set(packed);
        Ok(self.w.get().expect("set just above"))
    }

    /// `dW = sum_t dG_t^T [x | h]_t` by one product over all stashed steps stacked step-major,
    /// and `db = sum_t sum_rows dG_t`, each only when wanted.
    fn weight_grads(
        &self,
        steps: &BTreeMap<usize, Stashed>,
    ) -> (Option<Vec<f32>>, Option<Vec<f32>>) {
        let (g4, xh_len) = (4 * self.hidden, self.input + self.hidden);
        let rows: usize = steps.values().map(|s| s.dg.len() / g4).sum();
        let mut dg_all = Buf::scratch(rows * g4);
        let mut xh_all = Buf::scratch(rows * xh_len);
        let mut at = 0;
        for s in steps.values() {
            let n = s.dg.len() / g4;
            dg_all[at * g4..(at + n) * g4].copy_from_slice(&s.dg);
            xh_all[at * xh_len..(at + n) * xh_len].copy_from_slice(&s.xh);
            at += n;
        }
        let dw = self.grad_weight.then(|| {
            let mut dw = vec![0f32; g4 * xh_len];
            // dG^T (4H x T B): a transposed view of the stacked rows.
            let dg_t = PackedA::new(
                View {
                    data: &dg_all,
                    rs: 1,
                    cs: g4,
                },
                g4,
                rows,
            );
            let xh = PackedB::new(View::rows(&xh_all, xh_len), rows, xh_len);
            sgemm_both(&dg_t, &xh, &mut dw, xh_len, false);
            dw
        });
        let db = self.grad_bias.then(|| {
            let mut db = vec![0f32; g4];
            for row in dg_all.chunks(g4) {
                for (acc, v) in db.iter_mut().zip(row) {
                    *acc += v;
                }
            }
            db
        });
        (dw, db)
    }
}
