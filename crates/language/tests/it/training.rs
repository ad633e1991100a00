//! Training a small classifier: it learns, it is deterministic, and resuming replays exactly.

use hacr_language::{
    train_text_classifier, AdamConfig, LoadedClassifier, LstmKernel, ModelSizes, TrainConfig,
    TrainJob,
};
use hacr_types::SeededRng;

/// A toy task: the label is which of three keywords the sentence contains.
fn toy_data(n: usize, seed: u64) -> (Vec<String>, Vec<u32>) {
    let mut rng = SeededRng::new(seed);
    let fillers = [
        "the", "a", "walk", "then", "turn", "left", "right", "go", "to", "near",
    ];
    let keywords = ["apple", "fridge", "lamp"];
    let mut texts = Vec::new();
    let mut labels = Vec::new();
    for _ in 0..n {
        let label = rng.below(3);
        let len = 2 + rng.below(6);
        let pos = rng.below(len);
        let words: Vec<&str> = (0..len)
            .map(|i| {
                if i == pos {
                    keywords[label]
                } else {
                    fillers[rng.below(fillers.len())]
                }
            })
            .collect();
        texts.push(words.join(" "));
        labels.push(label as u32);
    }
    (texts, labels)
}

fn train_config(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        batch_size: 16,
        adam: AdamConfig {
            lr: 5e-3,
            ..AdamConfig::default()
        },
        lr_decay_epochs: vec![3],
        lr_decay: 0.5,
        seed: 5,
        max_tokens: 32,
        word_dropout: 0.0,
    }
}

fn sizes() -> ModelSizes {
    ModelSizes {
        embedding: 8,
        hidden: 8,
        head_hidden: vec![],
        kernel: LstmKernel::Fused,
        min_count: 1,
    }
}

fn job<'a>(
    texts: &'a [String],
    labels: &'a [u32],
    dir: &'a std::path::Path,
    epochs: usize,
    resume: bool,
) -> TrainJob<'a> {
    TrainJob {
        component: "toy",
        texts,
        labels,
        class_names: vec!["apple".into(), "fridge".into(), "lamp".into()],
        sizes: sizes(),
        train: train_config(epochs),
        dir,
        resume,
        training_data: Default::default(),
    }
}

fn weights(dir: &std::path::Path) -> Vec<u8> {
    std::fs::read(dir.join("model.safetensors")).unwrap()
}

/// Training `job` fails with a message that contains every one of `expected`.
fn check_refused(job: &TrainJob<'_>, expected: &[&str]) {
    let err = train_text_classifier(job, &mut |_| {})
        .unwrap_err()
        .to_string();
    for part in expected {
        assert!(err.contains(part), "{part:?} is not in: {err}");
    }
}

#[test]
fn learns_a_keyword_task() {
    let (texts, labels) = toy_data(300, 1);
    let dir = tempfile::tempdir().unwrap();
    let outcome =
        train_text_classifier(&job(&texts, &labels, dir.path(), 4, false), &mut |_| {}).unwrap();
    assert_eq!(outcome.epochs.len(), 4);
    let (test_texts, test_labels) = toy_data(100, 2);
    let loaded = LoadedClassifier::load(dir.path(), "toy").unwrap();
    let predictions = loaded.predict(&test_texts).unwrap();
    let correct = predictions
        .iter()
        .zip(&test_labels)
        .filter(|(p, &l)| p.0 == l)
        .count();
    assert!(correct >= 95, "only {correct}/100 right");
}

#[test]
fn same_seed_gives_identical_weights() {
    let (texts, labels) = toy_data(80, 3);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, a.path(), 2, false), &mut |_| {}).unwrap();
    train_text_classifier(&job(&texts, &labels, b.path(), 2, false), &mut |_| {}).unwrap();
    assert_eq!(weights(a.path()), weights(b.path()));
}

#[test]
fn resuming_replays_an_uninterrupted_run() {
    let (texts, labels) = toy_data(80, 4);
    let straight = tempfile::tempdir().unwrap();
    train_text_classifier(
        &job(&texts, &labels, straight.path(), 4, false),
        &mut |_| {},
    )
    .unwrap();
    // Two epochs, then the same run extended to four: as if it had been interrupted after two.
    let resumed = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, resumed.path(), 2, false), &mut |_| {}).unwrap();
    assert_ne!(weights(resumed.path()), weights(straight.path()));
    let mut epochs_run = Vec::new();
    let outcome = train_text_classifier(&job(&texts, &labels, resumed.path(), 4, true), &mut |p| {
        epochs_run.push(p.epoch)
    })
    .unwrap();
    assert_eq!(outcome.resumed_epochs, 2);
    assert_eq!(epochs_run.first(), Some(&3));
    assert_eq!(outcome.epochs.len(), 4);
    assert_eq!(weights(resumed.path()), weights(straight.path()));
}

#[test]
fn resuming_with_anything_changed_but_the_epoch_count_is_refused() {
    let (texts, labels) = toy_data(40, 5);
    let dir = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, dir.path(), 1, false), &mut |_| {}).unwrap();
    // Another model.
    let mut other = job(&texts, &labels, dir.path(), 1, true);
    other.sizes.hidden = 12;
    check_refused(&other, &["cannot resume", "config.json", "hidden: 12"]);
    // Another batch size, with more epochs: only the epoch count may change.
    let mut other = job(&texts, &labels, dir.path(), 2, true);
    other.train.batch_size = 8;
    check_refused(&other, &["cannot resume", "batch_size: 8"]);
    // Fewer texts.
    check_refused(
        &job(&texts[..30], &labels[..30], dir.path(), 2, true),
        &["cannot resume", "train_state.json", "40 samples, now 30"],
    );
}

#[test]
fn a_run_of_the_older_train_state_cannot_resume_but_still_loads() {
    let (texts, labels) = toy_data(40, 9);
    let dir = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, dir.path(), 1, false), &mut |_| {}).unwrap();
    // The language trainer's own format before hacr-nn's: the finished epochs alone.
    let path = dir.path().join("train_state.json");
    let state: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let old = serde_json::json!({ "epochs": state["epochs"] });
    std::fs::write(&path, serde_json::to_vec(&old).unwrap()).unwrap();
    check_refused(
        &job(&texts, &labels, dir.path(), 2, true),
        &["train_state.json", "older hacr"],
    );
    let loaded = LoadedClassifier::load(dir.path(), "toy").unwrap();
    assert_eq!(loaded.predict(&texts[..3]).unwrap().len(), 3);
}

#[test]
fn the_train_state_is_hacr_nns() {
    let (texts, labels) = toy_data(40, 10);
    let dir = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, dir.path(), 2, false), &mut |_| {}).unwrap();
    let state: hacr_nn::checkpoint::TrainState<TrainConfig, hacr_language::EpochReport> =
        hacr_nn::checkpoint::read_json(&dir.path().join("train_state.json")).unwrap();
    assert_eq!(state.train, train_config(2));
    assert_eq!(state.samples, 40);
    let numbers: Vec<usize> = state.epochs.iter().map(|e| e.epoch).collect();
    assert_eq!(numbers, [1, 2]);
}

#[test]
fn no_examples_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    check_refused(
        &job(&[], &[], dir.path(), 1, false),
        &["no training examples"],
    );
}

#[test]
fn resuming_after_an_interrupted_save_is_refused() {
    let (texts, labels) = toy_data(40, 6);
    let dir = tempfile::tempdir().unwrap();
    train_text_classifier(&job(&texts, &labels, dir.path(), 1, false), &mut |_| {}).unwrap();
    // A save that died before its last write leaves no manifest behind.
    std::fs::remove_file(dir.path().join("manifest.json")).unwrap();
    check_refused(
        &job(&texts, &labels, dir.path(), 2, true),
        &["cannot resume", "interrupted"],
    );
    let err = LoadedClassifier::load(dir.path(), "toy")
        .unwrap_err()
        .to_string();
    assert!(err.contains("manifest.json is missing"), "{err}");
}

#[test]
fn component_with_other_classes_is_refused() {
    let (texts, labels) = toy_data(40, 7);
    let run = tempfile::tempdir().unwrap();
    train_text_classifier(
        &job(&texts, &labels, &run.path().join("toy"), 1, false),
        &mut |_| {},
    )
    .unwrap();
    let right: Vec<String> = ["apple", "fridge", "lamp"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert!(LoadedClassifier::load_component(run.path(), "toy", &right).is_ok());
    let wrong: Vec<String> = ["GotoLocation", "PickupObject"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let err = LoadedClassifier::load_component(run.path(), "toy", &wrong)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("3 classes are not the 2 classes"),
        "{err}"
    );
}

#[test]
fn a_training_step_moves_every_weight_as_the_composed_kernel_does() {
    // Whole training steps (forward, backward, Adam) with the fused kernel update every weight
    // as the composed kernel's autograd does. Rows of different lengths, two steps.
    use hacr_language::{
        adam_for, init_classifier, train_step, ClassifierConfig, EncoderConfig, LabeledText,
    };
    let batch: Vec<LabeledText> = [vec![2, 5, 7, 3], vec![4, 4], vec![6, 2, 9]]
        .into_iter()
        .enumerate()
        .map(|(i, ids)| LabeledText {
            ids,
            label: (i % 3) as u32,
        })
        .collect();
    let batch: Vec<&LabeledText> = batch.iter().collect();
    let config = |kernel| ClassifierConfig {
        encoder: EncoderConfig {
            vocab_size: 10,
            embedding: 6,
            hidden: 5,
            kernel,
        },
        head_hidden: vec![4],
        n_classes: 3,
    };
    let weights = |varmap: &candle_nn::VarMap| {
        let data = varmap.data().lock().unwrap();
        let mut weights: Vec<(String, Vec<f32>)> = data
            .iter()
            .map(|(name, var)| {
                let values = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
                (name.clone(), values)
            })
            .collect();
        weights.sort_by(|a, b| a.0.cmp(&b.0));
        weights
    };
    let run = |kernel| {
        let (varmap, model) = init_classifier(&config(kernel), "toy", 3).unwrap();
        let mut adam = adam_for(&varmap, AdamConfig::default()).unwrap();
        for _ in 0..2 {
            train_step(&model, &mut adam, &batch, &candle_core::Device::Cpu).unwrap();
        }
        weights(&varmap)
    };
    let start = weights(
        &init_classifier(&config(LstmKernel::Fused), "toy", 3)
            .unwrap()
            .0,
    );
    let (fused, composed) = (run(LstmKernel::Fused), run(LstmKernel::Composed));
    assert_eq!(fused.len(), composed.len());
    assert_eq!(fused.len(), start.len());
    let max_diff = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    for (((name, f), (_, c)), (_, before)) in fused.iter().zip(&composed).zip(&start) {
        let diff = max_diff(f, c);
        assert!(diff < 1e-5, "{name}: fused and composed differ by {diff}");
        let moved = max_diff(f, before);
        assert!(moved > 1e-4, "{name} did not move ({moved})");
    }
}
