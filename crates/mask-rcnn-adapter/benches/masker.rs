//! Criterion benchmarks of the learned masker (default sizes, untrained weights): one 300x300
//! frame's instances, scored by mean class probability and by a region classifier, and one
//! training step of 16 frames. Frames per second are the throughput criterion prints.
//!
//! The segmenter's cost does not depend on its weights; the region classifier's grows with the
//! proposals, and an untrained segmenter on a noise frame makes thousands of them where a
//! trained one on a rendered frame makes about a hundred, so `instances_300_regions` is a
//! worst case.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use hacr_mask_rcnn_adapter::regions::RegionHead;
use hacr_mask_rcnn_adapter::segmenter::OUTPUT_SIZE;
use hacr_mask_rcnn_adapter::{LearnedMasker, MaskerTrainConfig, SegSample};
use hacr_types::{ObjectClass, ObjectMasker, Observation, RgbFrame, SeededRng, FRAME_SIZE};

fn masker(c: &mut Criterion) {
    let mut rng = SeededRng::new(5);
    let frame = RgbFrame {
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
    };
    let seen = Observation {
        rgb: frame.clone(),
        failure: None,
        instances: None,
    };
    let mut masker = LearnedMasker::untrained(Default::default(), 1).unwrap();
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mut group = c.benchmark_group("masker");
    group.sample_size(10);
    group.throughput(Throughput::Elements(1));
    group.bench_function("instances_300", |b| {
        b.iter(|| masker.instances(&seen, apple).unwrap())
    });
    let mut scored = LearnedMasker::untrained(Default::default(), 1).unwrap();
    scored.set_regions(Some(RegionHead::untrained(1, true).unwrap()));
    group.bench_function("instances_300_regions", |b| {
        b.iter(|| scored.instances(&seen, apple).unwrap())
    });
    let samples: Vec<SegSample> = (0..16)
        .map(|_| SegSample {
            frame: frame.clone(),
            boundaries: Vec::new(),
            labels: (0..OUTPUT_SIZE * OUTPUT_SIZE)
                .map(|_| rng.below(119) as u32)
                .collect(),
        })
        .collect();
    let one_step = MaskerTrainConfig {
        epochs: 1,
        batch: 16,
        ..MaskerTrainConfig::default()
    };
    group.throughput(Throughput::Elements(16));
    group.bench_function("train_step_16", |b| {
        b.iter(|| masker.train(&samples, one_step, |_, _, _, _| {}).unwrap())
    });
    group.finish();
}

criterion_group!(benches, masker);
criterion_main!(benches);
