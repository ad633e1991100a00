//! One training step of an interaction policy: batch 16 of expert runs of 4 steps, 16-token
//! instructions, the compact encoder's 64 x 7 x 7 features, Adam; at the small default sizes
//! and at the paper's, for both presets.

use std::collections::BTreeMap;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use hacr_interaction_policies::{
    PolicyConfig, PolicyKind, PolicyModel, PolicySample, PolicyTrainConfig, Preset, RunFrames,
    Sizes,
};
use hacr_language::Vocab;
use hacr_types::{LowAction, ObjectClass, SubgoalKind};

fn samples(channels: usize) -> Vec<PolicySample> {
    let apple = ObjectClass::from_name("Apple").unwrap();
    let fridge = ObjectClass::from_name("Fridge").unwrap();
    (0..16)
        .map(|i| PolicySample {
            run: Arc::new(RunFrames {
                key: format!("bench-{i}"),
                subgoal: 1,
                kind: SubgoalKind::Pickup,
                actions: vec![LowAction::Open, LowAction::Pickup, LowAction::Close],
                classes: vec![fridge, apple, fridge],
                held: ObjectClass::BACKGROUND,
                object: ObjectClass::BACKGROUND,
                features: vec![(0..4 * channels * 49)
                    .map(|k| ((k * 7 + i) % 13) as f32 / 13.0)
                    .collect()],
            }),
            instruction:
                "open the fridge and take the apple out of it then close the fridge door again now"
                    .into(),
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let data = samples(64);
    let vocab = Vocab::build(data.iter().map(|s| s.instruction.as_str()), 1);
    let dir = tempfile::tempdir().unwrap();
    let train = PolicyTrainConfig {
        epochs: 1,
        batch: 16,
        ..PolicyTrainConfig::default()
    };
    for (name, sizes, preset) in [
        ("small paper", Sizes::SMALL, Preset::Paper),
        ("small mcr_parity", Sizes::SMALL, Preset::McrParity),
        ("paper-size paper", Sizes::PAPER, Preset::Paper),
    ] {
        let config = PolicyConfig::new(
            PolicyKind::One(SubgoalKind::Pickup),
            preset,
            sizes,
            vocab.len(),
            64,
        );
        let mut model = PolicyModel::untrained(&config, vocab.clone(), 1).unwrap();
        c.bench_function(&format!("policy train step ({name})"), |b| {
            b.iter(|| {
                model
                    .train_into(
                        dir.path(),
                        &data,
                        train,
                        false,
                        &BTreeMap::new(),
                        |_, _, _, _| {},
                    )
                    .unwrap()
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
