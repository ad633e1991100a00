//! The linear presence probe.

use candle_core::{Device, Tensor};
use hacr_types::SeededRng;
use hacr_vision::{PresenceProbe, ProbeConfig};

#[test]
fn the_probe_reads_a_linearly_coded_class_and_ignores_noise() {
    // Class 7 is present when feature 3 is high; features 0..2 are noise; class 8 never shows.
    let mut rng = SeededRng::new(9);
    let (n, d) = (600, 6);
    let mut data = Vec::new();
    let mut present = Vec::new();
    for _ in 0..n {
        let on = rng.below(2) == 1;
        for j in 0..d {
            let v = if j == 3 {
                if on {
                    2.0
                } else {
                    -2.0
                }
            } else {
                0.0
            } + rng.normal() * 0.7;
            data.push(v as f32);
        }
        present.push(if on { vec![7u16] } else { vec![] });
    }
    let x = Tensor::from_vec(data, (n, d), &Device::Cpu).unwrap();
    let (train, test) = (x.narrow(0, 0, 400).unwrap(), x.narrow(0, 400, 200).unwrap());
    let probe = PresenceProbe::fit(
        &train,
        &present[..400],
        ProbeConfig {
            epochs: 40,
            batch: 32,
            lr: 2e-2,
            ..ProbeConfig::default()
        },
    )
    .unwrap();
    let p: Vec<Vec<f32>> = probe.probabilities(&test).unwrap().to_vec2().unwrap();
    let right = p
        .iter()
        .zip(&present[400..])
        .filter(|(row, truth)| (row[7] > 0.5) != truth.is_empty())
        .count();
    assert!(right >= 190, "{right} of 200");
    assert!(p.iter().all(|row| row[8] < 0.2));
    // Rows and labels must agree in number.
    assert!(PresenceProbe::fit(&train, &present[..10], ProbeConfig::default()).is_err());
}
