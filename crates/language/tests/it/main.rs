//! Integration tests of hacr-language, one binary.

mod bilstm;
mod cell_op;
mod checkpoint;
mod text;
mod training;

use candle_core::{Device, Tensor};
use hacr_types::SeededRng;

/// A (B, T, I) tensor of seeded normal values.
pub fn randn(shape: (usize, usize, usize), seed: u64) -> Tensor {
    let mut rng = SeededRng::new(seed);
    let n = shape.0 * shape.1 * shape.2;
    let data: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
    Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
}

/// A (B, T) prefix mask for the given lengths.
pub fn prefix_mask(lengths: &[usize], t: usize) -> Tensor {
    let mut data = vec![0f32; lengths.len() * t];
    for (b, &len) in lengths.iter().enumerate() {
        data[b * t..b * t + len].fill(1.0);
    }
    Tensor::from_vec(data, (lengths.len(), t), &Device::Cpu).unwrap()
}

/// Largest absolute value of a tensor.
pub fn max_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Largest absolute difference between two tensors of one shape.
pub fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    max_abs(&(a - b).unwrap())
}
