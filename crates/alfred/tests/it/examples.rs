//! Per-level examples: PCC labels, OEM subtasks and targets, segments.

use hacr_alfred::{oem_examples, pcc_examples, segments, AlfredRoot, LoadOptions, Trajectory};
use hacr_types::{LowAction, SubgoalKind};

use crate::mini_root;

fn fixture() -> Trajectory {
    let root = AlfredRoot::open(mini_root()).unwrap();
    root.load_split("train", LoadOptions::default())
        .unwrap()
        .trajectories
        .remove(0)
}

#[test]
fn pcc_examples_label_each_instruction_with_its_subgoal() {
    let examples = pcc_examples(&[fixture()]);
    assert_eq!(examples.len(), 11);
    let first: Vec<SubgoalKind> = examples.iter().take(6).map(|e| e.label).collect();
    assert_eq!(
        first,
        [
            SubgoalKind::Goto,
            SubgoalKind::Pickup,
            SubgoalKind::Goto,
            SubgoalKind::Clean,
            SubgoalKind::Goto,
            SubgoalKind::Put
        ]
    );
    assert_eq!(
        examples[3].text,
        "Wash the cup in the basin and take it back."
    );
    // The short annotation's last instruction describes the merged GotoLocation + PutObject.
    assert_eq!(examples[10].label, SubgoalKind::Goto);
    assert_eq!(examples[10].source.repeat_idx, 1);
}

#[test]
fn oem_subtasks_join_goto_and_interaction_text() {
    let (examples, left_out) = oem_examples(&[fixture()]);
    assert_eq!(left_out, 0);
    assert_eq!(examples.len(), 6);
    assert_eq!(
        examples[0].text,
        "Step forward and look down at the counter. Grab the cup off the counter."
    );
    let labels: Vec<&str> = examples.iter().take(3).map(|e| e.label.name()).collect();
    // Pickup targets the object, Clean starts with a put into the sink basin, Put targets the
    // receptacle.
    assert_eq!(labels, ["Mug", "SinkBasin", "Shelf"]);
    // The short annotation's last subtask has only its GotoLocation instruction left.
    assert_eq!(examples[5].text, "Go to the shelf on the left.");
    assert_eq!(examples[5].label.name(), "Shelf");
}

#[test]
fn segments_cover_every_non_noop_subgoal() {
    let t = fixture();
    let segs = segments(&t);
    assert_eq!(segs.len(), 6);
    assert_eq!(
        segs.iter().map(|s| s.actions.len()).sum::<usize>(),
        t.low_actions.len()
    );
    let clean = &segs[3];
    assert_eq!(
        clean.actions,
        [
            LowAction::Put,
            LowAction::ToggleOn,
            LowAction::ToggleOff,
            LowAction::Pickup
        ]
    );
    let targets: Vec<&str> = clean.targets.iter().map(|c| c.name()).collect();
    assert_eq!(targets, ["SinkBasin", "Faucet", "Faucet", "Mug"]);
    assert!(segs[0].targets.iter().all(|c| c.index() == 0));
}
