//! Adam's update rule.

use candle_core::{Device, Tensor, Var};
use hacr_nn::{Adam, AdamConfig};

#[test]
fn adam_takes_the_textbook_first_step() {
    // After one step with gradient g, the bias-corrected moments are g and g^2, so each weight
    // moves by lr * g / (|g| + eps) = lr * sign(g).
    let w = Var::from_tensor(&Tensor::new(&[1.0f32, -2.0, 0.5], &Device::Cpu).unwrap()).unwrap();
    let mut adam = Adam::new(vec![("w".into(), w.clone())], AdamConfig::default()).unwrap();
    let loss = (w.as_tensor() * Tensor::new(&[0.5f32, -3.0, 0.0], &Device::Cpu).unwrap())
        .unwrap()
        .sum_all()
        .unwrap();
    adam.step(&loss.backward().unwrap()).unwrap();
    let after = w.as_tensor().to_vec1::<f32>().unwrap();
    let expected = [1.0 - 1e-3, -2.0 + 1e-3, 0.5];
    for (a, e) in after.iter().zip(expected) {
        assert!((a - e).abs() < 1e-6, "{after:?}");
    }
    assert_eq!(adam.steps(), 1);
}
