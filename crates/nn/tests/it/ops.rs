//! `log_sigmoid` against the closed form in `f64` and against candle's textbook composition,
//! values and gradients, from large negative to large positive inputs.

use candle_core::{Device, Tensor, Var};
use hacr_nn::log_sigmoid;
use hacr_types::SeededRng;

/// `log(sigmoid(a))` and its derivative `sigmoid(-a)` in `f64`, each computed where it does not
/// overflow.
fn reference(a: f64) -> (f64, f64) {
    let value = if a >= 0.0 {
        -(-a).exp().ln_1p()
    } else {
        a - a.exp().ln_1p()
    };
    let gradient = if a >= 0.0 {
        (-a).exp() / (1.0 + (-a).exp())
    } else {
        1.0 / (1.0 + a.exp())
    };
    (value, gradient)
}

/// `log_sigmoid`'s values and gradients at `inputs`.
fn ours(inputs: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let a = Var::new(inputs, &Device::Cpu).unwrap();
    let y = log_sigmoid(a.as_tensor()).unwrap();
    let grads = y.sum_all().unwrap().backward().unwrap();
    let gradient = grads.get(a.as_tensor()).unwrap().to_vec1().unwrap();
    (y.to_vec1().unwrap(), gradient)
}

/// Value and gradient at `a` agree with the `f64` closed form within `f32` rounding.
fn check(a: f32) {
    let (values, gradients) = ours(&[a]);
    let (value, gradient) = reference(f64::from(a));
    let close = |got: f32, want: f64| (f64::from(got) - want).abs() <= 1e-6 * (1.0 + want.abs());
    assert!(
        close(values[0], value),
        "log_sigmoid({a}) = {}, want {value}",
        values[0]
    );
    assert!(
        close(gradients[0], gradient),
        "gradient at {a} = {}, want {gradient}",
        gradients[0]
    );
}

#[test]
fn large_negative_inputs_stay_finite_and_exact() {
    check(-1000.0);
    check(-200.0);
    check(-104.0);
    check(-88.0);
    check(-30.0);
}

#[test]
fn large_positive_inputs_tend_to_zero() {
    check(30.0);
    check(88.0);
    check(200.0);
    check(1000.0);
}

#[test]
fn moderate_inputs_match_the_closed_form() {
    check(-5.0);
    check(-1.0);
    check(-0.25);
    check(1e-3);
    check(0.5);
    check(2.0);
    check(7.5);
}

#[test]
fn the_textbook_composition_agrees_where_it_is_finite_and_fails_where_this_does_not() {
    // Seeded inputs in (-12, 12), where sigmoid(a).log() is accurate in f32.
    let mut rng = SeededRng::new(3);
    let inputs: Vec<f32> = (0..64)
        .map(|_| (24.0 * rng.unit_f64() - 12.0) as f32)
        .collect();
    let (values, gradients) = ours(&inputs);
    let a = Var::new(inputs.as_slice(), &Device::Cpu).unwrap();
    let textbook = candle_nn::ops::sigmoid(a.as_tensor())
        .unwrap()
        .log()
        .unwrap();
    let textbook_gradients: Vec<f32> = textbook
        .sum_all()
        .unwrap()
        .backward()
        .unwrap()
        .get(a.as_tensor())
        .unwrap()
        .to_vec1()
        .unwrap();
    let textbook: Vec<f32> = textbook.to_vec1().unwrap();
    let pairs = [
        ("value", &values, &textbook),
        ("gradient", &gradients, &textbook_gradients),
    ];
    for (what, ours, theirs) in pairs {
        for ((a, x), y) in inputs.iter().zip(ours).zip(theirs) {
            assert!((x - y).abs() < 1e-5, "{what} at {a}: {x} vs {y}");
        }
    }
    // At -200 the textbook form is minus infinity (exp(200) overflows); log_sigmoid is -200.
    let far = Tensor::new(&[-200f32], &Device::Cpu).unwrap();
    let textbook_far: Vec<f32> = candle_nn::ops::sigmoid(&far)
        .unwrap()
        .log()
        .unwrap()
        .to_vec1()
        .unwrap();
    assert_eq!(textbook_far, [f32::NEG_INFINITY]);
    assert_eq!(ours(&[-200.0]).0, [-200.0]);
}
