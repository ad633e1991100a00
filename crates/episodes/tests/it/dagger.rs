//! DAgger for the master on procedural episodes: what a round adds, that a master trained with
//! it beats the teacher-forced one of the same seed, and that a killed round resumes to the
//! uninterrupted weights.

use hacr_alfred::Reading;
use hacr_episodes::dagger::{DaggerConfig, DAGGER_DIR};
use hacr_episodes::nav_jobs::{train_master, MasterTraining};
use hacr_episodes::policy_jobs::EncoderRecord;
use hacr_episodes::{Silent, Source};
use hacr_master_policy::{NavPreset, NavSizes, NavTrainConfig, ObjectSource, Views};

fn training(rounds: usize) -> MasterTraining {
    MasterTraining {
        preset: NavPreset::Paper,
        views: Views::Panoramic,
        reading: Reading::Subtasks,
        sizes: NavSizes::TINY,
        train: NavTrainConfig {
            epochs: 2,
            batch: 4,
            lr: 1e-3,
            seed: 1,
            annotations_per_epoch: 1,
            object_source: ObjectSource::Gt,
        },
        episodes: (0..16).collect(),
        excluded_scenes: Vec::new(),
        encoder: EncoderRecord::Untrained { seed: 1 },
        features: None,
        copies: 0,
        oem: None,
        resume: true,
        snapshots: None,
        dagger: Some(DaggerConfig {
            rounds,
            trajectories: 16,
            max_steps: 12,
            epochs: 2,
            lr: 1e-3,
            slice: 8,
            ..DaggerConfig::default()
        }),
    }
}

fn weights(run: &std::path::Path) -> Vec<u8> {
    std::fs::read(
        run.join(DAGGER_DIR)
            .join("master")
            .join("model.safetensors"),
    )
    .unwrap()
}

#[test]
fn a_round_adds_states_off_the_experts_path_and_the_master_gains_on_a_slice_it_did_not_drive() {
    let source = Source::procedural(1);
    let run = tempfile::tempdir().unwrap();
    let report = train_master(&source, run.path(), &training(2), &Silent).unwrap();
    let dagger = report.dagger.expect("the DAgger rounds ran");
    println!("{}", dagger.table());
    assert_eq!(dagger.rounds.len(), 2);
    let first = &dagger.rounds[0];
    assert!(first.tally.states > 0 && first.episodes > 0);
    // The master drove itself somewhere the expert never stood.
    assert!(first.tally.off_expert > 0, "{first:?}");
    assert!(first.tally.master_chose > 0 && first.tally.disagreed > 0);
    assert!(dagger.rounds[1].beta < first.beta);
    // The aggregate grows: the expert's episodes, then each round's.
    assert!(dagger.rounds[1].trained_on > first.trained_on);
    let (before, after) = (dagger.teacher_forced.sr, dagger.rounds[1].slice.sr);
    assert!(
        after > before,
        "the DAgger master {after} against the teacher-forced {before}"
    );
    assert_eq!(dagger.teacher_forced.evals, dagger.rounds[1].slice.evals);
}

#[test]
fn a_killed_round_resumes_to_the_uninterrupted_weights_and_other_settings_are_refused() {
    let source = Source::procedural(1);
    let whole = tempfile::tempdir().unwrap();
    train_master(&source, whole.path(), &training(1), &Silent).unwrap();
    let killed = tempfile::tempdir().unwrap();
    train_master(&source, killed.path(), &training(1), &Silent).unwrap();
    // As if killed while driving: the round unfinished, its features and its master gone.
    let round = killed.path().join(DAGGER_DIR).join("round-1");
    // A finished round keeps its labels, not its features.
    assert!(round.join("labels").is_dir() && !round.join("features").exists());
    std::fs::remove_file(round.join("round.json")).unwrap();
    std::fs::remove_dir_all(round.join("master")).unwrap();
    std::fs::remove_dir_all(killed.path().join(DAGGER_DIR).join("master")).unwrap();
    let report = train_master(&source, killed.path(), &training(1), &Silent).unwrap();
    assert_eq!(report.dagger.unwrap().resumed, 0);
    assert_eq!(weights(killed.path()), weights(whole.path()));
    // A finished round is not driven again.
    let again = train_master(&source, killed.path(), &training(1), &Silent).unwrap();
    assert_eq!(again.dagger.unwrap().resumed, 1);
    let mut other = training(1);
    other.dagger.as_mut().unwrap().beta = 0.9;
    let err = train_master(&source, killed.path(), &other, &Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("settings.json") && err.contains("other the DAgger settings"),
        "{err}"
    );
}
