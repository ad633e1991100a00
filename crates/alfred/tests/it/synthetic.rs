//! The synthetic generator: valid ALFRED files, deterministic, with the loader's fix-ups exercised.

use hacr_alfred::{
    generate_synthetic, pcc_examples, write_synthetic_root, AlfredRoot, LoadOptions, SplitStats,
    SyntheticConfig,
};

fn config(seed: u64) -> SyntheticConfig {
    SyntheticConfig {
        splits: vec![("train".into(), 140), ("valid_seen".into(), 21)],
        annotations: 3,
        seed,
    }
}

#[test]
fn generated_root_loads_strictly() {
    let dir = tempfile::tempdir().unwrap();
    write_synthetic_root(dir.path(), &generate_synthetic(&config(1))).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    let train = root
        .load_split("train", LoadOptions { strict: true })
        .unwrap();
    let stats = SplitStats::of(&train);
    assert_eq!(stats.trajectories, 140);
    assert_eq!(stats.annotations, 420);
    assert_eq!(stats.task_types.len(), 7);
    assert!(stats.noop_appended > 0, "some plans lack the final NoOp");
    assert!(
        stats.merged_annotations > 0,
        "some annotations are one instruction short"
    );
    let splits = root.split_file().unwrap().unwrap();
    assert_eq!(splits["train"].len(), 420);
    assert_eq!(
        root.missing_entries("valid_unseen", &splits["valid_unseen"])
            .len(),
        1
    );
}

#[test]
fn same_seed_same_data_other_seed_other_data() {
    let text = |seed| {
        generate_synthetic(&config(seed))
            .iter()
            .map(|t| t.json.to_string())
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(text(3), text(3));
    assert_ne!(text(3), text(4));
}

#[test]
fn every_subgoal_type_has_instructions() {
    let dir = tempfile::tempdir().unwrap();
    write_synthetic_root(dir.path(), &generate_synthetic(&config(2))).unwrap();
    let train = AlfredRoot::open(dir.path())
        .unwrap()
        .load_split("train", LoadOptions { strict: true })
        .unwrap();
    let examples = pcc_examples(&train.trajectories);
    for kind in hacr_types::SubgoalKind::PREDICTED {
        assert!(
            examples.iter().any(|e| e.label == kind),
            "no {kind:?} instruction"
        );
    }
}
