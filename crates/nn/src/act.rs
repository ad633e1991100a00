//! Vectorisable `exp`, sigmoid and tanh for hand-written loops (the fused BiLSTM's gates), and
//! [`avx512_dispatch!`](crate::avx512_dispatch), which compiles such a loop a second time for
//! AVX-512.
//!
//! `exp` is computed by range reduction to `r` in [-ln 2 / 2, ln 2 / 2] and a degree-6 Taylor
//! polynomial, relative error about 1e-7, with no branches so the loops vectorise. The functions
//! are `#[inline(always)]`, so they are compiled into the caller's loop, for the caller's target
//! features.

const LOG2E: f32 = std::f32::consts::LOG2_E;
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
// 1.5 * 2^23: adding and subtracting it rounds to the nearest integer.
const ROUND: f32 = 12_582_912.0;

/// `exp(x)`, relative error below 3e-7, with `x` clamped to [-87, 88] (so the result is always a
/// finite, normal float).
#[inline(always)]
pub fn exp_approx(x: f32) -> f32 {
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

/// `1 / (1 + exp(-x))` on [`exp_approx`].
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_approx(-x))
}

/// `tanh(x) = 2 sigmoid(2x) - 1` on [`exp_approx`], absolute error below 3e-7.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    2.0 * sigmoid(2.0 * x) - 1.0
}

/// Defines `$vis fn $name($args)` running the safe function `$body`: on x86-64 with AVX-512F
/// detected at run time, through a copy of it compiled for AVX-512F (`unsafe fn $avx`), so that
/// the loops of `$body` and the `#[inline(always)]` functions it calls (those of this module) use
/// 16-lane registers; otherwise `$body` itself. Target features are dispatched here only, so the
/// one `unsafe` call with its safety argument lives in one place.
///
/// ```
/// use hacr_nn::act::sigmoid;
///
/// fn sigmoid_all_body(x: &mut [f32]) {
///     for v in x.iter_mut() {
///         *v = sigmoid(*v);
///     }
/// }
///
/// hacr_nn::avx512_dispatch!(pub fn sigmoid_all, sigmoid_all_body, sigmoid_all_avx512, (x: &mut [f32]));
///
/// let mut x = [0.0f32, 100.0];
/// sigmoid_all(&mut x);
/// assert_eq!(x, [0.5, 1.0]);
/// ```
#[macro_export]
macro_rules! avx512_dispatch {
    ($vis:vis fn $name:ident, $body:ident, $avx:ident, ($($arg:ident: $ty:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        unsafe fn $avx($($arg: $ty),*) {
            // The body is safe code; only the target feature makes this function unsafe.
            $body($($arg),*)
        }

        // Never inlined: the loop of `$body` vectorises on the slices this function receives,
        // which Rust's references promise do not overlap; inlined into a caller that cuts them
        // from one buffer, that promise is lost and LLVM leaves a loop over ten slices scalar
        // (measured: the fused BiLSTM's forward rows took 3.6 times the instructions).
        #[inline(never)]
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                if ::std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the feature was just detected.
                    return unsafe { $avx($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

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
