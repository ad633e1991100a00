//! The fused LSTM cell against the composed reference on a recurrence whose input at each step
//! depends on the previous hidden state: values, gradients, partly used outputs, shape errors and
//! inference.

use candle_core::{backprop::GradStore, Tensor, Var};
use hacr_language::{lstm_cell_composed, FusedLstmCell};

use crate::{max_abs, max_diff, randn};

const B: usize = 3;
const I: usize = 7;
const H: usize = 5;
const T: usize = 5;

/// A (rows, cols) tensor of seeded normal values times `scale`.
fn rand2(rows: usize, cols: usize, seed: u64, scale: f64) -> Tensor {
    (randn((rows, cols, 1), seed).reshape((rows, cols)).unwrap() * scale).unwrap()
}

/// The parameters and inputs of the recurrence; `Var`s where a gradient is wanted.
struct Problem {
    weight: Tensor,
    bias: Tensor,
    /// (T, B, I): the part of each step's input that does not depend on the state.
    base: Tensor,
    h0: Tensor,
    c0: Tensor,
    /// (H, I): how the previous hidden state feeds the next input.
    feedback: Tensor,
    /// (T, B, H): the loss's weights on each step's hidden state.
    loss_weights: Tensor,
}

impl Problem {
    /// Seeded values; with `vars`, the weight, bias, base inputs and initial state are `Var`s.
    fn new(vars: bool) -> Problem {
        let track = |t: Tensor| {
            if vars {
                Var::from_tensor(&t).unwrap().as_tensor().clone()
            } else {
                t
            }
        };
        Problem {
            weight: track(rand2(4 * H, I + H, 1, 0.4)),
            bias: track(rand2(4 * H, 1, 2, 0.3).flatten_all().unwrap()),
            base: track(randn((T, B, I), 3)),
            h0: track(rand2(B, H, 4, 0.5)),
            c0: track(rand2(B, H, 5, 0.5)),
            feedback: rand2(H, I, 6, 0.5),
            loss_weights: randn((T, B, H), 7),
        }
    }

    /// Runs all `T` steps with the fused cell or the composed reference: every (h_t, c_t).
    fn run(&self, fused: bool) -> Vec<(Tensor, Tensor)> {
        let cell = FusedLstmCell::new(&self.weight, &self.bias).unwrap();
        let (mut h, mut c) = (self.h0.clone(), self.c0.clone());
        let mut states = Vec::with_capacity(T);
        for t in 0..T {
            let x = (self.base.get(t).unwrap() + h.matmul(&self.feedback).unwrap())
                .unwrap()
                .tanh()
                .unwrap();
            (h, c) = if fused {
                cell.step(&x, &h, &c).unwrap()
            } else {
                lstm_cell_composed(&x, &h, &c, &self.weight, &self.bias).unwrap()
            };
            states.push((h.clone(), c.clone()));
        }
        states
    }

    /// `sum_{t < used} sum(h_t * w_t) + sum(c_{used - 1})`: only the first `used` steps matter.
    fn loss(&self, states: &[(Tensor, Tensor)], used: usize) -> Tensor {
        let mut loss = states[used - 1].1.sum_all().unwrap();
        for (t, (h, _)) in states.iter().enumerate().take(used) {
            let term = (h * self.loss_weights.get(t).unwrap()).unwrap();
            loss = (loss + term.sum_all().unwrap()).unwrap();
        }
        loss
    }

    /// The gradients of everything that has one, by name.
    fn grads(&self, grads: &GradStore) -> Vec<(&'static str, Tensor)> {
        [
            ("weight", &self.weight),
            ("bias", &self.bias),
            ("base", &self.base),
            ("h0", &self.h0),
            ("c0", &self.c0),
        ]
        .into_iter()
        .map(|(name, t)| {
            let g = grads
                .get(t)
                .unwrap_or_else(|| panic!("no gradient for {name}"));
            (name, g.clone())
        })
        .collect()
    }
}

fn assert_states_match(fused: &[(Tensor, Tensor)], composed: &[(Tensor, Tensor)]) {
    for (t, ((hf, cf), (hc, cc))) in fused.iter().zip(composed).enumerate() {
        assert_eq!(hf.dims(), &[B, H]);
        assert_eq!(cf.dims(), &[B, H]);
        let (dh, dc) = (max_diff(hf, hc), max_diff(cf, cc));
        assert!(
            dh < 1e-5 && dc < 1e-5,
            "step {t}: h differs by {dh}, c by {dc}"
        );
    }
}

/// Backward of the loss over the first `used` steps, fused against composed.
fn check_gradients(used: usize) {
    let problem = Problem::new(true);
    let fused = problem.run(true);
    let composed = problem.run(false);
    assert_states_match(&fused, &composed);
    let g_fused = problem.loss(&fused, used).backward().unwrap();
    let g_composed = problem.loss(&composed, used).backward().unwrap();
    for ((name, f), (_, c)) in problem
        .grads(&g_fused)
        .iter()
        .zip(problem.grads(&g_composed))
    {
        assert_eq!(f.dims(), c.dims(), "gradient of {name}");
        let scale = max_abs(&c).max(1.0);
        let d = max_diff(f, &c);
        assert!(
            d / scale < 1e-4,
            "gradient of {name} differs by {d} (scale {scale})"
        );
        assert!(max_abs(f) > 0.0, "gradient of {name} is zero");
    }
}

#[test]
fn a_recurrence_fed_by_its_own_state_matches_composed() {
    let problem = Problem::new(true);
    assert_states_match(&problem.run(true), &problem.run(false));
}

#[test]
fn gradients_of_every_step_match_composed() {
    check_gradients(T);
}

#[test]
fn gradients_of_the_first_two_steps_only_match_composed() {
    // Steps 2 to 4 run but do not reach the loss: their backward never runs, so the weight
    // gradient the first step forms holds steps 0 and 1 only.
    check_gradients(2);
    // The base inputs of the unused steps get no gradient.
    let problem = Problem::new(true);
    let grads = problem.loss(&problem.run(true), 2).backward().unwrap();
    let d_base = grads.get(&problem.base).unwrap();
    assert_eq!(max_abs(&d_base.narrow(0, 2, T - 2).unwrap()), 0.0);
}

#[test]
fn a_second_backward_pass_gives_the_same_gradients() {
    let problem = Problem::new(true);
    let loss = problem.loss(&problem.run(true), T);
    let first = problem.grads(&loss.backward().unwrap());
    let second = problem.grads(&loss.backward().unwrap());
    for ((name, a), (_, b)) in first.iter().zip(&second) {
        assert_eq!(max_diff(a, b), 0.0, "gradient of {name}");
    }
}

#[test]
fn a_weight_of_the_wrong_shape_is_refused_naming_the_weight() {
    let problem = Problem::new(false);
    let x = problem.base.get(0).unwrap();
    // One column short of (4H, I + H) for these x and h.
    let narrow = problem.weight.narrow(1, 0, I + H - 1).unwrap();
    let cell = FusedLstmCell::new(&narrow, &problem.bias).unwrap();
    let err = cell
        .step(&x, &problem.h0, &problem.c0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("fused lstm cell: weight [20, 11] is not (4H, I + H) = (20, 12)"),
        "{err}"
    );
    // A row count that is not 4H for any H.
    let short = problem.weight.narrow(0, 0, 4 * H - 1).unwrap();
    let err = FusedLstmCell::new(&short, &problem.bias)
        .unwrap_err()
        .to_string();
    assert!(err.contains("fused lstm cell: weight [19, 12]"), "{err}");
    // A bias that does not match the weight.
    let bias = problem.bias.narrow(0, 0, 4 * H - 4).unwrap();
    let err = FusedLstmCell::new(&problem.weight, &bias)
        .unwrap_err()
        .to_string();
    assert!(err.contains("fused lstm cell: bias [16]"), "{err}");
}

#[test]
fn inference_without_vars_matches_composed() {
    let problem = Problem::new(false);
    let fused = problem.run(true);
    assert_states_match(&fused, &problem.run(false));
    let (h, c) = fused.last().unwrap();
    assert!(!h.track_op() && !c.track_op());
}
