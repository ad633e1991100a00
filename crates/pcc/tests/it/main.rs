//! Integration tests of hacr-pcc, one binary.

use std::path::Path;

use hacr_alfred::{
    generate_synthetic, write_synthetic_root, AlfredRoot, LoadOptions, SyntheticConfig, Trajectory,
};
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use hacr_types::SubgoalKind;

fn synthetic(seed: u64, train: usize) -> (Vec<Trajectory>, Vec<Trajectory>) {
    let dir = tempfile::tempdir().unwrap();
    let config = SyntheticConfig {
        splits: vec![("train".into(), train), ("valid_seen".into(), 35)],
        annotations: 3,
        seed,
    };
    write_synthetic_root(dir.path(), &generate_synthetic(&config)).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    let load = |s: &str| {
        root.load_split(s, LoadOptions { strict: true })
            .unwrap()
            .trajectories
    };
    (load("train"), load("valid_seen"))
}

fn config(epochs: usize) -> PccConfig {
    let mut config = PccConfig::fast();
    config.sizes.hidden = 16;
    config.sizes.embedding = 16;
    config.train.epochs = epochs;
    config.train.lr_decay_epochs.clear();
    config
}

fn train(run: &Path, trajectories: &[Trajectory], epochs: usize) {
    train_pcc(
        trajectories,
        &config(epochs),
        run,
        false,
        Default::default(),
        &mut |_| {},
    )
    .unwrap();
}

#[test]
fn learns_the_synthetic_instructions() {
    let (train_set, valid) = synthetic(1, 140);
    let run = tempfile::tempdir().unwrap();
    train(run.path(), &train_set, 4);
    let pcc = Pcc::load(run.path()).unwrap();
    let result = evaluate_pcc(&pcc, "valid_seen", &valid).unwrap();
    assert!(result.count > 500, "{} instructions", result.count);
    assert!(
        result.accuracy > 0.95,
        "accuracy {} {:?}",
        result.accuracy,
        result.report.confusion
    );
    assert!(result.exact_plan_accuracy <= result.accuracy + 1e-9);
    assert_eq!(result.annotations, 105);
    assert_eq!(
        result.report.confusion.iter().flatten().sum::<usize>(),
        result.count
    );
    let kinds = pcc
        .classify(&[
            "Turn around and walk to the fridge.".into(),
            "Pick up the mug.".into(),
        ])
        .unwrap();
    assert_eq!(kinds, [SubgoalKind::Goto, SubgoalKind::Pickup]);
}

#[test]
fn run_without_a_pcc_is_reported() {
    let run = tempfile::tempdir().unwrap();
    let err = Pcc::load(run.path()).unwrap_err().to_string();
    assert!(err.contains("no pcc checkpoint folder"), "{err}");
}

#[test]
fn missing_weights_file_is_reported() {
    let (train_set, _) = synthetic(2, 21);
    let run = tempfile::tempdir().unwrap();
    train(run.path(), &train_set, 1);
    std::fs::remove_file(run.path().join("pcc/model.safetensors")).unwrap();
    let err = Pcc::load(run.path()).unwrap_err().to_string();
    assert!(err.contains("model.safetensors is missing"), "{err}");
}

#[test]
fn run_with_another_vocabulary_is_refused() {
    let (a, _) = synthetic(3, 21);
    let (b, _) = synthetic(4, 28);
    let run_a = tempfile::tempdir().unwrap();
    let run_b = tempfile::tempdir().unwrap();
    train(run_a.path(), &a, 1);
    train(run_b.path(), &b, 1);
    std::fs::copy(
        run_b.path().join("pcc/vocab.json"),
        run_a.path().join("pcc/vocab.json"),
    )
    .unwrap();
    let err = Pcc::load(run_a.path()).unwrap_err().to_string();
    assert!(
        err.contains("manifest.json") && err.contains("vocabulary"),
        "{err}"
    );
}

#[test]
fn training_is_deterministic() {
    let (train_set, _) = synthetic(5, 21);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    train(a.path(), &train_set, 1);
    train(b.path(), &train_set, 1);
    let read = |d: &Path| std::fs::read(d.join("pcc/model.safetensors")).unwrap();
    assert_eq!(read(a.path()), read(b.path()));
}

#[test]
fn checkpoint_layout_and_tensor_names() {
    let (train_set, _) = synthetic(6, 14);
    let run = tempfile::tempdir().unwrap();
    train(run.path(), &train_set, 1);
    for file in [
        "model.safetensors",
        "config.json",
        "manifest.json",
        "vocab.json",
        "optimizer.safetensors",
        "train_state.json",
    ] {
        assert!(run.path().join("pcc").join(file).is_file(), "{file}");
    }
    let tensors = candle_core::safetensors::load(
        run.path().join("pcc/model.safetensors"),
        &candle_core::Device::Cpu,
    )
    .unwrap();
    assert!(tensors.contains_key("pcc.encoder.lstm.params"));
    assert!(tensors.contains_key("pcc.head.0.weight"));
    assert!(tensors.keys().all(|k| k.starts_with("pcc.")));
}
