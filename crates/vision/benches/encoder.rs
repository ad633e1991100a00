//! Criterion benchmarks of the compact encoder (default sizes, untrained weights: the cost does
//! not depend on them): encoding a batch of 32 300x300 frames (frame preparation included),
//! and one pre-training step of 32 frames. Frames per second are the throughput criterion
//! prints.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use hacr_types::{RgbFrame, SeededRng, FRAME_SIZE};
use hacr_vision::{
    encoder_pixels, AuxSample, ChannelShuffle, EncoderConfig, PretrainConfig, Sampling,
    VisualEncoder,
};

fn encoder(c: &mut Criterion) {
    let mut rng = SeededRng::new(5);
    let frames: Vec<RgbFrame> = (0..32)
        .map(|_| RgbFrame {
            size: FRAME_SIZE,
            pixels: (0..FRAME_SIZE * FRAME_SIZE)
                .map(|_| {
                    [
                        rng.below(256) as u8,
                        rng.below(256) as u8,
                        rng.below(256) as u8,
                    ]
                })
                .collect(),
        })
        .collect();
    let refs: Vec<&RgbFrame> = frames.iter().collect();
    let mut encoder = VisualEncoder::untrained(EncoderConfig::default(), 1).unwrap();
    let mut group = c.benchmark_group("encoder");
    group.sample_size(10);
    group.throughput(Throughput::Elements(32));
    group.bench_function("encode_batch_32", |b| {
        b.iter(|| encoder.encode(&refs, ChannelShuffle::IDENTITY).unwrap())
    });
    let samples: Vec<AuxSample> = frames
        .iter()
        .map(|f| AuxSample {
            pixels: encoder_pixels(f, ChannelShuffle::IDENTITY, Sampling::Point).unwrap(),
            occupied: (0..40)
                .map(|_| rng.below(119 * 49) as u16)
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect(),
        })
        .collect();
    let one_step = PretrainConfig {
        epochs: 1,
        batch: 32,
        ..PretrainConfig::default()
    };
    group.bench_function("pretrain_step_32", |b| {
        b.iter(|| {
            encoder
                .pretrain(&samples, one_step, |_, _, _, _| {})
                .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, encoder);
criterion_main!(benches);
