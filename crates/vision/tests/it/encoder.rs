//! The compact encoder's input, target, pre-training and checkpoint.

use hacr_types::{RgbFrame, SeededRng};
use hacr_vision::{
    encoder_pixels, occupancy, AuxSample, ChannelShuffle, EncoderConfig, PretrainConfig, Sampling,
    VisionError, VisualEncoder, CELLS,
};

use crate::square_frame;

#[test]
fn frames_are_box_averaged_to_100_and_channel_first() {
    // Alternating columns of 0 and 255 in red average to 85 or 170 per 3-pixel box; green is
    // constant, blue follows the rows.
    let mut pixels = Vec::new();
    for r in 0..300 {
        for c in 0..300 {
            pixels.push([if c % 3 == 0 { 255 } else { 0 }, 40, (r / 3) as u8]);
        }
    }
    let frame = RgbFrame { size: 300, pixels };
    let x = encoder_pixels(&frame, ChannelShuffle::IDENTITY, Sampling::Box).unwrap();
    assert_eq!(x.len(), 3 * 100 * 100);
    assert!(x[..10_000].iter().all(|&v| v == 85));
    assert!(x[10_000..20_000].iter().all(|&v| v == 40));
    assert_eq!(x[20_000 + 37 * 100 + 5], 37);
    // A shuffle moves whole planes.
    let y = encoder_pixels(&frame, ChannelShuffle { order: [2, 0, 1] }, Sampling::Box).unwrap();
    assert_eq!(&y[10_000..20_000], &x[..10_000]);
    assert_eq!(&y[..10_000], &x[20_000..]);
}

#[test]
fn point_sampling_takes_each_block_s_centre_and_passes_a_100_frame_through() {
    // Red marks the column within each 3-pixel block, blue the row block: the centre pixel of
    // block (r, c) is at (3r + 1, 3c + 1), red 1 there.
    let mut pixels = Vec::new();
    for r in 0..300 {
        for c in 0..300 {
            pixels.push([(c % 3) as u8, (r % 3) as u8 * 10, (r / 3) as u8]);
        }
    }
    let frame = RgbFrame { size: 300, pixels };
    let x = encoder_pixels(&frame, ChannelShuffle::IDENTITY, Sampling::Point).unwrap();
    assert!(x[..10_000].iter().all(|&v| v == 1));
    assert!(x[10_000..20_000].iter().all(|&v| v == 10));
    assert_eq!(x[20_000 + 37 * 100 + 5], 37);
    // A frame at the input size is its own input under either rule.
    let small = RgbFrame {
        size: 100,
        pixels: (0..10_000)
            .map(|i| [(i % 251) as u8, (i / 100) as u8, 7])
            .collect(),
    };
    for sampling in [Sampling::Point, Sampling::Box] {
        let x = encoder_pixels(&small, ChannelShuffle::IDENTITY, sampling).unwrap();
        assert_eq!(x[123], small.pixels[123][0]);
        assert_eq!(x[10_000 + 4_321], small.pixels[4_321][1]);
    }
}

#[test]
fn a_configuration_without_sampling_reads_as_the_box_average_it_was_trained_with() {
    let old: EncoderConfig =
        serde_json::from_str(r#"{"widths": [24, 48, 64, 64], "channels": 64}"#).unwrap();
    assert_eq!(old.sampling, Sampling::Box);
    assert_eq!(old.view_side(), 300);
    assert_eq!(EncoderConfig::default().sampling, Sampling::Point);
    assert_eq!(EncoderConfig::default().view_side(), 100);
}

#[test]
fn the_frozen_encoder_gives_the_graph_s_features_bit_for_bit() {
    let encoder = VisualEncoder::untrained(EncoderConfig::default(), 9).unwrap();
    let mut rng = SeededRng::new(4);
    let pixels: Vec<Vec<u8>> = (0..5)
        .map(|_| (0..30_000).map(|_| rng.below(256) as u8).collect())
        .collect();
    let refs: Vec<&[u8]> = pixels.iter().map(Vec::as_slice).collect();
    let frozen = encoder.encode_pixels(&refs).unwrap();
    let graph = encoder.encode_pixels_graph(&refs).unwrap();
    assert_eq!(frozen.dims(), &[5, 64, 7, 7]);
    let (a, b) = (
        frozen.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        graph.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
    );
    assert!(a.iter().any(|&v| v > 0.0));
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
}

#[test]
fn small_frames_are_refused_by_size() {
    let frame = RgbFrame {
        size: 64,
        pixels: vec![[0; 3]; 64 * 64],
    };
    let err = encoder_pixels(&frame, ChannelShuffle::IDENTITY, Sampling::Point).unwrap_err();
    assert!(
        matches!(err, VisionError::FrameSize { min: 100, got: 64 }),
        "{err}"
    );
}

#[test]
fn occupancy_marks_the_cells_a_class_covers() {
    // Class 5 fills rows 0..86 x columns 0..43 (cells (0,0) and (1,0)); class 9 touches cell
    // (3,3) with a 4x4 sliver, under 1/32 of the cell, and with a 10x10 patch in cell (6,6).
    let mut classes = vec![0u32; 300 * 300];
    for r in 0..86 {
        for c in 0..43 {
            classes[r * 300 + c] = 5;
        }
    }
    for r in 130..134 {
        for c in 130..134 {
            classes[r * 300 + c] = 9;
        }
    }
    for r in 280..290 {
        for c in 280..290 {
            classes[r * 300 + c] = 9;
        }
    }
    let occupied = occupancy(&classes, 300);
    let expected: Vec<u16> = vec![
        (5 * CELLS) as u16,
        (5 * CELLS + 7) as u16,
        (9 * CELLS + 48) as u16,
    ];
    assert_eq!(occupied, expected);
}

/// Toy frames: a square of one of three colours (classes 1, 2, 3) somewhere on grey.
fn toy_samples(n: usize, seed: u64) -> Vec<AuxSample> {
    let colours = [[220, 40, 40], [40, 200, 60], [50, 60, 230]];
    let mut rng = SeededRng::new(seed);
    (0..n)
        .map(|_| {
            let k = rng.below(3);
            let (row, col) = (rng.below(200), rng.below(200));
            let frame = square_frame([128, 128, 128], colours[k], (row, col), 100);
            let mut classes = vec![0u32; 300 * 300];
            for r in row..row + 100 {
                for c in col..col + 100 {
                    classes[r * 300 + c] = k as u32 + 1;
                }
            }
            AuxSample {
                pixels: encoder_pixels(&frame, ChannelShuffle::IDENTITY, Sampling::Box).unwrap(),
                occupied: occupancy(&classes, 300),
            }
        })
        .collect()
}

#[test]
fn pretraining_learns_where_each_class_is_and_reloads_exactly() {
    let config = EncoderConfig {
        widths: [8, 16, 16, 16],
        channels: 16,
        sampling: Sampling::Box,
    };
    let train = toy_samples(192, 1);
    let held_out = toy_samples(48, 2);
    let mut encoder = VisualEncoder::untrained(config, 3).unwrap();
    let before = encoder.evaluate(&held_out).unwrap();
    let epochs = encoder
        .pretrain(
            &train,
            PretrainConfig {
                epochs: 10,
                batch: 16,
                lr: 5e-3,
                seed: 4,
                positive_weight: 4.0,
            },
            |_, _, _, _| {},
        )
        .unwrap();
    assert!(
        epochs.last().unwrap().loss < epochs[0].loss * 0.5,
        "{epochs:?}"
    );
    let after = encoder.evaluate(&held_out).unwrap();
    assert!(
        after.f1 > 0.6 && after.f1 > before.f1 + 0.3,
        "before {before:?}, after {after:?}"
    );
    assert!(after.accuracy > after.all_empty_accuracy, "{after:?}");

    let dir = tempfile::tempdir().unwrap();
    encoder
        .save(dir.path(), Default::default(), Default::default())
        .unwrap();
    let loaded = VisualEncoder::load(dir.path()).unwrap();
    let frame = square_frame([128; 3], [220, 40, 40], (10, 10), 100);
    let a = encoder.encode(&[&frame], ChannelShuffle::IDENTITY).unwrap();
    let b = loaded.encode(&[&frame], ChannelShuffle::IDENTITY).unwrap();
    assert_eq!(a.dims(), &[1, 16, 7, 7]);
    let (a, b): (Vec<f32>, Vec<f32>) = (
        a.flatten_all().unwrap().to_vec1().unwrap(),
        b.flatten_all().unwrap().to_vec1().unwrap(),
    );
    assert_eq!(a, b);
}

#[test]
fn the_same_seed_gives_the_same_encoder_and_another_seed_another() {
    let frame = square_frame([30, 60, 90], [200, 10, 10], (50, 120), 60);
    let encode = |seed| {
        VisualEncoder::untrained(EncoderConfig::default(), seed)
            .unwrap()
            .encode(&[&frame], ChannelShuffle::IDENTITY)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let a = encode(1);
    assert_eq!(a.len(), 64 * 49);
    assert_eq!(a, encode(1));
    assert_ne!(a, encode(2));
}

#[test]
fn a_checkpoint_of_another_shape_or_component_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let encoder = VisualEncoder::untrained(EncoderConfig::default(), 1).unwrap();
    encoder
        .save(dir.path(), Default::default(), Default::default())
        .unwrap();
    // Another width in config.json than the weights have: the tensor and both shapes named.
    let config_path = dir.path().join("config.json");
    let text = std::fs::read_to_string(&config_path)
        .unwrap()
        .replacen("24", "20", 1);
    std::fs::write(&config_path, text).unwrap();
    let err = VisualEncoder::load(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("tensor encoder.conv") && err.contains("but the model expects"),
        "{err}"
    );
    // A folder without a manifest.
    std::fs::remove_file(dir.path().join("manifest.json")).unwrap();
    let err = VisualEncoder::load(dir.path()).unwrap_err().to_string();
    assert!(err.contains("manifest.json is missing"), "{err}");
}

#[test]
fn an_interrupted_pretraining_resumes_to_the_uninterrupted_weights() {
    let config = EncoderConfig {
        widths: [4, 4, 4, 4],
        channels: 4,
        sampling: Sampling::Box,
    };
    let samples = toy_samples(24, 5);
    let train = PretrainConfig {
        epochs: 3,
        batch: 8,
        lr: 5e-3,
        seed: 6,
        positive_weight: 4.0,
    };
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    // The folder as it stood after epoch 0 is copied aside, as if the run had stopped there.
    let mut uninterrupted = VisualEncoder::untrained(config, 6).unwrap();
    let (all, resumed) = uninterrupted
        .pretrain_into(
            &whole,
            &samples,
            train,
            false,
            &Default::default(),
            |e, s, _, _| {
                if e == 1 && s == 0 {
                    std::fs::create_dir_all(&cut).unwrap();
                    for entry in std::fs::read_dir(&whole).unwrap() {
                        let path = entry.unwrap().path();
                        std::fs::copy(&path, cut.join(path.file_name().unwrap())).unwrap();
                    }
                }
            },
        )
        .unwrap();
    assert_eq!((all.len(), resumed), (3, 0));
    // Resumes the run copied aside on a fresh encoder of `config`.
    let resume = |config: EncoderConfig, train: PretrainConfig| {
        VisualEncoder::untrained(config, 6).unwrap().pretrain_into(
            &cut,
            &samples,
            train,
            true,
            &Default::default(),
            |_, _, _, _| {},
        )
    };
    let (epochs, resumed) = resume(config, train).unwrap();
    assert_eq!((epochs, resumed), (all, 1));
    assert_eq!(
        std::fs::read(cut.join("model.safetensors")).unwrap(),
        std::fs::read(whole.join("model.safetensors")).unwrap()
    );
    // The finished run reloads as an encoder; another model or other settings are refused.
    VisualEncoder::load(&cut).unwrap();
    let refused = |config: EncoderConfig, train: PretrainConfig| {
        resume(config, train).unwrap_err().to_string()
    };
    let wider = EncoderConfig {
        channels: 8,
        ..config
    };
    let err = refused(wider, train);
    assert!(
        err.contains("cannot resume") && err.contains("config.json"),
        "{err}"
    );
    let err = refused(config, PretrainConfig { seed: 7, ..train });
    assert!(err.contains("train_state.json"), "{err}");
}

#[test]
fn the_blank_backbone_gives_zeros_of_its_channels_whatever_the_frame() {
    let blank = hacr_vision::Backbone::Blank { channels: 12 };
    assert_eq!(blank.channels(), 12);
    let a = square_frame([0, 0, 0], [200, 10, 10], (3, 3), 40);
    let b = square_frame([90, 90, 90], [10, 200, 90], (100, 50), 80);
    let features = blank.encode(&[&a, &b], ChannelShuffle::IDENTITY).unwrap();
    assert_eq!(features.dims(), &[2, 12, 7, 7]);
    let values: Vec<f32> = features.flatten_all().unwrap().to_vec1().unwrap();
    assert!(values.iter().all(|&v| v == 0.0));
}
