//! The hand-written fixture root: both file formats, the merge rule, the split file.

use hacr_alfred::{AlfredRoot, LoadOptions, SplitStats};
use hacr_types::{LowAction, SubgoalKind, TaskType};

use crate::mini_root;

#[test]
fn official_and_light_files_load_alike() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let train = root
        .load_split("train", LoadOptions { strict: true })
        .unwrap();
    let valid = root
        .load_split("valid_seen", LoadOptions { strict: true })
        .unwrap();
    let (a, b) = (&train.trajectories[0], &valid.trajectories[0]);
    assert_eq!(a.n_images, Some(32));
    assert_eq!(b.n_images, Some(32));
    assert_eq!(a.low_actions.len(), b.low_actions.len());
    assert!(a.low_actions[3].mask_runs.is_some());
    assert!(b.low_actions[3].mask_runs.is_none());
    assert_eq!(a.low_actions[3].bbox, b.low_actions[3].bbox);
}

#[test]
fn trajectory_fields_are_read() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let t = &root
        .load_split("train", LoadOptions::default())
        .unwrap()
        .trajectories[0];
    assert_eq!(
        t.key,
        "pick_clean_then_place_in_recep-Mug-None-Shelf-5/trial_T20260101_000001_000001"
    );
    assert_eq!(t.task_type, Some(TaskType::PickCleanThenPlace));
    assert_eq!(t.pddl.parent_target.as_deref(), Some("Shelf"));
    assert_eq!(t.pddl.mrecep_target, None);
    assert_eq!(t.scene.scene_num, 5);
    assert!(t.scene.dirty_and_empty);
    let kinds: Vec<SubgoalKind> = t.subgoals.iter().map(|s| s.kind).collect();
    assert_eq!(
        kinds,
        [
            SubgoalKind::Goto,
            SubgoalKind::Pickup,
            SubgoalKind::Goto,
            SubgoalKind::Clean,
            SubgoalKind::Goto,
            SubgoalKind::Put,
            SubgoalKind::NoOp
        ]
    );
    assert!(!t.noop_appended);
    assert_eq!(t.subgoals[3].low, 7..11);
    assert_eq!(t.low_actions[8].action, LowAction::ToggleOn);
    assert_eq!(
        t.low_actions[7].target_id(),
        Some("Sink|+02.00|+00.80|-01.00|SinkBasin")
    );
    assert_eq!(t.subgoals[0].location.as_deref(), Some("loc|5|-2|1|45"));
}

#[test]
fn short_annotation_merges_the_last_subgoal() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let t = &root
        .load_split("train", LoadOptions::default())
        .unwrap()
        .trajectories[0];
    assert_eq!(t.annotations.len(), 2);
    assert!(!t.annotations[0].merged_last);
    let merged = &t.annotations[1];
    assert!(merged.merged_last);
    assert_eq!(merged.subgoal_of, vec![0, 1, 2, 3, 4]);
}

#[test]
fn stats_count_the_fixture() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let stats = SplitStats::of(&root.load_split("train", LoadOptions::default()).unwrap());
    assert_eq!(
        (stats.trajectories, stats.annotations, stats.instructions),
        (1, 2, 11)
    );
    assert_eq!(stats.merged_annotations, 1);
    assert_eq!(stats.subgoals["GotoLocation"], 3);
    assert_eq!(stats.subgoals["NoOp"], 1);
    assert_eq!(stats.task_types["pick_clean_then_place_in_recep"], 1);
}

#[test]
fn split_file_entries_without_files_are_reported() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let splits = root.split_file().unwrap().unwrap();
    assert!(root.missing_entries("train", &splits["train"]).is_empty());
    let missing = root.missing_entries("valid_unseen", &splits["valid_unseen"]);
    assert_eq!(missing.len(), 1);
    assert_eq!(
        root.missing_entries("tests_seen", &splits["tests_seen"])
            .len(),
        1
    );
}

#[test]
fn absent_split_is_an_error_naming_it() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    let err = root
        .load_split("valid_unseen", LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("valid_unseen") && err.contains("absent"),
        "{err}"
    );
}

#[test]
fn folder_without_json_is_not_a_root() {
    let dir = tempfile::tempdir().unwrap();
    let err = AlfredRoot::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("json_2.1.0"), "{err}");
}

#[test]
fn splits_lists_the_folders() {
    let root = AlfredRoot::open(mini_root()).unwrap();
    assert_eq!(
        root.splits().unwrap(),
        vec!["train".to_string(), "valid_seen".to_string()]
    );
}
