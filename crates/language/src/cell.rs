//! One LSTM step for one batch row, forward and backward, as the fused BiLSTM runs it: the gate
//! activations, the cell and hidden state updates, and their gradients, in loops over the hidden
//! units on hacr-nn's vectorisable activations ([`hacr_nn::act`]). On x86-64 with AVX-512 each
//! loop is compiled a second time for 16-lane registers ([`hacr_nn::avx512_dispatch!`]).

use hacr_nn::act::{sigmoid, tanh};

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

hacr_nn::avx512_dispatch!(
    pub(crate) fn lstm_row,
    lstm_row_body,
    lstm_row_avx512,
    (gates: &mut [f32], bias: &[f32], c: &mut [f32], h: &mut [f32])
);
hacr_nn::avx512_dispatch!(
    pub(crate) fn lstm_row_backward,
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
