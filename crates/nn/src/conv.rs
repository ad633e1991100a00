//! A 2-D convolution as a candle custom op: im2col and one `gemm` product per frame forward,
//! and two products and a col2im backward, frames in parallel. candle's own conv2d backward is
//! several times slower on the CPU (about 2 s for a segmenter step that this op does in a
//! fraction of it; see the bench).

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Storage, Tensor};
use candle_nn::VarBuilder;
use gemm::Parallelism;
use rayon::prelude::*;

use crate::storage::slice_f32;

/// Kernel size, stride, dilation and zero padding of a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Kernel side.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Dilation.
    pub dilation: usize,
    /// Zero padding on each side.
    pub pad: usize,
}

impl ConvGeometry {
    /// The output side of an input side `n`.
    pub fn out_side(&self, n: usize) -> usize {
        (n + 2 * self.pad - self.dilation * (self.k - 1) - 1) / self.stride + 1
    }

    /// The output columns `lo..hi` whose input column for kernel column `kx` lies inside a
    /// frame `w` wide, and that input column's offset (`ix = ox * stride + offset`).
    fn valid_columns(&self, kx: usize, w: usize, wo: usize) -> (usize, usize, isize) {
        let offset = (kx * self.dilation) as isize - self.pad as isize;
        let lo = if offset < 0 {
            (offset.unsigned_abs()).div_ceil(self.stride).min(wo)
        } else {
            0
        };
        let last = w as isize - 1 - offset;
        let hi = if last < 0 {
            lo
        } else {
            (last as usize / self.stride + 1).min(wo).max(lo)
        };
        (lo, hi, offset)
    }

    /// Fills `cols` (C*k*k rows, Ho*Wo columns) from one frame `x` (C, H, W). With a stride
    /// above 1, each row of the frame is first split into its `stride` phases (columns
    /// `p, p + stride, ...`) in `phases`, so that every kernel tap copies contiguous runs.
    fn im2col(
        &self,
        x: &[f32],
        (c, h, w): (usize, usize, usize),
        cols: &mut [f32],
        phases: &mut Vec<f32>,
    ) {
        let (ho, wo) = (self.out_side(h), self.out_side(w));
        let (kk, s) = (self.k * self.k, self.stride);
        // Phase p of row r starts at (r * s + p) * pw: `pw` columns per phase.
        let pw = w.div_ceil(s);
        let src_of: &[f32] = if s == 1 {
            x
        } else {
            phases.clear();
            phases.resize(c * h * s * pw, 0.0);
            for (r, row) in x.chunks_exact(w).enumerate() {
                if s == 2 {
                    // The common stride, in pairs the compiler can vectorise.
                    let (even, odd) = phases[r * 2 * pw..(r + 1) * 2 * pw].split_at_mut(pw);
                    for ((e, o), pair) in
                        even.iter_mut().zip(odd.iter_mut()).zip(row.chunks_exact(2))
                    {
                        *e = pair[0];
                        *o = pair[1];
                    }
                    if w % 2 == 1 {
                        even[pw - 1] = row[w - 1];
                    }
                    continue;
                }
                for p in 0..s {
                    let out = &mut phases[(r * s + p) * pw..(r * s + p + 1) * pw];
                    for (o, &v) in out.iter_mut().zip(row[p..].iter().step_by(s)) {
                        *o = v;
                    }
                }
            }
            phases
        };
        for ch in 0..c {
            for ky in 0..self.k {
                for kx in 0..self.k {
                    let row = (ch * kk + ky * self.k + kx) * ho * wo;
                    let (lo, hi, offset) = self.valid_columns(kx, w, wo);
                    // Input column of output column ox: ox * s + offset, in phase p at j.
                    let first = lo as isize * s as isize + offset;
                    let (p, j) = (first as usize % s, first as usize / s);
                    for oy in 0..ho {
                        let iy = (oy * s + ky * self.dilation) as isize - self.pad as isize;
                        let dst = &mut cols[row + oy * wo..row + (oy + 1) * wo];
                        if iy < 0 || iy >= h as isize || lo == hi {
                            dst.fill(0.0);
                            continue;
                        }
                        let r = ch * h + iy as usize;
                        let src = &src_of[(r * s + p) * pw + j..];
                        dst[..lo].fill(0.0);
                        dst[hi..].fill(0.0);
                        dst[lo..hi].copy_from_slice(&src[..hi - lo]);
                    }
                }
            }
        }
    }

    /// Adds `cols` back into the frame gradient `dx` (C, H, W): the transpose of `im2col`.
    fn col2im(&self, cols: &[f32], (c, h, w): (usize, usize, usize), dx: &mut [f32]) {
        let (ho, wo) = (self.out_side(h), self.out_side(w));
        let kk = self.k * self.k;
        for ch in 0..c {
            for ky in 0..self.k {
                for kx in 0..self.k {
                    let row = (ch * kk + ky * self.k + kx) * ho * wo;
                    let (lo, hi, offset) = self.valid_columns(kx, w, wo);
                    for oy in 0..ho {
                        let iy =
                            (oy * self.stride + ky * self.dilation) as isize - self.pad as isize;
                        if iy < 0 || iy >= h as isize {
                            continue;
                        }
                        let dst = &mut dx[ch * h * w + iy as usize * w..][..w];
                        let first = (lo as isize * self.stride as isize + offset) as usize;
                        let src = &cols[row + oy * wo + lo..row + oy * wo + hi];
                        for (d, &v) in dst[first..].iter_mut().step_by(self.stride).zip(src) {
                            *d += v;
                        }
                    }
                }
            }
        }
    }
}

/// `C (m x n) = A (m x k) B (k x n)` (or `+=` with `accumulate`) for row-major slices, with
/// `A` or `B` read transposed when asked.
#[allow(clippy::too_many_arguments)]
fn matmul(
    (m, n, k): (usize, usize, usize),
    a: &[f32],
    a_transposed: bool,
    b: &[f32],
    b_transposed: bool,
    c: &mut [f32],
    accumulate: bool,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    let (a_rs, a_cs) = if a_transposed { (1, m) } else { (k, 1) };
    let (b_rs, b_cs) = if b_transposed { (1, k) } else { (n, 1) };
    // SAFETY: the asserts above keep every index gemm reads or writes inside the slices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

fn to_vec(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// The op: (input (B, C, H, W), weight (O, C*k*k), bias (O)) -> (B, O, Ho, Wo), with a ReLU
/// after the bias when `relu`.
#[derive(Debug, Clone, Copy)]
struct ConvOp {
    geometry: ConvGeometry,
    relu: bool,
}

impl ConvOp {
    fn plain(&self) -> bool {
        let g = self.geometry;
        g.k == 1 && g.stride == 1 && g.pad == 0
    }
}

impl CustomOp3 for ConvOp {
    fn name(&self) -> &'static str {
        "im2col-conv2d"
    }

    fn cpu_fwd(
        &self,
        s_x: &CpuStorage,
        l_x: &Layout,
        s_w: &CpuStorage,
        l_w: &Layout,
        s_b: &CpuStorage,
        l_b: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let g = self.geometry;
        let (b, c, h, w) = l_x.shape().dims4()?;
        let (o, ckk) = l_w.shape().dims2()?;
        if ckk != c * g.k * g.k || l_b.shape().dims1()? != o {
            candle_core::bail!(
                "conv: weight {:?} and bias {:?} do not fit input {:?}",
                l_w.shape(),
                l_b.shape(),
                l_x.shape()
            );
        }
        let x = slice_f32(s_x, l_x, "conv", "input")?;
        let wt = slice_f32(s_w, l_w, "conv", "weight")?;
        let bias = slice_f32(s_b, l_b, "conv", "bias")?;
        let (ho, wo) = (g.out_side(h), g.out_side(w));
        let n = ho * wo;
        let mut out = vec![0f32; b * o * n];
        let relu = self.relu;
        out.par_chunks_mut(o * n).enumerate().for_each(|(i, y)| {
            let xi = &x[i * c * h * w..(i + 1) * c * h * w];
            conv_frame(
                xi,
                (c, h, w),
                wt,
                bias,
                g,
                relu,
                y,
                &mut ConvScratch::default(),
            );
        });
        Ok((CpuStorage::F32(out), Shape::from((b, o, ho, wo))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weight: &Tensor,
        _bias: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = self.geometry;
        let (b, c, h, w) = x.dims4()?;
        let (o, ckk) = weight.dims2()?;
        let (xs, ws, mut dy) = (to_vec(x)?, to_vec(weight)?, to_vec(grad)?);
        if self.relu {
            let out = to_vec(res)?;
            dy.par_iter_mut().zip(&out).for_each(|(d, &y)| {
                if y <= 0.0 {
                    *d = 0.0;
                }
            });
        }
        let (ho, wo) = (g.out_side(h), g.out_side(w));
        let n = ho * wo;
        let mut dx = vec![0f32; b * c * h * w];
        let partial: Vec<(Vec<f32>, Vec<f32>)> = dx
            .par_chunks_mut(c * h * w)
            .enumerate()
            .map(|(i, dxi)| {
                let xi = &xs[i * c * h * w..(i + 1) * c * h * w];
                let dyi = &dy[i * o * n..(i + 1) * o * n];
                let db: Vec<f32> = dyi.chunks(n).map(|r| r.iter().sum()).collect();
                let mut dw = vec![0f32; o * ckk];
                if self.plain() {
                    // dW_i = dY_i (O x N) x_iᵀ (N x C); dx_i = Wᵀ (C x O) dY_i (O x N).
                    matmul((o, ckk, n), dyi, false, xi, true, &mut dw, false);
                    matmul((ckk, n, o), &ws, true, dyi, false, dxi, false);
                } else {
                    // The same through the columns, which then go back into the frame.
                    let mut cols = vec![0f32; ckk * n];
                    g.im2col(xi, (c, h, w), &mut cols, &mut Vec::new());
                    matmul((o, ckk, n), dyi, false, &cols, true, &mut dw, false);
                    matmul((ckk, n, o), &ws, true, dyi, false, &mut cols, false);
                    g.col2im(&cols, (c, h, w), dxi);
                }
                (dw, db)
            })
            .collect();
        let mut dw = vec![0f32; o * ckk];
        let mut db = vec![0f32; o];
        for (pw, pb) in &partial {
            dw.iter_mut().zip(pw).for_each(|(a, v)| *a += v);
            db.iter_mut().zip(pb).for_each(|(a, v)| *a += v);
        }
        let device = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (b, c, h, w), device)?),
            Some(Tensor::from_vec(dw, (o, ckk), device)?),
            Some(Tensor::from_vec(db, o, device)?),
        ))
    }
}

/// Scratch space of [`conv_frame`]: the columns and the phases of a strided frame, grown as
/// needed, so a caller looping over frames allocates them once.
#[derive(Debug, Default)]
pub struct ConvScratch {
    cols: Vec<f32>,
    phases: Vec<f32>,
}

/// One frame of [`conv2d`]'s forward pass: `y` (O, Ho*Wo) = `weight` (O, C*k*k) times the
/// columns of `x` (C, H, W), plus `bias` (O), through a ReLU when `relu`.
#[allow(clippy::too_many_arguments)]
pub fn conv_frame(
    x: &[f32],
    (c, h, w): (usize, usize, usize),
    weight: &[f32],
    bias: &[f32],
    geometry: ConvGeometry,
    relu: bool,
    y: &mut [f32],
    scratch: &mut ConvScratch,
) {
    let g = geometry;
    let (o, ckk) = (bias.len(), c * g.k * g.k);
    let n = g.out_side(h) * g.out_side(w);
    for (row, &bo) in y[..o * n].chunks_mut(n).zip(bias) {
        row.fill(bo);
    }
    if g.k == 1 && g.stride == 1 && g.pad == 0 {
        matmul((o, n, ckk), weight, false, x, false, y, true);
    } else {
        // im2col writes every element it is given.
        let ConvScratch { cols, phases } = scratch;
        cols.resize(ckk * n, 0.0);
        g.im2col(x, (c, h, w), &mut cols[..ckk * n], phases);
        matmul((o, n, ckk), weight, false, &cols[..ckk * n], false, y, true);
    }
    if relu {
        for v in y[..o * n].iter_mut() {
            *v = v.max(0.0);
        }
    }
}

/// Convolves `x` (B, C, H, W) with `weight` (O, C*k*k) (input channel slowest, then kernel row,
/// then kernel column), adds `bias` (O) and applies a ReLU when `relu`.
pub fn conv2d(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    geometry: ConvGeometry,
    relu: bool,
) -> Result<Tensor> {
    let x = x.contiguous()?;
    if !matches!(&*x.storage_and_layout().0, Storage::Cpu(_)) {
        candle_core::bail!("conv: only the CPU is supported");
    }
    x.apply_op3(
        &weight.contiguous()?,
        &bias.contiguous()?,
        ConvOp { geometry, relu },
    )
}

/// The op: nearest-neighbour doubling of (B, C, h, w) cropped to (B, C, H, W).
#[derive(Debug, Clone, Copy)]
struct Upsample2 {
    h: usize,
    w: usize,
}

impl candle_core::CustomOp1 for Upsample2 {
    fn name(&self) -> &'static str {
        "upsample2-crop"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (b, c, h0, w0) = l.shape().dims4()?;
        let (h, w) = (self.h, self.w);
        if h > 2 * h0 || w > 2 * w0 {
            candle_core::bail!("upsample: {h0}x{w0} doubled cannot cover {h}x{w}");
        }
        let x = slice_f32(s, l, "upsample", "input")?;
        let mut out = vec![0f32; b * c * h * w];
        out.par_chunks_mut(h * w)
            .enumerate()
            .for_each(|(plane, y)| {
                let src = &x[plane * h0 * w0..(plane + 1) * h0 * w0];
                for r in 0..h {
                    for (col, v) in y[r * w..(r + 1) * w].iter_mut().enumerate() {
                        *v = src[(r / 2) * w0 + col / 2];
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, c, h, w))))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let (b, c, h0, w0) = arg.dims4()?;
        let (h, w) = (self.h, self.w);
        let dy = to_vec(grad)?;
        let mut dx = vec![0f32; b * c * h0 * w0];
        dx.par_chunks_mut(h0 * w0)
            .enumerate()
            .for_each(|(plane, d)| {
                let src = &dy[plane * h * w..(plane + 1) * h * w];
                for r in 0..h {
                    for col in 0..w {
                        d[(r / 2) * w0 + col / 2] += src[r * w + col];
                    }
                }
            });
        Ok(Some(Tensor::from_vec(dx, (b, c, h0, w0), arg.device())?))
    }
}

/// Doubles `x` (B, C, h, w) by nearest neighbour and crops it to `h` x `w` rows and columns
/// (at most twice the input's).
pub fn upsample2(x: &Tensor, h: usize, w: usize) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Upsample2 { h, w })
}

/// The op: cross-entropy of logits (B, K, H, W) against class labels (B * H * W, u32), each
/// cell weighted by its label's class weight, averaged over the weights (PyTorch's `weight`
/// semantics); no weights means all 1.
#[derive(Debug, Clone)]
struct CellCrossEntropy {
    weights: Option<std::sync::Arc<Vec<f32>>>,
}

impl CellCrossEntropy {
    fn weight(&self, label: u32) -> f32 {
        self.weights.as_ref().map_or(1.0, |w| w[label as usize])
    }
}

/// Per-cell log-sum-exp of a (K, N) plane of logits.
fn log_sum_exp(plane: &[f32], k: usize, n: usize) -> Vec<f32> {
    let mut max = vec![f32::NEG_INFINITY; n];
    for row in plane.chunks(n).take(k) {
        for (m, &v) in max.iter_mut().zip(row) {
            *m = m.max(v);
        }
    }
    let mut sum = vec![0f32; n];
    for row in plane.chunks(n).take(k) {
        for ((s, &v), &m) in sum.iter_mut().zip(row).zip(&max) {
            *s += (v - m).exp();
        }
    }
    sum.iter().zip(&max).map(|(s, m)| s.ln() + m).collect()
}

impl candle_core::CustomOp2 for CellCrossEntropy {
    fn name(&self) -> &'static str {
        "cell-cross-entropy"
    }

    fn cpu_fwd(
        &self,
        s_x: &CpuStorage,
        l_x: &Layout,
        s_y: &CpuStorage,
        l_y: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (b, k, h, w) = l_x.shape().dims4()?;
        let n = h * w;
        let x = slice_f32(s_x, l_x, "cross-entropy", "logits")?;
        let labels = match s_y {
            CpuStorage::U32(v) => match l_y.contiguous_offsets() {
                Some((s, e)) => &v[s..e],
                None => candle_core::bail!("cross-entropy: labels must be contiguous"),
            },
            _ => candle_core::bail!("cross-entropy: labels must be u32"),
        };
        if labels.len() != b * n || labels.iter().any(|&l| l as usize >= k) {
            candle_core::bail!("cross-entropy: need {} labels below {k}", b * n);
        }
        if self.weights.as_ref().is_some_and(|w| w.len() != k) {
            candle_core::bail!("cross-entropy: need {k} class weights");
        }
        let (total, weight): (f64, f64) = (0..b)
            .into_par_iter()
            .map(|i| {
                let plane = &x[i * k * n..(i + 1) * k * n];
                let lse = log_sum_exp(plane, k, n);
                (0..n).fold((0.0, 0.0), |(t, s), j| {
                    let label = labels[i * n + j];
                    let wt = f64::from(self.weight(label));
                    let nll = f64::from(lse[j] - plane[label as usize * n + j]);
                    (t + wt * nll, s + wt)
                })
            })
            .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        Ok((
            CpuStorage::F32(vec![(total / weight.max(f64::MIN_POSITIVE)) as f32]),
            Shape::from(()),
        ))
    }

    fn bwd(
        &self,
        logits: &Tensor,
        labels: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, k, h, w) = logits.dims4()?;
        let n = h * w;
        let x = to_vec(logits)?;
        let y: Vec<u32> = labels.flatten_all()?.to_vec1()?;
        let total_weight: f64 = y.iter().map(|&l| f64::from(self.weight(l))).sum();
        let scale = grad.to_scalar::<f32>()? / total_weight.max(f64::MIN_POSITIVE) as f32;
        let mut dx = vec![0f32; b * k * n];
        dx.par_chunks_mut(k * n).enumerate().for_each(|(i, d)| {
            let plane = &x[i * k * n..(i + 1) * k * n];
            let lse = log_sum_exp(plane, k, n);
            for (row, (dr, xr)) in d.chunks_mut(n).zip(plane.chunks(n)).enumerate() {
                for j in 0..n {
                    let label = y[i * n + j];
                    let onehot = if label as usize == row { 1.0 } else { 0.0 };
                    dr[j] = ((xr[j] - lse[j]).exp() - onehot) * self.weight(label) * scale;
                }
            }
        });
        Ok((
            Some(Tensor::from_vec(dx, (b, k, h, w), logits.device())?),
            None,
        ))
    }
}

/// Cross-entropy of logits (B, K, H, W) against per-cell labels (B * H * W values, u32),
/// averaged over the cells, or with `weights` (one per class) a weighted average.
pub fn cell_cross_entropy(
    logits: &Tensor,
    labels: &Tensor,
    weights: Option<&[f32]>,
) -> Result<Tensor> {
    let op = CellCrossEntropy {
        weights: weights.map(|w| std::sync::Arc::new(w.to_vec())),
    };
    logits.contiguous()?.apply_op2(&labels.contiguous()?, op)
}

/// A convolution layer over [`conv2d`] (im2col and `gemm`, forward and backward); `weight` is
/// (out, in * k * k) with the input channel slowest.
#[derive(Debug, Clone)]
pub struct Conv {
    weight: Tensor,
    bias: Tensor,
    k: usize,
    dilation: usize,
    stride: usize,
    relu: bool,
}

impl Conv {
    /// A layer `name` under `vb` taking `cin` channels to `cout` with a `k` x `k` kernel,
    /// He-initialised weights and zero biases; ReLU after it when `relu`.
    pub fn new(
        vb: &VarBuilder,
        name: &str,
        (cin, cout, k): (usize, usize, usize),
        stride: usize,
        dilation: usize,
        relu: bool,
    ) -> Result<Conv> {
        let vb = vb.pp(name);
        let fan_in = cin * k * k;
        // He initialisation for the ReLUs that follow: uniform with variance 2 / fan_in.
        let bound = (6.0 / fan_in as f64).sqrt();
        let weight = vb.get_with_hints(
            (cout, fan_in),
            "weight",
            candle_nn::init::Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        let bias = vb.get_with_hints(cout, "bias", candle_nn::init::Init::Const(0.0))?;
        Ok(Conv {
            weight,
            bias,
            k,
            dilation,
            stride,
            relu,
        })
    }

    fn geometry(&self) -> ConvGeometry {
        ConvGeometry {
            k: self.k,
            stride: self.stride,
            dilation: self.dilation,
            pad: self.dilation * (self.k / 2),
        }
    }

    /// (B, in, H, W) -> (B, out, H / stride, W / stride) (rounded up), zero padding.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        conv2d(x, &self.weight, &self.bias, self.geometry(), self.relu)
    }

    /// The layer's current weights copied out of the graph, for inference frame by frame.
    pub fn freeze(&self) -> Result<FrozenConv> {
        Ok(FrozenConv {
            weight: self.weight.flatten_all()?.to_vec1()?,
            bias: self.bias.to_vec1()?,
            geometry: self.geometry(),
            relu: self.relu,
        })
    }
}

/// A convolution layer's weights as plain numbers: the same function as [`Conv::forward`] on
/// one frame at a time, with no graph and no allocation once its buffers have grown.
#[derive(Debug, Clone)]
pub struct FrozenConv {
    weight: Vec<f32>,
    bias: Vec<f32>,
    geometry: ConvGeometry,
    relu: bool,
}

impl FrozenConv {
    /// Output channels.
    pub fn out_channels(&self) -> usize {
        self.bias.len()
    }

    /// One frame `x` (C, H, W) into `y` (resized to O x Ho x Wo); returns (O, Ho, Wo). The
    /// values are [`Conv::forward`]'s for that frame, bit for bit: the same columns and the
    /// same product.
    pub fn forward_frame(
        &self,
        x: &[f32],
        (c, h, w): (usize, usize, usize),
        y: &mut Vec<f32>,
        scratch: &mut ConvScratch,
    ) -> (usize, usize, usize) {
        let g = self.geometry;
        let (o, ho, wo) = (self.out_channels(), g.out_side(h), g.out_side(w));
        y.resize(o * ho * wo, 0.0);
        conv_frame(
            x,
            (c, h, w),
            &self.weight,
            &self.bias,
            g,
            self.relu,
            y,
            scratch,
        );
        (o, ho, wo)
    }
}
