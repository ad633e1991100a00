//! The im2col convolution, upsampling and cross-entropy ops against candle's own, values and
//! gradients.

use candle_core::{DType, Device, Shape, Tensor, Var};
use hacr_nn::conv::{cell_cross_entropy, conv2d, upsample2, ConvGeometry};
use hacr_types::SeededRng;

/// A tensor of normal values with mean 0 and deviation `std` from `rng`, so that every run
/// checks the same numbers.
fn randn(shape: impl Into<Shape>, std: f64, rng: &mut SeededRng) -> Tensor {
    let shape = shape.into();
    let values: Vec<f32> = (0..shape.elem_count())
        .map(|_| (std * rng.normal()) as f32)
        .collect();
    Tensor::from_vec(values, shape, &Device::Cpu).unwrap()
}

/// A variable of [`randn`] values.
fn var_randn(shape: impl Into<Shape>, std: f64, rng: &mut SeededRng) -> Var {
    Var::from_tensor(&randn(shape, std, rng)).unwrap()
}

fn close(a: &Tensor, b: &Tensor, tol: f32) {
    let (a, b): (Vec<f32>, Vec<f32>) = (
        a.flatten_all().unwrap().to_vec1().unwrap(),
        b.flatten_all().unwrap().to_vec1().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(worst < tol, "largest difference {worst}");
}

/// Two losses agree in value and in their gradient with respect to `logits`.
fn same_loss_and_gradient(ours: &Tensor, theirs: &Tensor, logits: &Var) {
    close(ours, theirs, 1e-5);
    let g1 = ours.backward().unwrap();
    let g2 = theirs.backward().unwrap();
    close(
        g1.get(logits.as_tensor()).unwrap(),
        g2.get(logits.as_tensor()).unwrap(),
        1e-5,
    );
}

/// Gradients of a weighted sum of `y`, so that every output's gradient differs.
fn weighted_grads(y: &Tensor, weights: &Tensor) -> candle_core::backprop::GradStore {
    (y * weights)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap()
}

#[test]
fn the_convolution_matches_candles_in_value_and_gradient() {
    let mut rng = SeededRng::new(1);
    for (cin, cout, side, k, stride, dilation, relu) in [
        (3, 4, 9, 3, 2, 1, true),
        (2, 3, 7, 3, 1, 2, false),
        (4, 2, 5, 1, 1, 1, true),
        (2, 2, 8, 3, 2, 1, false),
    ] {
        let x = var_randn((2, cin, side, side), 1.0, &mut rng);
        let w = var_randn((cout, cin * k * k), 1.0, &mut rng);
        let b = var_randn(cout, 1.0, &mut rng);
        let pad = dilation * (k / 2);
        let g = ConvGeometry {
            k,
            stride,
            dilation,
            pad,
        };
        let ours = conv2d(x.as_tensor(), w.as_tensor(), b.as_tensor(), g, relu).unwrap();
        let kernel = w.as_tensor().reshape((cout, cin, k, k)).unwrap();
        let mut theirs = x
            .as_tensor()
            .conv2d(&kernel, pad, stride, dilation, 1)
            .unwrap()
            .broadcast_add(&b.as_tensor().reshape((1, cout, 1, 1)).unwrap())
            .unwrap();
        if relu {
            theirs = theirs.relu().unwrap();
        }
        close(&ours, &theirs, 1e-4);
        let weights = randn(ours.shape(), 1.0, &mut rng);
        let (g1, g2) = (
            weighted_grads(&ours, &weights),
            weighted_grads(&theirs, &weights),
        );
        for v in [&x, &w, &b] {
            close(
                g1.get(v.as_tensor()).unwrap(),
                g2.get(v.as_tensor()).unwrap(),
                1e-3,
            );
        }
    }
}

#[test]
fn upsampling_and_cross_entropy_match_candles() {
    let dev = Device::Cpu;
    let mut rng = SeededRng::new(2);
    let x = var_randn((2, 3, 4, 4), 1.0, &mut rng);
    let ours = upsample2(x.as_tensor(), 7, 7).unwrap();
    let theirs = x
        .as_tensor()
        .upsample_nearest2d(8, 8)
        .unwrap()
        .narrow(2, 0, 7)
        .unwrap()
        .narrow(3, 0, 7)
        .unwrap();
    close(&ours, &theirs, 1e-6);
    let weights = randn((2, 3, 7, 7), 1.0, &mut rng);
    let (g1, g2) = (
        weighted_grads(&ours, &weights),
        weighted_grads(&theirs, &weights),
    );
    close(
        g1.get(x.as_tensor()).unwrap(),
        g2.get(x.as_tensor()).unwrap(),
        1e-5,
    );

    let logits = var_randn((2, 5, 3, 3), 2.0, &mut rng);
    let labels: Vec<u32> = (0..18).map(|i| (i * 7 % 5) as u32).collect();
    let labels = Tensor::new(labels.as_slice(), &dev).unwrap();
    let ours = cell_cross_entropy(logits.as_tensor(), &labels, None).unwrap();
    let flat = logits
        .as_tensor()
        .permute((0, 2, 3, 1))
        .unwrap()
        .reshape((18, 5))
        .unwrap();
    let theirs = candle_nn::loss::cross_entropy(&flat, &labels).unwrap();
    same_loss_and_gradient(&ours, &theirs, &logits);
    assert_eq!(ours.dtype(), DType::F32);
    // With class weights: PyTorch's weighted mean, written out with candle's ops.
    let weights = [0.5f32, 2.0, 1.0, 3.0, 0.25];
    let ours = cell_cross_entropy(logits.as_tensor(), &labels, Some(&weights)).unwrap();
    let per_cell_weight = Tensor::new(&weights, &dev)
        .unwrap()
        .index_select(&labels, 0)
        .unwrap();
    let nll = candle_nn::ops::log_softmax(&flat, 1)
        .unwrap()
        .gather(&labels.unsqueeze(1).unwrap(), 1)
        .unwrap()
        .squeeze(1)
        .unwrap()
        .neg()
        .unwrap();
    let theirs = ((nll * &per_cell_weight).unwrap().sum_all().unwrap()
        / f64::from(
            per_cell_weight
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
        ))
    .unwrap();
    same_loss_and_gradient(&ours, &theirs, &logits);
}
