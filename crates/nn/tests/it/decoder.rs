//! The decoders' shared pieces: the masked loss, the copy draw, dropout and VL-Ground.

use candle_core::{Device, Tensor};
use hacr_nn::decoder::{copy_for, masked_cross_entropy, vl_ground, Dropout};
use hacr_types::SeededRng;

#[test]
fn the_loss_averages_over_valid_positions_only() {
    let device = Device::Cpu;
    // Two positions; the second is padding whose logits are wild.
    let logits = Tensor::new(&[[[2.0f32, 0.0], [100.0, -100.0]]], &device).unwrap();
    let labels = Tensor::new(&[[0u32, 1]], &device).unwrap();
    let mask = Tensor::new(&[[1.0f32, 0.0]], &device).unwrap();
    let (loss, right) = masked_cross_entropy(&logits, &labels, &mask).unwrap();
    let want = (1.0 + (-2.0f32).exp()).ln();
    assert!((loss.to_scalar::<f32>().unwrap() - want).abs() < 1e-6);
    assert_eq!(right, 1.0);
    let none = Tensor::zeros((1, 2), candle_core::DType::F32, &device).unwrap();
    let (loss, right) = masked_cross_entropy(&logits, &labels, &none).unwrap();
    assert_eq!((loss.to_scalar::<f32>().unwrap(), right), (0.0, 0.0));
}

#[test]
fn the_copy_draw_is_fixed_per_trajectory_and_epoch_and_spreads_over_copies() {
    assert_eq!(copy_for(1, 0, "a", 1), 0);
    let draws: Vec<usize> = (0..40).map(|e| copy_for(1, e, "a", 3)).collect();
    assert_eq!(
        draws,
        (0..40).map(|e| copy_for(1, e, "a", 3)).collect::<Vec<_>>()
    );
    assert!((0..3).all(|c| draws.contains(&c)), "{draws:?}");
}

#[test]
fn dropout_is_seeded_and_scales_what_it_keeps() {
    let x = Tensor::ones((4, 50), candle_core::DType::F32, &Device::Cpu).unwrap();
    let draw = |seed| {
        let mut rng = SeededRng::new(seed);
        let mut d = Dropout {
            p: 0.5,
            rng: &mut rng,
        };
        d.apply(&x)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let a = draw(3);
    assert_eq!(a, draw(3));
    assert_ne!(a, draw(4));
    assert!(a.iter().all(|&v| v == 0.0 || v == 2.0));
    let kept = a.iter().filter(|&&v| v > 0.0).count();
    assert!((60..140).contains(&kept), "{kept}");
}

#[test]
fn vl_ground_gives_unit_filter_responses_per_cell() {
    // One filter along channel 0 of two channels: its response at a cell is that cell's
    // channel-0 value over sqrt(2).
    let raw = Tensor::new(&[[10.0f32, 0.0]], &Device::Cpu).unwrap();
    let features = Tensor::new(&[[[1.0f32, 2.0, 3.0], [5.0, 5.0, 5.0]]], &Device::Cpu).unwrap();
    let out = vl_ground(&raw, &features, 1)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    let s = 2f32.sqrt();
    for (got, want) in out[0].iter().zip([1.0 / s, 2.0 / s, 3.0 / s]) {
        assert!((got - want).abs() < 1e-5, "{got} {want}");
    }
}
