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

#[test]
fn a_variable_split_over_workers_matches_the_scalar_rule() {
    // 200,003 weights: several parallel pieces and a ragged last one. Two steps with different
    // gradients, checked element by element against Adam's rule written out in f64.
    let n = 200_003;
    let start: Vec<f32> = (0..n).map(|i| ((i % 97) as f32 - 48.0) / 50.0).collect();
    let w = Var::from_tensor(&Tensor::new(start.as_slice(), &Device::Cpu).unwrap()).unwrap();
    let config = AdamConfig::default();
    let mut adam = Adam::new(vec![("w".into(), w.clone())], config).unwrap();
    let (mut want, mut m, mut v) = (
        start.iter().map(|&x| x as f64).collect::<Vec<_>>(),
        vec![0f64; n],
        vec![0f64; n],
    );
    for step in 1..=2 {
        let g: Vec<f32> = (0..n)
            .map(|i| ((i * 31 + step * 7) % 23) as f32 / 11.0 - 1.0)
            .collect();
        let loss = (w.as_tensor() * Tensor::new(g.as_slice(), &Device::Cpu).unwrap())
            .unwrap()
            .sum_all()
            .unwrap();
        adam.step(&loss.backward().unwrap()).unwrap();
        let (b1, b2) = (config.beta1, config.beta2);
        for i in 0..n {
            let gi = g[i] as f64;
            m[i] = b1 * m[i] + (1.0 - b1) * gi;
            v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
            let m_hat = m[i] / (1.0 - b1.powi(step as i32));
            let v_hat = v[i] / (1.0 - b2.powi(step as i32));
            want[i] -= config.lr * m_hat / (v_hat.sqrt() + config.eps);
        }
    }
    let got = w.as_tensor().to_vec1::<f32>().unwrap();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((*g as f64 - w).abs() < 1e-6, "weight {i}: {g} vs {w}");
    }
}
