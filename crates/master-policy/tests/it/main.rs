//! Integration tests of hacr-master-policy (the OEM here, the navigation policy in `nav`), one
//! binary.

mod nav;

use std::path::Path;

use hacr_alfred::{
    generate_synthetic, write_synthetic_root, AlfredRoot, LoadOptions, SyntheticConfig, Trajectory,
};
use hacr_master_policy::{evaluate_oem, oem_training_texts, train_oem, Oem, OemConfig};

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

fn train(run: &Path, trajectories: &[Trajectory], epochs: usize) {
    let mut config = OemConfig::fast();
    config.train.epochs = epochs;
    train_oem(
        trajectories,
        &config,
        run,
        false,
        Default::default(),
        &mut |_| {},
    )
    .unwrap();
}

#[test]
fn labels_are_first_interaction_targets() {
    let (train_set, _) = synthetic(1, 14);
    let (texts, labels, left_out) = oem_training_texts(&train_set);
    assert_eq!(left_out, 0);
    assert_eq!(texts.len(), labels.len());
    // Every synthetic plan starts with a GotoLocation followed by a PickupObject of the target
    // object (or of a knife first): the first subtask's label is a pickupable class.
    let first = hacr_types::ObjectClass::from_index(labels[0] as usize).unwrap();
    assert!(first.props().pickupable, "{}", first.name());
}

#[test]
fn learns_the_synthetic_targets() {
    let (train_set, valid) = synthetic(2, 210);
    let run = tempfile::tempdir().unwrap();
    train(run.path(), &train_set, 4);
    let oem = Oem::load(run.path()).unwrap();
    let result = evaluate_oem(&oem, "valid_seen", &valid).unwrap();
    assert!(result.count > 250, "{} subtasks", result.count);
    assert!(result.accuracy > 0.8, "accuracy {}", result.accuracy);
    assert_eq!(
        result.report.confusion.iter().flatten().sum::<usize>(),
        result.count
    );
}

#[test]
fn a_pcc_checkpoint_is_not_an_oem() {
    let (train_set, _) = synthetic(3, 14);
    let run = tempfile::tempdir().unwrap();
    train(run.path(), &train_set, 1);
    std::fs::rename(run.path().join("oem"), run.path().join("pcc")).unwrap();
    std::fs::create_dir(run.path().join("oem")).unwrap();
    for f in [
        "vocab.json",
        "manifest.json",
        "config.json",
        "model.safetensors",
    ] {
        std::fs::copy(
            run.path().join("pcc").join(f),
            run.path().join("oem").join(f),
        )
        .unwrap();
    }
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.path().join("oem/manifest.json")).unwrap())
            .unwrap();
    manifest["component"] = "pcc".into();
    std::fs::write(run.path().join("oem/manifest.json"), manifest.to_string()).unwrap();
    let err = Oem::load(run.path()).unwrap_err().to_string();
    assert!(
        err.contains("holds component \"pcc\", expected \"oem\""),
        "{err}"
    );
}
