//! Broken files: each gives a problem that names the file and the field, and the rest still loads.

use std::path::Path;

use hacr_alfred::{AlfredRoot, LoadOptions};
use serde_json::Value;

use crate::mini_root;

fn fixture_json() -> Value {
    let path = mini_root().join(
        "json_2.1.0/valid_seen/pick_clean_then_place_in_recep-Mug-None-Shelf-5/trial_T20260101_000001_000001/traj_data.json",
    );
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Writes a root with the good fixture and one broken file, loads it, and checks the one problem.
fn check(broken: &str, field: &str, message: &str) {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, content: &str| {
        let folder = dir
            .path()
            .join("json_2.1.0/train")
            .join(name)
            .join("trial_T1");
        std::fs::create_dir_all(&folder).unwrap();
        std::fs::write(folder.join("traj_data.json"), content).unwrap();
    };
    write("good-task", &fixture_json().to_string());
    write("broken-task", broken);
    let root = AlfredRoot::open(dir.path()).unwrap();
    let data = root.load_split("train", LoadOptions::default()).unwrap();
    assert_eq!(data.trajectories.len(), 1, "the good file still loads");
    assert_eq!(data.problems.len(), 1, "{:?}", data.problems);
    let p = &data.problems[0];
    assert!(
        p.file
            .ends_with(Path::new("broken-task/trial_T1/traj_data.json")),
        "{}",
        p.file.display()
    );
    assert_eq!(p.field, field);
    assert!(p.message.contains(message), "{p}");
    assert!(p.file_skipped);
    // In strict mode the same file stops the load with the same description.
    let err = root
        .load_split("train", LoadOptions { strict: true })
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("broken-task") && err.contains(message),
        "{err}"
    );
}

fn edited(edit: impl FnOnce(&mut Value)) -> String {
    let mut json = fixture_json();
    edit(&mut json);
    json.to_string()
}

#[test]
fn invalid_json() {
    check("{\"task_id\": \"x\", ", "", "invalid JSON");
}

#[test]
fn missing_plan() {
    let text = edited(|j| {
        j.as_object_mut().unwrap().remove("plan");
    });
    // The light and official train/valid files always have a plan; only test splits lack it.
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("json_2.1.0/train/t/trial");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::write(folder.join("traj_data.json"), &text).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    let data = root.load_split("train", LoadOptions::default()).unwrap();
    assert_eq!(data.problems.len(), 1);
    assert_eq!(data.problems[0].field, "plan");
    assert!(
        data.problems[0].message.contains("missing field `plan`"),
        "{}",
        data.problems[0]
    );
}

#[test]
fn high_idx_gap() {
    let text = edited(|j| j["plan"]["high_pddl"][2]["high_idx"] = Value::from(3));
    check(&text, "plan.high_pddl[2].high_idx", "is 3, expected 2");
}

#[test]
fn unknown_low_action() {
    let text = edited(|j| {
        j["plan"]["low_actions"][1]["discrete_action"]["action"] = Value::from("Teleport_90")
    });
    check(
        &text,
        "plan.low_actions[1].discrete_action.action",
        "unknown low action name \"Teleport_90\"",
    );
}

#[test]
fn unknown_subgoal() {
    let text = edited(|j| {
        j["plan"]["high_pddl"][1]["discrete_action"]["action"] = Value::from("JumpObject")
    });
    check(
        &text,
        "plan.high_pddl[1].discrete_action.action",
        "unknown subgoal name \"JumpObject\"",
    );
}

#[test]
fn wrong_type_names_the_nested_field() {
    let text = edited(|j| j["scene"]["scene_num"] = Value::from("five"));
    check(&text, "scene.scene_num", "invalid type");
}

#[test]
fn interaction_without_object_id() {
    let text = edited(|j| {
        j["plan"]["low_actions"][3]["api_action"]
            .as_object_mut()
            .unwrap()
            .remove("objectId");
    });
    check(
        &text,
        "plan.low_actions[3].api_action.objectId",
        "is missing",
    );
}

#[test]
fn low_action_of_an_unknown_subgoal() {
    let text = edited(|j| j["plan"]["low_actions"][15]["high_idx"] = Value::from(9));
    check(
        &text,
        "plan.low_actions[15].high_idx",
        "the plan has 7 subgoals",
    );
}

#[test]
fn subgoal_without_low_actions() {
    let text = edited(|j| {
        for step in j["plan"]["low_actions"].as_array_mut().unwrap() {
            if step["high_idx"] == 1 {
                step["high_idx"] = Value::from(0);
            }
        }
    });
    check(&text, "plan.high_pddl[1]", "owns no low actions");
}

#[test]
fn misaligned_annotation_is_excluded_not_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("json_2.1.0/train/t/trial");
    std::fs::create_dir_all(&folder).unwrap();
    let text = edited(|j| {
        let descs = j["turk_annotations"]["anns"][0]["high_descs"]
            .as_array_mut()
            .unwrap();
        descs.truncate(3);
    });
    std::fs::write(folder.join("traj_data.json"), text).unwrap();
    let data = AlfredRoot::open(dir.path())
        .unwrap()
        .load_split("train", LoadOptions::default())
        .unwrap();
    assert_eq!(data.trajectories.len(), 1);
    assert_eq!(data.trajectories[0].annotations.len(), 1);
    assert_eq!(data.problems.len(), 1);
    assert_eq!(
        data.problems[0].field,
        "turk_annotations.anns[0].high_descs"
    );
    assert!(!data.problems[0].file_skipped);
}
