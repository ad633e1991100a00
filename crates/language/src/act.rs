//! Vectorisable sigmoid and tanh for the fused BiLSTM.
//!
//! `exp` is computed by range reduction to `r` in [-ln 2 / 2, ln 2 / 2] and a degree-6 Taylor
//! polynomial, relative error about 1e-7, with no branches so the loops vectorise. On x86-64 with
//! AVX-512 the same loops are compiled a second time for 16-lane registers.

const LOG2E: f32 = std::f32::consts::LOG2_E;
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
// 1.5 * 2^23: adding and subtracting it rounds to the nearest integer.
const ROUND: f32 = 12_582_912.0;

#[inline(always)]
fn exp_approx(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // `t` is ROUND + n exactly, n = round(x log2 e), so n sits in the low bits of `t`; reading it
    // from there (not with `as i32`, which Rust saturates and the compiler leaves scalar) keeps
    // the loop vectorised.
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let biased = t.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127);
    p * f32::from_bits(biased << 23)
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_approx(-x))
}

#[inline(always)]
fn tanh(x: f32) -> f32 {
    2.0 * sigmoid(2.0 * x) - 1.0
}

/// Adds the bias to one row of gates and activates it in place (i, f, o by sigmoid, g by tanh),
/// then updates the cell and hidden state: `c = f c + i g`, `h = o tanh(c)`.
#[inline(always)]
fn lstm_row_body(gates: &mut [f32], bias: &[f32], c: &mut [f32], h: &mut [f32]) {
    let n = c.len();
    let (gi, rest) = gates.split_at_mut(n);
    let (gf, rest) = rest.split_at_mut(n);
    let (gg, go) = rest.split_at_mut(n);
    let (bi, rest) = bias.split_at(n);
    let (bf, rest) = rest.split_at(n);
    let (bg, bo) = rest.split_at(n);
    let (go, bo) = (&mut go[..n], &bo[..n]);
    let h = &mut h[..n];
    for k in 0..n {
        let i = sigmoid(gi[k] + bi[k]);
        let f = sigmoid(gf[k] + bf[k]);
        let g = tanh(gg[k] + bg[k]);
        let o = sigmoid(go[k] + bo[k]);
        gi[k] = i;
        gf[k] = f;
        gg[k] = g;
        go[k] = o;
        let cv = f * c[k] + i * g;
        c[k] = cv;
        h[k] = o * tanh(cv);
    }
}

/// Backward of one row: from the activated gates, the cell state before and after the step and
/// the gradient reaching `h` (the sum of `dh_out`, from the output, and `dh_next`, from the next
/// step), writes the pre-activation gate gradients and updates `dc` to the gradient of the
/// previous cell state.
#[inline(always)]
fn lstm_row_backward_body(
    gates: &[f32],
    c: &[f32],
    c_prev: &[f32],
    dh_out: &[f32],
    dh_next: &[f32],
    dc: &mut [f32],
    dg: &mut [f32],
) {
    let n = dc.len();
    let (gi, rest) = gates.split_at(n);
    let (gf, rest) = rest.split_at(n);
    let (gg, go) = rest.split_at(n);
    let (dgi, rest) = dg.split_at_mut(n);
    let (dgf, rest) = rest.split_at_mut(n);
    let (dgg, dgo) = rest.split_at_mut(n);
    let (go, dgo, c, c_prev) = (&go[..n], &mut dgo[..n], &c[..n], &c_prev[..n]);
    let (dh_out, dh_next) = (&dh_out[..n], &dh_next[..n]);
    for k in 0..n {
        let (i, f, g, o) = (gi[k], gf[k], gg[k], go[k]);
        let dh = dh_out[k] + dh_next[k];
        let tc = tanh(c[k]);
        let d = dc[k] + dh * o * (1.0 - tc * tc);
        dgi[k] = d * g * i * (1.0 - i);
        dgf[k] = d * c_prev[k] * f * (1.0 - f);
        dgg[k] = d * i * (1.0 - g * g);
        dgo[k] = dh * tc * o * (1.0 - o);
        dc[k] = d * f;
    }
}

macro_rules! dispatch {
    ($name:ident, $body:ident, $avx:ident, ($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        unsafe fn $avx($($arg: $ty),*) {
            // The body is safe code; only the target feature makes this function unsafe.
            $body($($arg),*)
        }

        pub(crate) fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the feature was just detected.
                    return unsafe { $avx($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

dispatch!(
    lstm_row,
    lstm_row_body,
    lstm_row_avx512,
    (gates: &mut [f32], bias: &[f32], c: &mut [f32], h: &mut [f32])
);
dispatch!(
    lstm_row_backward,
    lstm_row_backward_body,
    lstm_row_backward_avx512,
    (
        gates: &[f32],
        c: &[f32],
        c_prev: &[f32],
        dh_out: &[f32],
        dh_next: &[f32],
        dc: &mut [f32],
        dg: &mut [f32]
    )
);

#[cfg(test)]
mod tests {
    #[test]
    fn exp_is_accurate() {
        for i in -800..=800 {
            let x = i as f32 / 10.0;
            let (got, want) = (super::exp_approx(x), x.exp());
            assert!(
                ((got - want) / want).abs() < 3e-7,
                "exp({x}) = {got}, want {want}"
            );
        }
    }

    #[test]
    fn tanh_is_accurate() {
        for i in -300..=300 {
            let x = i as f32 / 30.0;
            assert!((super::tanh(x) - x.tanh()).abs() < 3e-7, "tanh({x})");
        }
    }
}
