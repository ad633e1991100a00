//! Subtasks: the one cut of a plan that training and inference share, and the floor plans as a
//! split of their own.

use std::cell::RefCell;

use hacr_alfred::{
    generate_synthetic, oem_examples, off_scenes, on_scenes, scores_by_scene, subtasks,
    write_synthetic_root, AlfredRoot, LoadOptions, SceneScore, SyntheticConfig, Trajectory,
};
use hacr_types::SubgoalKind::{self, Clean, Goto, Pickup, Put};

use crate::mini_root;

/// Cuts `instructions` under `kinds` and checks each subtask's instruction range, whether it
/// navigates, and its text.
fn check(
    instructions: &[&str],
    kinds: &[SubgoalKind],
    expected: &[(std::ops::Range<usize>, bool, &str)],
) {
    let instructions: Vec<String> = instructions.iter().map(|s| s.to_string()).collect();
    let got: Vec<(std::ops::Range<usize>, bool, String)> = subtasks(&instructions, kinds)
        .into_iter()
        .map(|s| (s.instructions, s.navigates, s.text))
        .collect();
    let expected: Vec<(std::ops::Range<usize>, bool, String)> = expected
        .iter()
        .map(|(range, navigates, text)| (range.clone(), *navigates, text.to_string()))
        .collect();
    assert_eq!(
        got, expected,
        "subtasks of {instructions:?} under {kinds:?}"
    );
}

#[test]
fn a_plan_is_cut_at_each_goto() {
    check(
        &[
            "Go to the sink.",
            "Pick up the cup.",
            "Walk to the table.",
            "Put the cup down.",
        ],
        &[Goto, Pickup, Goto, Put],
        &[
            (0..2, true, "Go to the sink. Pick up the cup."),
            (2..4, true, "Walk to the table. Put the cup down."),
        ],
    );
}

#[test]
fn instructions_are_trimmed_and_joined_by_one_space() {
    check(
        &["  Go to the sink.\n", " Wash the cup. ", "\tTake it out."],
        &[Goto, Clean, Pickup],
        &[(0..3, true, "Go to the sink. Wash the cup. Take it out.")],
    );
}

#[test]
fn a_plan_that_starts_with_an_interaction_gets_a_leading_subtask_that_does_not_navigate() {
    check(
        &["Pick up the cup.", "Turn around.", "Put it on the shelf."],
        &[Pickup, Goto, Put],
        &[
            (0..1, false, "Pick up the cup."),
            (1..3, true, "Turn around. Put it on the shelf."),
        ],
    );
    check(
        &["Pick up the cup.", "Put it down."],
        &[Pickup, Put],
        &[(0..2, false, "Pick up the cup. Put it down.")],
    );
}

#[test]
fn consecutive_gotos_make_a_subtask_each() {
    check(
        &["Go left.", "Go right.", "Grab the apple."],
        &[Goto, Goto, Pickup],
        &[
            (0..1, true, "Go left."),
            (1..3, true, "Go right. Grab the apple."),
        ],
    );
}

#[test]
fn an_empty_plan_has_no_subtasks() {
    check(&[], &[], &[]);
}

/// The fixture root's trajectories of both splits.
fn fixtures() -> Vec<Trajectory> {
    let root = AlfredRoot::open(mini_root()).unwrap();
    ["train", "valid_seen"]
        .into_iter()
        .flat_map(|split| {
            root.load_split(split, LoadOptions::default())
                .unwrap()
                .trajectories
        })
        .collect()
}

/// The trajectories of the default synthetic root, written and loaded.
fn synthetic() -> Vec<Trajectory> {
    let dir = tempfile::tempdir().unwrap();
    write_synthetic_root(dir.path(), &generate_synthetic(&SyntheticConfig::default())).unwrap();
    let root = AlfredRoot::open(dir.path()).unwrap();
    ["train", "valid_seen"]
        .into_iter()
        .flat_map(|split| {
            root.load_split(split, LoadOptions::default())
                .unwrap()
                .trajectories
        })
        .collect()
}

/// Each instruction's ground-truth subgoal type in annotation `a` of `t`.
fn true_kinds(t: &Trajectory, a: usize) -> Vec<SubgoalKind> {
    let ann = &t.annotations[a];
    (0..ann.text.instructions.len())
        .map(|i| t.subgoals[ann.subgoal_of[i]].kind)
        .collect()
}

/// The texts of the navigating subtasks of annotation `a` of `t` under `kinds`.
fn navigating_texts(t: &Trajectory, a: usize, kinds: &[SubgoalKind]) -> Vec<String> {
    subtasks(&t.annotations[a].text.instructions, kinds)
        .into_iter()
        .filter(|s| s.navigates)
        .map(|s| s.text)
        .collect()
}

/// What comparing the training and inference texts of some trajectories found.
#[derive(Debug, Default, PartialEq)]
struct Compared {
    /// Annotations whose every navigating subtask is an OEM example.
    whole: usize,
    /// Annotations with subtasks `oem_examples` leaves out (a target outside the vocabulary).
    with_left_out: usize,
}

/// For every annotation, each OEM example's text is that of the navigating subtask of the
/// right plan at its index, in order; the subtasks without an example are exactly the ones
/// `oem_examples` counts as left out.
fn check_training_matches_inference(trajectories: &[Trajectory]) -> Compared {
    let mut compared = Compared::default();
    for t in trajectories {
        let (examples, left_out) = oem_examples(std::slice::from_ref(t));
        let mut missing = 0;
        for (a, ann) in t.annotations.iter().enumerate() {
            let training: Vec<(usize, &str)> = examples
                .iter()
                .filter(|e| e.source.repeat_idx == ann.repeat_idx)
                .map(|e| (e.source.index, e.text.as_str()))
                .collect();
            let inference = navigating_texts(t, a, &true_kinds(t, a));
            assert!(!inference.is_empty(), "{} annotation {a}", t.key);
            let at_index: Vec<(usize, &str)> = training
                .iter()
                .map(|&(j, _)| (j, inference[j].as_str()))
                .collect();
            assert_eq!(
                at_index, training,
                "{} annotation {}",
                t.key, ann.repeat_idx
            );
            assert!(
                training.windows(2).all(|w| w[0].0 < w[1].0),
                "{} annotation {}: {training:?}",
                t.key,
                ann.repeat_idx
            );
            missing += inference.len() - training.len();
            if training.len() == inference.len() {
                compared.whole += 1;
            } else {
                compared.with_left_out += 1;
            }
        }
        assert_eq!(missing, left_out, "{}", t.key);
    }
    compared
}

#[test]
fn the_right_plan_gives_the_training_texts_on_the_fixtures() {
    let trajectories = fixtures();
    assert_eq!(
        check_training_matches_inference(&trajectories),
        Compared {
            whole: 4,
            with_left_out: 0
        }
    );
}

#[test]
fn the_right_plan_gives_the_training_texts_on_synthetic_trajectories() {
    let trajectories = synthetic();
    assert!(trajectories.len() > 600, "{}", trajectories.len());
    let compared = check_training_matches_inference(&trajectories);
    assert!(
        compared.whole + compared.with_left_out >= 3 * 600,
        "{compared:?}"
    );
    // Most annotations keep every subtask.
    assert!(compared.whole > 9 * compared.with_left_out, "{compared:?}");
}

#[test]
fn a_plan_with_an_interaction_taken_for_a_goto_is_cut_differently() {
    let trajectories = fixtures();
    let t = &trajectories[0];
    let right = true_kinds(t, 0);
    let interaction = right
        .iter()
        .position(|&k| k != Goto)
        .expect("the plan has an interaction");
    let mut wrong = right.clone();
    wrong[interaction] = Goto;
    let (examples, _) = oem_examples(std::slice::from_ref(t));
    let training: Vec<String> = examples
        .iter()
        .filter(|e| e.source.repeat_idx == t.annotations[0].repeat_idx)
        .map(|e| e.text.clone())
        .collect();
    let mispredicted = navigating_texts(t, 0, &wrong);
    assert_ne!(mispredicted, training);
    // The interaction's instruction now starts a subtask of its own.
    let instruction = t.annotations[0].text.instructions[interaction].trim();
    assert!(
        mispredicted
            .iter()
            .any(|text| text.starts_with(instruction)),
        "{mispredicted:?}"
    );
    assert_eq!(mispredicted.len(), training.len() + 1);
}

/// Copies of the fixture's first trajectory on the floor plans `scenes`, keyed by their index.
fn on_floor_plans(scenes: &[i64]) -> Vec<Trajectory> {
    let template = fixtures().remove(0);
    scenes
        .iter()
        .enumerate()
        .map(|(i, &scene)| {
            let mut t = template.clone();
            t.key = format!("t{i}");
            t.scene.scene_num = scene;
            t
        })
        .collect()
}

fn keys(trajectories: &[Trajectory]) -> Vec<&str> {
    trajectories.iter().map(|t| t.key.as_str()).collect()
}

#[test]
fn on_scenes_keeps_the_floor_plans_named_and_all_when_none_is() {
    let all = on_floor_plans(&[5, 2, 5, 9]);
    assert_eq!(keys(&on_scenes(all.clone(), &[5])), ["t0", "t2"]);
    assert_eq!(keys(&on_scenes(all.clone(), &[9, 2])), ["t1", "t3"]);
    assert_eq!(keys(&on_scenes(all.clone(), &[])), ["t0", "t1", "t2", "t3"]);
    assert!(on_scenes(all, &[4]).is_empty());
}

#[test]
fn off_scenes_leaves_out_the_floor_plans_named() {
    let all = on_floor_plans(&[5, 2, 5, 9]);
    assert_eq!(keys(&off_scenes(all.clone(), &[5])), ["t1", "t3"]);
    assert_eq!(
        keys(&off_scenes(all.clone(), &[])),
        ["t0", "t1", "t2", "t3"]
    );
    assert!(off_scenes(all, &[2, 5, 9]).is_empty());
}

#[test]
fn scores_by_scene_scores_each_floor_plan_alone_in_order() {
    let all = on_floor_plans(&[5, 2, 5, 9]);
    let seen: RefCell<Vec<Vec<String>>> = RefCell::new(Vec::new());
    let scores = scores_by_scene(&all, |subset| {
        seen.borrow_mut()
            .push(subset.iter().map(|t| t.key.clone()).collect());
        let scene = subset[0].scene.scene_num;
        assert!(subset.iter().all(|t| t.scene.scene_num == scene));
        Ok::<_, String>((subset.len() * 10, scene as f64 / 10.0))
    })
    .unwrap();
    assert_eq!(
        scores,
        [
            SceneScore {
                scene: 2,
                count: 10,
                accuracy: 0.2
            },
            SceneScore {
                scene: 5,
                count: 20,
                accuracy: 0.5
            },
            SceneScore {
                scene: 9,
                count: 10,
                accuracy: 0.9
            },
        ]
    );
    assert_eq!(
        seen.into_inner(),
        [vec!["t1"], vec!["t0", "t2"], vec!["t3"]]
    );
}

#[test]
fn an_error_of_the_score_comes_back() {
    let all = on_floor_plans(&[5, 2, 9]);
    let calls = RefCell::new(0);
    let result = scores_by_scene(&all, |subset| {
        *calls.borrow_mut() += 1;
        match subset[0].scene.scene_num {
            5 => Err(format!("scene {} failed", subset[0].scene.scene_num)),
            _ => Ok((subset.len(), 1.0)),
        }
    });
    assert_eq!(result, Err("scene 5 failed".to_string()));
    // Scene 2 was scored before scene 5 failed, and scene 9 was not.
    assert_eq!(calls.into_inner(), 2);
}

#[test]
fn each_reading_gives_the_master_and_the_policies_their_text() {
    use hacr_alfred::{Reading, BLANK_TEXT};
    let instructions: Vec<String> = [
        "Go to the sink.",
        "Pick up the cup.",
        "Rinse the cup.",
        " Go to the table. ",
        "Put the cup down.",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let cuts = subtasks(&instructions, &[Goto, Pickup, Clean, Goto, Put]);
    let goal = " Put a clean cup on the table. ";
    let read = |r: Reading| -> Vec<String> {
        cuts.iter()
            .map(|c| r.subtask_text(c, &instructions, goal))
            .collect()
    };
    assert_eq!(
        read(Reading::Subtasks),
        [
            "Go to the sink. Pick up the cup. Rinse the cup.",
            "Go to the table. Put the cup down."
        ]
    );
    // The paper's pair drops the chained third instruction.
    assert_eq!(
        read(Reading::StrictPair),
        [
            "Go to the sink. Pick up the cup.",
            "Go to the table. Put the cup down."
        ]
    );
    assert_eq!(
        read(Reading::NavigationOnly),
        ["Go to the sink.", "Go to the table."]
    );
    assert_eq!(
        read(Reading::GoalOnly),
        [
            "Put a clean cup on the table.",
            "Put a clean cup on the table."
        ]
    );
    assert_eq!(read(Reading::Blank), [BLANK_TEXT, BLANK_TEXT]);
    // A subtask of one instruction stays that instruction as a pair.
    let single = subtasks(&instructions[..1], &[Goto]);
    assert_eq!(
        Reading::StrictPair.subtask_text(&single[0], &instructions[..1], goal),
        "Go to the sink."
    );
    // The policies keep their own instruction except under goal-only and blank.
    for r in Reading::ALL {
        let text = r.policy_text("Rinse the cup.", goal);
        assert_eq!(
            text,
            match r {
                Reading::GoalOnly => "Put a clean cup on the table.",
                Reading::Blank => BLANK_TEXT,
                _ => "Rinse the cup.",
            },
            "{r}"
        );
        assert_eq!(r.changes_policies(), text != "Rinse the cup.");
        assert_eq!(Reading::parse(r.name()), Some(r));
    }
    assert_eq!(Reading::parse("none"), None);
    // An empty goal reads as the blank word: an encoder reads at least one token.
    assert_eq!(
        Reading::GoalOnly.policy_text("Rinse the cup.", " "),
        BLANK_TEXT
    );
    assert_eq!(
        Reading::GoalOnly.subtask_text(&cuts[0], &instructions, ""),
        BLANK_TEXT
    );
}
