//! Tests of the ResNet-18 trunk against candle-transformers, of its weight loading and of the
//! ImageNet preprocessing.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::{VarBuilder, VarMap};
use hacr_types::RgbFrame;
use hacr_vision::resnet::expected_tensors;
use hacr_vision::{imagenet_input, ResNet18Trunk, VisionError};

/// A small linear congruential generator, so the test weights are the same on every run.
struct Lcg(u64);

impl Lcg {
    /// Returns a value uniformly spread over [-1, 1).
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    /// Returns `n` values spread over [-scale, scale).
    fn values(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

/// Fills every variable of a ResNet-18 with deterministic values of a healthy magnitude.
///
/// Convolution weights get a He-like scale so activations neither vanish nor explode through
/// the 17 convolutions; BatchNorm variances stay positive.
fn fill_varmap(varmap: &VarMap, seed: u64) {
    let mut rng = Lcg(seed);
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        let n: usize = dims.iter().product();
        let values = if name.ends_with("running_var") {
            rng.values(n, 0.4).into_iter().map(|v| 1.0 + v).collect()
        } else if name.ends_with("running_mean") || name.ends_with("bias") {
            rng.values(n, 0.1)
        } else if dims.len() == 4 {
            let fan_in = (dims[1] * dims[2] * dims[3]) as f32;
            rng.values(n, (6.0 / fan_in).sqrt())
        } else if dims.len() == 1 {
            rng.values(n, 0.2).into_iter().map(|v| 1.0 + v).collect()
        } else {
            rng.values(n, 0.05)
        };
        let tensor = Tensor::from_vec(values, dims, &Device::Cpu).unwrap();
        var.set(&tensor).unwrap();
    }
}

/// Builds candle-transformers' ResNet-18 with a 10-class head on a filled VarMap, saves it to
/// `path` and returns candle-transformers' pooled trunk on the same weights.
fn write_reference_weights(path: &Path) -> candle_nn::Func<'static> {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    // Building the classifier version first puts fc.weight and fc.bias in the file, which the
    // trunk must ignore; the no-final-layer version then reuses the same variables.
    candle_transformers::models::resnet::resnet18(10, vb.clone()).unwrap();
    let pooled = candle_transformers::models::resnet::resnet18_no_final_layer(vb).unwrap();
    fill_varmap(&varmap, 42);
    varmap.save(path).unwrap();
    pooled
}

/// Saves the expected tensors, filled with zeros, after letting `edit` change the map.
fn write_edited_weights(path: &Path, edit: impl FnOnce(&mut HashMap<String, Tensor>)) {
    let mut tensors: HashMap<String, Tensor> = expected_tensors()
        .into_iter()
        .map(|(name, shape)| {
            let tensor = Tensor::zeros(shape, DType::F32, &Device::Cpu).unwrap();
            (name, tensor)
        })
        .collect();
    edit(&mut tensors);
    candle_core::safetensors::save(&tensors, path).unwrap();
}

/// Returns the `Weights` error message of a failed load, panicking on anything else.
fn weights_message(path: &Path) -> String {
    match ResNet18Trunk::load(path) {
        Err(err @ VisionError::Weights { .. }) => {
            eprintln!("{err}");
            err.to_string()
        }
        Err(other) => panic!("expected a weights error, got {other}"),
        Ok(_) => panic!("loading {} should fail", path.display()),
    }
}

#[test]
fn trunk_matches_candle_transformers_resnet18() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("resnet18.safetensors");
    let reference = write_reference_weights(&path);
    let trunk = ResNet18Trunk::load(&path).unwrap();

    let mut rng = Lcg(7);
    let input = Tensor::from_vec(
        rng.values(2 * 3 * 224 * 224, 2.0),
        (2, 3, 224, 224),
        &Device::Cpu,
    )
    .unwrap();

    let started = Instant::now();
    let features = trunk.forward(&input).unwrap();
    eprintln!("trunk forward on (2, 3, 224, 224): {:?}", started.elapsed());
    assert_eq!(features.dims(), &[2, 512, 7, 7]);

    let ours = features.mean(D::Minus1).unwrap().mean(D::Minus1).unwrap();
    let theirs = input.apply(&reference).unwrap();
    assert_eq!(theirs.dims(), &[2, 512]);

    let ours = ours.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let theirs = theirs.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let scale = theirs.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(scale > 1e-3, "the reference features are all near zero");
    let worst = ours
        .iter()
        .zip(&theirs)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("largest feature {scale}, largest difference {worst}");
    for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        let tolerance = 1e-4 * b.abs().max(scale * 1e-2);
        assert!(
            (a - b).abs() <= tolerance,
            "feature {i}: trunk {a}, reference {b}"
        );
    }
}

#[test]
fn single_image_forward_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("resnet18.safetensors");
    write_reference_weights(&path);
    let trunk = ResNet18Trunk::load(&path).unwrap();
    let input = Tensor::zeros((1, 3, 224, 224), DType::F32, &Device::Cpu).unwrap();
    trunk.forward(&input).unwrap();
    let started = Instant::now();
    let features = trunk.forward(&input).unwrap();
    eprintln!("trunk forward on (1, 3, 224, 224): {:?}", started.elapsed());
    assert_eq!(features.dims(), &[1, 512, 7, 7]);
}

#[test]
fn missing_tensor_is_named_with_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing.safetensors");
    write_edited_weights(&path, |tensors| {
        tensors.remove("layer3.0.downsample.0.weight");
    });
    let message = weights_message(&path);
    assert!(message.contains(&path.display().to_string()), "{message}");
    assert!(
        message.contains(
            "tensor layer3.0.downsample.0.weight is missing (expected shape [256, 128, 1, 1])"
        ),
        "{message}"
    );
}

#[test]
fn wrongly_shaped_tensor_names_both_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shape.safetensors");
    write_edited_weights(&path, |tensors| {
        let wrong = Tensor::zeros((64, 3, 3, 3), DType::F32, &Device::Cpu).unwrap();
        tensors.insert("conv1.weight".to_string(), wrong);
    });
    let message = weights_message(&path);
    assert!(message.contains(&path.display().to_string()), "{message}");
    assert!(
        message.contains("tensor conv1.weight has shape [64, 3, 3, 3], expected [64, 3, 7, 7]"),
        "{message}"
    );
}

#[test]
fn nonexistent_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-such-file.safetensors");
    let message = weights_message(&path);
    assert!(message.contains(&path.display().to_string()), "{message}");
}

#[test]
fn complete_zero_file_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zeros.safetensors");
    write_edited_weights(&path, |_| {});
    ResNet18Trunk::load(&path).unwrap();
}

/// Builds a square frame whose pixel at (x, y) is `colour(x, y)`.
fn frame(size: usize, colour: impl Fn(usize, usize) -> [u8; 3]) -> RgbFrame {
    let rgb = (0..size * size)
        .map(|i| colour(i % size, i / size))
        .collect();
    RgbFrame { size, pixels: rgb }
}

#[test]
fn mean_coloured_frame_normalises_to_zero() {
    let grey = frame(300, |_, _| [124, 116, 104]);
    let input = imagenet_input(&[&grey, &grey], &Device::Cpu).unwrap();
    assert_eq!(input.dims(), &[2, 3, 224, 224]);
    let values = input.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let worst = values.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(worst < 0.02, "largest value {worst}");
}

#[test]
fn half_black_half_white_frame_keeps_its_split() {
    let split = frame(300, |x, _| if x < 150 { [0; 3] } else { [255; 3] });
    let input = imagenet_input(&[&split], &Device::Cpu).unwrap();
    assert_eq!(input.dims(), &[1, 3, 224, 224]);
    let red = input
        .get(0)
        .unwrap()
        .get(0)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    let black = (0.0 - 0.485) / 0.229;
    let white = (1.0 - 0.485) / 0.229;
    for row in &red {
        assert!((row[0] - black).abs() < 1e-3, "left column {}", row[0]);
        assert!((row[223] - white).abs() < 1e-3, "right column {}", row[223]);
        assert!(
            (row[111] - black).abs() < 1e-3,
            "last left-half column {}",
            row[111]
        );
        assert!(
            (row[112] - white).abs() < 1e-3,
            "first right-half column {}",
            row[112]
        );
    }
}

#[test]
fn frames_of_other_sizes_resize_to_224() {
    let small = frame(5, |x, y| [(x * 50) as u8, (y * 50) as u8, 0]);
    let large = frame(500, |x, y| [(x % 256) as u8, (y % 256) as u8, 7]);
    let exact = frame(224, |_, _| [10, 20, 30]);
    let input = imagenet_input(&[&small, &large, &exact], &Device::Cpu).unwrap();
    assert_eq!(input.dims(), &[3, 3, 224, 224]);
    // A 224x224 frame maps each output pixel onto one input pixel, so nothing is blended.
    let blue = input.get(2).unwrap().get(2).unwrap().flatten_all().unwrap();
    let expected = (30.0 / 255.0 - 0.406) / 0.225;
    for v in blue.to_vec1::<f32>().unwrap() {
        assert!((v - expected).abs() < 1e-5);
    }
}

#[test]
fn malformed_frame_is_an_error() {
    let bad = RgbFrame {
        size: 4,
        pixels: vec![[0; 3]; 15],
    };
    assert!(imagenet_input(&[&bad], &Device::Cpu).is_err());
    let empty = RgbFrame {
        size: 0,
        pixels: Vec::new(),
    };
    assert!(imagenet_input(&[&empty], &Device::Cpu).is_err());
}
