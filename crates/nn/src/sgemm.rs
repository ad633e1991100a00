//! Single-precision matrix products for hand-written kernels (the fused BiLSTM's):
//! `C (m x n) [+]= A (m x k) B (k x n)` with `A` and `B` given by any row and column strides and
//! `C` row-major.
//!
//! On x86-64 with AVX-512 both operands are packed into panels (8 rows of `A`, 48 columns of `B`,
//! contiguous along `k`, zero-padded at the edges) and an 8 x 48 register-blocked kernel does
//! 24 fused multiply-adds per step of `k` for 11 loads (the last strip of a width that is not a
//! multiple of 48 computes only the 16-column vectors it needs). Packing avoids the cache-set
//! conflicts that strided rows of a few kilobytes cause. A `B` that does not change between calls
//! (the LSTM's weights over the time steps) is packed once with [`PackedB`], and an `A` used by
//! several products (the gate gradients, for both weight gradients) with [`PackedA`]. Without
//! AVX-512 the `gemm` crate does the work.

use gemm::Parallelism;

use crate::pool::Buf;

/// A strided read-only matrix view: element (r, c) is `data[r * rs + c * cs]`.
#[derive(Clone, Copy)]
pub struct View<'a> {
    /// The elements.
    pub data: &'a [f32],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl std::fmt::Debug for View<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("View")
            .field("len", &self.data.len())
            .field("rs", &self.rs)
            .field("cs", &self.cs)
            .finish()
    }
}

impl<'a> View<'a> {
    /// A row-major view with leading dimension `ld`.
    pub fn rows(data: &'a [f32], ld: usize) -> View<'a> {
        View {
            data,
            rs: ld,
            cs: 1,
        }
    }

    fn covers(&self, rows: usize, cols: usize) -> bool {
        rows == 0 || cols == 0 || self.data.len() > (rows - 1) * self.rs + (cols - 1) * self.cs
    }
}

const MR: usize = 8;
const NR: usize = 48;
const KC: usize = 256;

fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Copies `src` into the start of the panel row `dst` (8 or 32 floats) and zeroes the rest.
/// Full rows are fixed-size array copies, which compile to a few vector moves instead of a call.
#[inline(always)]
fn copy_padded(dst: &mut [f32], src: &[f32]) {
    if let (Ok(d), Ok(s)) = (
        <&mut [f32; MR]>::try_from(&mut *dst),
        <&[f32; MR]>::try_from(src),
    ) {
        *d = *s;
    } else if let (Ok(d), Ok(s)) = (
        <&mut [f32; NR]>::try_from(&mut *dst),
        <&[f32; NR]>::try_from(src),
    ) {
        *d = *s;
    } else {
        dst[..src.len()].copy_from_slice(src);
        dst[src.len()..].fill(0.0);
    }
}

/// A matrix given by its lines: line `l` is the concatenation over `parts` of
/// `data[l * ld..l * ld + len]` for each `(data, ld, len)`. Rows of `A` or columns of `B`.
pub type Parts<'a> = [(&'a [f32], usize, usize)];

fn parts_len(parts: &Parts<'_>) -> usize {
    parts.iter().map(|&(_, _, len)| len).sum()
}

/// Interleaves up to eight lines: `dst[q * stride + r] = lines[r][q]` for `q < len`.
fn interleave(lines: &[&[f32]], len: usize, dst: &mut [f32], stride: usize) {
    let mut q0 = 0;
    #[cfg(target_arch = "x86_64")]
    if lines.len() == 8 && avx512() && len >= 8 {
        let full = len / 8 * 8;
        assert!(lines.iter().all(|l| l.len() >= full) && dst.len() >= (full - 1) * stride + 8);
        // SAFETY: AVX (part of AVX-512F) was detected; the assert bounds every load and store.
        unsafe { avx512::interleave8(lines, full, dst, stride) };
        q0 = full;
    }
    for (r, line) in lines.iter().enumerate() {
        for q in q0..len {
            dst[q * stride + r] = line[q];
        }
    }
}

/// Element `q` of line `l` of `parts`.
fn column_at(parts: &Parts<'_>, l: usize, mut q: usize) -> f32 {
    for &(src, ld, len) in parts {
        if q < len {
            return src[l * ld + q];
        }
        q -= len;
    }
    panic!("sgemm: index past the end of the parts")
}

/// A right-hand operand prepared once and reused by many products.
#[derive(Debug)]
pub struct PackedB {
    k: usize,
    n: usize,
    /// AVX-512: panels of 32 columns, `data[(strip * k + kk) * 32 + j]`. Otherwise row-major (k x n).
    data: Buf,
    panels: bool,
}

impl PackedB {
    /// Packs `b` (k x n). Panics when `b` does not cover k x n elements.
    pub fn new(b: View<'_>, k: usize, n: usize) -> PackedB {
        assert!(b.covers(k, n), "sgemm: b too small");
        if b.cs == 1 && avx512() {
            // Rows are contiguous: each panel row is one slice copy.
            let strips = n.div_ceil(NR);
            let mut data = Buf::scratch(strips * k * NR);
            for strip in 0..strips {
                let (j0, cols) = (strip * NR, NR.min(n - strip * NR));
                for kk in 0..k {
                    let dst = &mut data[(strip * k + kk) * NR..(strip * k + kk + 1) * NR];
                    copy_padded(dst, &b.data[kk * b.rs + j0..kk * b.rs + j0 + cols]);
                }
            }
            return PackedB {
                k,
                n,
                data,
                panels: true,
            };
        }
        if b.rs == 1 {
            // A transposed view: each column is contiguous.
            return PackedB::from_column_parts(n, &[(b.data, b.cs, k)]);
        }
        PackedB::from_fn(k, n, |kk, j| b.data[kk * b.rs + j * b.cs])
    }

    /// Packs the (k x n) matrix whose columns are the lines of `parts` (k = their total length).
    pub fn from_column_parts(n: usize, parts: &Parts<'_>) -> PackedB {
        let k = parts_len(parts);
        if !avx512() {
            let at = |kk: usize, j: usize| column_at(parts, j, kk);
            return PackedB::from_fn(k, n, at);
        }
        let strips = n.div_ceil(NR);
        let mut data = Buf::scratch(strips * k * NR);
        for strip in 0..strips {
            let panel = &mut data[strip * k * NR..(strip + 1) * k * NR];
            let cols = NR.min(n - strip * NR);
            if cols < NR {
                panel.fill(0.0);
            }
            for group in (0..cols).step_by(8) {
                let width = 8.min(cols - group);
                let mut kk0 = 0;
                for &(src, ld, len) in parts {
                    let j0 = strip * NR + group;
                    let lines: Vec<&[f32]> = (j0..j0 + width)
                        .map(|j| &src[j * ld..j * ld + len])
                        .collect();
                    interleave(&lines, len, &mut panel[kk0 * NR + group..], NR);
                    kk0 += len;
                }
            }
        }
        PackedB {
            k,
            n,
            data,
            panels: true,
        }
    }

    /// Packs the (k x n) matrix whose element (kk, j) is `at(kk, j)`.
    pub fn from_fn(k: usize, n: usize, at: impl Fn(usize, usize) -> f32) -> PackedB {
        let panels = avx512();
        let data = if panels {
            let strips = n.div_ceil(NR);
            let mut data = Buf::scratch(strips * k * NR);
            for strip in 0..strips {
                let cols = NR.min(n - strip * NR);
                for kk in 0..k {
                    let dst = &mut data[(strip * k + kk) * NR..(strip * k + kk + 1) * NR];
                    for (j, v) in dst[..cols].iter_mut().enumerate() {
                        *v = at(kk, strip * NR + j);
                    }
                    dst[cols..].fill(0.0);
                }
            }
            data
        } else {
            let mut data = Buf::scratch(k * n);
            for kk in 0..k {
                for j in 0..n {
                    data[kk * n + j] = at(kk, j);
                }
            }
            data
        };
        PackedB { k, n, data, panels }
    }
}

/// A left-hand operand prepared once and reused by several products.
#[derive(Debug)]
pub struct PackedA {
    m: usize,
    k: usize,
    /// AVX-512: panels of 8 rows, `data[(tile * k + kk) * 8 + r]`. Otherwise row-major (m x k).
    data: Buf,
    panels: bool,
}

impl PackedA {
    /// Packs `a` (m x k). Panics when `a` does not cover m x k elements.
    pub fn new(a: View<'_>, m: usize, k: usize) -> PackedA {
        assert!(a.covers(m, k), "sgemm: a too small");
        if a.rs == 1 && avx512() {
            // Columns are contiguous (a transposed view): each panel column is one slice copy.
            let tiles = m.div_ceil(MR);
            let mut data = Buf::scratch(tiles * k * MR);
            for tile in 0..tiles {
                let (r0, rows) = (tile * MR, MR.min(m - tile * MR));
                for kk in 0..k {
                    let dst = &mut data[(tile * k + kk) * MR..(tile * k + kk + 1) * MR];
                    copy_padded(dst, &a.data[kk * a.cs + r0..kk * a.cs + r0 + rows]);
                }
            }
            return PackedA {
                m,
                k,
                data,
                panels: true,
            };
        }
        if a.cs == 1 {
            return PackedA::from_parts(m, &[(a.data, a.rs, k)]);
        }
        PackedA::from_fn(m, k, |r, kk| a.data[r * a.rs + kk * a.cs])
    }

    /// Packs the (m x k) matrix whose rows are the lines of `parts` (k = their total length).
    pub fn from_parts(m: usize, parts: &Parts<'_>) -> PackedA {
        let k = parts_len(parts);
        if !avx512() {
            return PackedA::from_fn(m, k, |r, kk| column_at(parts, r, kk));
        }
        let tiles = m.div_ceil(MR);
        let mut data = Buf::scratch(tiles * k * MR);
        for tile in 0..tiles {
            let panel = &mut data[tile * k * MR..(tile + 1) * k * MR];
            let rows = MR.min(m - tile * MR);
            if rows < MR {
                panel.fill(0.0);
            }
            let mut kk0 = 0;
            for &(src, ld, len) in parts {
                let r0 = tile * MR;
                let lines: Vec<&[f32]> = (r0..r0 + rows)
                    .map(|r| &src[r * ld..r * ld + len])
                    .collect();
                interleave(&lines, len, &mut panel[kk0 * MR..], MR);
                kk0 += len;
            }
        }
        PackedA {
            m,
            k,
            data,
            panels: true,
        }
    }

    /// Packs the (m x k) matrix whose element (r, kk) is `at(r, kk)`.
    pub fn from_fn(m: usize, k: usize, at: impl Fn(usize, usize) -> f32) -> PackedA {
        let panels = avx512();
        let data = if panels {
            let tiles = m.div_ceil(MR);
            let mut data = Buf::scratch(tiles * k * MR);
            for tile in 0..tiles {
                let rows = MR.min(m - tile * MR);
                for kk in 0..k {
                    let dst = &mut data[(tile * k + kk) * MR..(tile * k + kk + 1) * MR];
                    for (r, v) in dst[..rows].iter_mut().enumerate() {
                        *v = at(tile * MR + r, kk);
                    }
                    dst[rows..].fill(0.0);
                }
            }
            data
        } else {
            let mut data = Buf::scratch(m * k);
            for r in 0..m {
                for kk in 0..k {
                    data[r * k + kk] = at(r, kk);
                }
            }
            data
        };
        PackedA { m, k, data, panels }
    }
}

/// `c (m x n) = [c +] a * b`, both packed beforehand.
///
/// # Panics
/// When the inner dimensions of `a` and `b` differ or `c` holds fewer than
/// `(m - 1) * ldc + n` elements.
pub fn sgemm_both(a: &PackedA, b: &PackedB, c: &mut [f32], ldc: usize, accumulate: bool) {
    sgemm_range(a, b, 0..b.k, b.n, c, ldc, accumulate);
}

/// `c (m x n) = [c +] a[.., ks] * b[ks, ..n]`: the product over the inner indices `ks` and the
/// first `n` columns of `b` only (the rest of the inner indices are known to contribute nothing,
/// e.g. a zero initial state; the rest of the columns are not needed).
///
/// # Panics
/// When the inner dimensions of `a` and `b` differ, `ks` is not inside them, `n` exceeds the
/// columns of `b`, or `c` holds fewer than `(m - 1) * ldc + n` elements.
pub fn sgemm_range(
    a: &PackedA,
    b: &PackedB,
    ks: std::ops::Range<usize>,
    n: usize,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    let (m, k) = (a.m, b.k);
    assert_eq!(a.k, k, "sgemm: inner dimensions differ");
    assert!(
        ks.start <= ks.end && ks.end <= k,
        "sgemm: inner range out of bounds"
    );
    assert!(n <= b.n, "sgemm: more columns than b has");
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.len() >= (m - 1) * ldc + n, "sgemm: c too small");
    if ks.is_empty() {
        if !accumulate {
            for row in 0..m {
                c[row * ldc..row * ldc + n].fill(0.0);
            }
        }
        return;
    }
    if a.panels && b.panels {
        #[cfg(target_arch = "x86_64")]
        {
            // SAFETY: AVX-512F was detected when the operands were packed; the panels cover every
            // tile and `ks` lies inside them, and `c` holds (m - 1) * ldc + n elements, which
            // bounds every store.
            unsafe { avx512::sgemm(m, n, k, ks, &a.data, &b.data, c, ldc, accumulate) };
        }
        return;
    }
    // SAFETY: both operands are row-major copies, (m x k) and (k x b.n), `ks` and the first `n`
    // columns lie inside them, and the assert above bounds `c`.
    unsafe {
        gemm::gemm(
            m,
            n,
            ks.len(),
            c.as_mut_ptr(),
            1,
            ldc as isize,
            accumulate,
            a.data.as_ptr().add(ks.start),
            1,
            k as isize,
            b.data.as_ptr().add(ks.start * b.n),
            1,
            b.n as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::{KC, MR, NR};

    /// `dst[q * stride + r] = lines[r][q]` for eight lines and `q < len`, `len` a multiple of 8,
    /// by 8 x 8 register transposes.
    ///
    /// # Safety
    /// AVX must be available; every line must hold `len` floats and `dst` `(len - 1) * stride + 8`.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn interleave8(lines: &[&[f32]], len: usize, dst: &mut [f32], stride: usize) {
        // SAFETY: the caller upholds this function's contract.
        unsafe {
            let p: [*const f32; 8] = std::array::from_fn(|r| lines[r].as_ptr());
            let out = dst.as_mut_ptr();
            let mut q = 0;
            while q < len {
                let r: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(p[i].add(q)));
                let t0 = _mm256_unpacklo_ps(r[0], r[1]);
                let t1 = _mm256_unpackhi_ps(r[0], r[1]);
                let t2 = _mm256_unpacklo_ps(r[2], r[3]);
                let t3 = _mm256_unpackhi_ps(r[2], r[3]);
                let t4 = _mm256_unpacklo_ps(r[4], r[5]);
                let t5 = _mm256_unpackhi_ps(r[4], r[5]);
                let t6 = _mm256_unpacklo_ps(r[6], r[7]);
                let t7 = _mm256_unpackhi_ps(r[6], r[7]);
                let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
                let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
                let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
                let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
                let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
                let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
                let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
                let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
                let cols = [
                    _mm256_permute2f128_ps::<0x20>(u0, u4),
                    _mm256_permute2f128_ps::<0x20>(u1, u5),
                    _mm256_permute2f128_ps::<0x20>(u2, u6),
                    _mm256_permute2f128_ps::<0x20>(u3, u7),
                    _mm256_permute2f128_ps::<0x31>(u0, u4),
                    _mm256_permute2f128_ps::<0x31>(u1, u5),
                    _mm256_permute2f128_ps::<0x31>(u2, u6),
                    _mm256_permute2f128_ps::<0x31>(u3, u7),
                ];
                for (c, v) in cols.iter().enumerate() {
                    _mm256_storeu_ps(out.add((q + c) * stride), *v);
                }
                q += 8;
            }
        }
    }

    /// One tile of 8 rows and `16 * NV` columns over `kc` steps of packed panels; stores `rows` x
    /// `cols` of it. The last strip of a matrix whose width is not a multiple of 48 uses fewer
    /// vectors, so its padding costs no multiply-adds beyond the last 16 columns.
    ///
    /// # Safety
    /// AVX-512F must be available; `pa` must hold `kc * 8` and `pb` `kc * 48` floats, and `c` must
    /// be valid for `rows` rows of `cols <= 16 * NV` columns at row stride `ldc`.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const NV: usize>(
        kc: usize,
        pa: *const f32,
        pb: *const f32,
        c: *mut f32,
        ldc: usize,
        rows: usize,
        cols: usize,
        accumulate: bool,
    ) {
        // SAFETY: the caller upholds this function's contract.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); NV]; MR];
            let mut a = pa;
            let mut b = pb;
            for _ in 0..kc {
                let bv: [__m512; NV] = std::array::from_fn(|v| _mm512_loadu_ps(b.add(16 * v)));
                for (r, acc_r) in acc.iter_mut().enumerate() {
                    let av = _mm512_set1_ps(*a.add(r));
                    for (acc_v, b_v) in acc_r.iter_mut().zip(&bv) {
                        *acc_v = _mm512_fmadd_ps(av, *b_v, *acc_v);
                    }
                }
                a = a.wrapping_add(MR);
                b = b.wrapping_add(NR);
            }
            let masks: [__mmask16; NV] = std::array::from_fn(|v| {
                let left = cols.saturating_sub(16 * v);
                if left >= 16 {
                    0xffff
                } else {
                    ((1u32 << left) - 1) as u16
                }
            });
            for (r, acc_r) in acc.iter().enumerate().take(rows) {
                let row = c.add(r * ldc);
                for (v, (&value, &mask)) in acc_r.iter().zip(&masks).enumerate() {
                    let at = row.wrapping_add(16 * v);
                    let value = if accumulate {
                        _mm512_add_ps(value, _mm512_maskz_loadu_ps(mask, at))
                    } else {
                        value
                    };
                    _mm512_mask_storeu_ps(at, mask, value);
                }
            }
        }
    }

    /// # Safety
    /// AVX-512F must be available; `pa` and `pb` are the panels of an (m x k) and a (k x n)
    /// operand, `ks` lies in `0..k`, and `c` holds at least `(m - 1) * ldc + n` floats.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn sgemm(
        m: usize,
        n: usize,
        k: usize,
        ks: std::ops::Range<usize>,
        pa: &[f32],
        pb: &[f32],
        c: &mut [f32],
        ldc: usize,
        accumulate: bool,
    ) {
        let (tiles, strips) = (m.div_ceil(MR), n.div_ceil(NR));
        debug_assert!(pa.len() >= tiles * k * MR && pb.len() >= strips * k * NR);
        let c_ptr = c.as_mut_ptr();
        let mut k0 = ks.start;
        while k0 < ks.end {
            let kc = KC.min(ks.end - k0);
            let acc = accumulate || k0 > ks.start;
            // Strips outer: one strip of B (kc x 48) stays in cache while every row tile uses it.
            for strip in 0..strips {
                let cols = NR.min(n - strip * NR);
                let pb_strip = pb[(strip * k + k0) * NR..].as_ptr();
                for tile_i in 0..tiles {
                    let rows = MR.min(m - tile_i * MR);
                    let pa_tile = pa[(tile_i * k + k0) * MR..].as_ptr();
                    let run = match cols.div_ceil(16) {
                        1 => tile::<1>,
                        2 => tile::<2>,
                        _ => tile::<3>,
                    };
                    // SAFETY: the panel slices hold kc steps from k0, and rows x cols lies inside c.
                    unsafe {
                        run(
                            kc,
                            pa_tile,
                            pb_strip,
                            c_ptr.add(tile_i * MR * ldc + strip * NR),
                            ldc,
                            rows,
                            cols,
                            acc,
                        )
                    };
                }
            }
            k0 += kc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f32], b: &[f32]) -> Vec<f32> {
        let mut c = vec![0f32; m * n];
        for r in 0..m {
            for j in 0..n {
                c[r * n + j] = (0..k).map(|q| a[r * k + q] * b[q * n + j]).sum();
            }
        }
        c
    }

    fn values(len: usize, seed: usize) -> Vec<f32> {
        (0..len)
            .map(|i| ((i * 7 + seed * 13) % 23) as f32 / 11.0 - 1.0)
            .collect()
    }

    fn transpose(x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
        let mut t = vec![0f32; x.len()];
        for r in 0..rows {
            for c in 0..cols {
                t[c * rows + r] = x[r * cols + c];
            }
        }
        t
    }

    fn assert_close(got: &[f32], want: &[f32]) {
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() < 1e-4 * (1.0 + w.abs()),
                "element {i}: {g} vs {w}"
            );
        }
    }

    #[test]
    fn every_packing_path_gives_the_plain_product() {
        // Sizes with partial 8-row tiles, partial 32-column strips, odd k and k past one block.
        for &(m, n, k) in &[
            (1, 1, 1),
            (8, 32, 8),
            (11, 45, 19),
            (17, 70, 300),
            (64, 33, 9),
        ] {
            let (a, b) = (values(m * k, 1), values(k * n, 2));
            let want = naive(m, n, k, &a, &b);
            let (a_t, b_t) = (transpose(&a, m, k), transpose(&b, k, n));
            let a_views = [
                View::rows(&a, k),
                View {
                    data: &a_t,
                    rs: 1,
                    cs: m,
                },
            ];
            let b_views = [
                View::rows(&b, n),
                View {
                    data: &b_t,
                    rs: 1,
                    cs: k,
                },
            ];
            for a_view in a_views {
                for b_view in b_views {
                    let mut c = vec![0f32; m * n];
                    let (pa, pb) = (PackedA::new(a_view, m, k), PackedB::new(b_view, k, n));
                    sgemm_both(&pa, &pb, &mut c, n, false);
                    assert_close(&c, &want);
                }
            }
            // Lines split in two parts: rows of A and columns of B.
            let split = k / 3;
            let (a_left, a_right): (Vec<f32>, Vec<f32>) = (
                (0..m)
                    .flat_map(|r| a[r * k..r * k + split].to_vec())
                    .collect(),
                (0..m)
                    .flat_map(|r| a[r * k + split..(r + 1) * k].to_vec())
                    .collect(),
            );
            let (b_top, b_bottom): (Vec<f32>, Vec<f32>) = (
                (0..n)
                    .flat_map(|j| b_t[j * k..j * k + split].to_vec())
                    .collect(),
                (0..n)
                    .flat_map(|j| b_t[j * k + split..(j + 1) * k].to_vec())
                    .collect(),
            );
            let pa = PackedA::from_parts(
                m,
                &[(&a_left, split, split), (&a_right, k - split, k - split)],
            );
            let pb = PackedB::from_column_parts(
                n,
                &[(&b_top, split, split), (&b_bottom, k - split, k - split)],
            );
            let mut c = vec![1f32; m * n];
            sgemm_both(&pa, &pb, &mut c, n, true);
            let shifted: Vec<f32> = want.iter().map(|w| w + 1.0).collect();
            assert_close(&c, &shifted);
            // An inner range: the product of the column block and the row block it selects.
            let ks = split..k;
            let a_right_b = naive(m, n, k - split, &a_right, &b[split * n..]);
            sgemm_range(&pa, &pb, ks.clone(), n, &mut c, n, false);
            assert_close(&c, &a_right_b);
            // The first columns only: the rest of c is left as it was.
            let first = n.div_ceil(2);
            let mut c = vec![7f32; m * n];
            sgemm_range(&pa, &pb, ks, first, &mut c, n, false);
            for r in 0..m {
                assert_close(&c[r * n..r * n + first], &a_right_b[r * n..r * n + first]);
                assert!(c[r * n + first..(r + 1) * n].iter().all(|&v| v == 7.0));
            }
        }
    }
}
