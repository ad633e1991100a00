//! The master's labelled episodes, its training job and the GotoLocation evaluation, on
//! procedural episodes.

use hacr_alfred::Reading;
use hacr_episodes::nav_eval::{eval_nav, GotoEnd, NavEvalConfig};
use hacr_episodes::nav_jobs::{open_cache, train_master, MasterTraining, RunMaster};
use hacr_episodes::navigation::nav_episodes;
use hacr_episodes::policy_jobs::EncoderRecord;
use hacr_episodes::{Silent, Source, PROCEDURAL_ANNOTATIONS};
use hacr_master_policy::{NavAction, NavPreset, NavSizes, NavTrainConfig, ObjectSource, Views};
use hacr_vision::{CacheConfig, CacheDtype, CacheWriter};

fn training(episodes: Vec<usize>, preset: NavPreset) -> MasterTraining {
    MasterTraining {
        preset,
        views: Views::Panoramic,
        reading: Reading::Subtasks,
        sizes: NavSizes::TINY,
        train: NavTrainConfig {
            epochs: 1,
            batch: 4,
            lr: 1e-3,
            seed: 1,
            annotations_per_epoch: 1,
            object_source: ObjectSource::Gt,
        },
        episodes,
        excluded_scenes: Vec::new(),
        encoder: EncoderRecord::Untrained { seed: 1 },
        features: None,
        copies: 0,
        oem: None,
        resume: false,
        snapshots: None,
        dagger: None,
    }
}

#[test]
fn every_goto_gives_its_moves_then_one_manipulate_and_the_next_subtask_follows() {
    let source = Source::procedural(3);
    let labelled = nav_episodes(
        &source,
        &[0, 1, 2, 3],
        NavPreset::Paper,
        Reading::Subtasks,
        &Silent,
    )
    .unwrap();
    assert_eq!(labelled.episodes.len() + labelled.skipped.len(), 4);
    assert!(!labelled.episodes.is_empty());
    for e in &labelled.episodes {
        assert_eq!(e.annotations.len(), PROCEDURAL_ANNOTATIONS, "{}", e.key);
        let manipulates: Vec<usize> = e
            .steps
            .iter()
            .enumerate()
            .filter(|(_, s)| s.action == NavAction::Manipulate)
            .map(|(i, _)| i)
            .collect();
        // One MANIPULATE per GotoLocation, and the episode's last step is one.
        assert_eq!(manipulates.len(), e.objects.len(), "{}", e.key);
        assert_eq!(*manipulates.last().unwrap(), e.steps.len() - 1);
        for w in e.steps.windows(2) {
            let step = if w[0].action == NavAction::Manipulate {
                1
            } else {
                0
            };
            assert_eq!(w[1].subtask, w[0].subtask + step, "{}: {w:?}", e.key);
            assert!(w[1].state > w[0].state);
        }
        assert!(e
            .steps
            .iter()
            .all(|s| matches!(s.action, NavAction::Move(_) | NavAction::Manipulate)));
        assert!(e
            .objects
            .iter()
            .all(|o| *o != hacr_types::ObjectClass::BACKGROUND));
    }
    // The public code's preset adds the stop label on the final frame.
    let parity = nav_episodes(
        &source,
        &[0],
        NavPreset::McrParity,
        Reading::Subtasks,
        &Silent,
    )
    .unwrap();
    let last = parity.episodes[0].steps.last().unwrap();
    assert_eq!(last.action, NavAction::Stop);
    assert_eq!(last.state, parity.episodes[0].states - 1);
}

#[test]
fn the_expert_reaches_every_goto_and_a_trained_master_is_scored_on_every_one() {
    let source = Source::procedural(1);
    let run = tempfile::tempdir().unwrap();
    let report = train_master(
        &source,
        run.path(),
        &training((0..4).collect(), NavPreset::Paper),
        &Silent,
    )
    .unwrap();
    assert_eq!(report.epochs.len(), 1);
    let master = RunMaster::load(run.path()).unwrap();
    assert_eq!(master.record, EncoderRecord::Untrained { seed: 1 });
    let episodes = [5, 6];
    let config = NavEvalConfig {
        annotations: 1,
        max_steps: 30,
        ..NavEvalConfig::default()
    };
    let expert = eval_nav(
        &source,
        &episodes,
        &*master.factory(),
        &master.encoder,
        None,
        &NavEvalConfig {
            expert: true,
            ..config.clone()
        },
        &Silent,
    )
    .unwrap();
    assert!(expert.overall.evals >= 2);
    assert_eq!(expert.overall.sr, 1.0, "{:?}", expert.outcomes);
    let learned = eval_nav(
        &source,
        &episodes,
        &*master.factory(),
        &master.encoder,
        None,
        &config,
        &Silent,
    )
    .unwrap();
    // The same GotoLocations, each counted once, each ended by one reason.
    assert_eq!(learned.overall.evals, expert.overall.evals);
    assert_eq!(
        learned.overall.ends.values().sum::<usize>(),
        learned.overall.evals
    );
    assert!(learned
        .outcomes
        .iter()
        .all(|o| o.steps <= 30 && (o.end != GotoEnd::StepCap || o.steps == 30)));
    // The same inputs give the same outcomes.
    let again = eval_nav(
        &source,
        &episodes,
        &*master.factory(),
        &master.encoder,
        None,
        &config,
        &Silent,
    )
    .unwrap();
    assert_eq!(again.outcomes, learned.outcomes);
}

#[test]
fn bad_input_is_refused_naming_the_file_and_field() {
    let source = Source::procedural(1);
    // No run.
    let empty = tempfile::tempdir().unwrap();
    let err = RunMaster::load(empty.path()).unwrap_err().to_string();
    assert!(
        err.contains("no trained master") && err.contains("train-master"),
        "{err}"
    );
    // An OEM-fed master without an OEM.
    let mut oem_fed = training(vec![0], NavPreset::Paper);
    oem_fed.train.object_source = ObjectSource::Oem;
    let err = train_master(&source, empty.path(), &oem_fed, &Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("needs an OEM") && err.contains("--oem"),
        "{err}"
    );
    // No episodes to learn from.
    let err = train_master(
        &source,
        empty.path(),
        &training(Vec::new(), NavPreset::Paper),
        &Silent,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no navigation"), "{err}");
    // A feature cache made by another encoder, or another split.
    let dir = tempfile::tempdir().unwrap();
    let config = CacheConfig {
        split: "train".into(),
        shard_trajectories: 4,
        encoder: "runs/other/encoder/model.safetensors 00000000000000aa".into(),
        channels: 64,
        grid: 7,
        shuffled_copies: 0,
        shuffle_seed: 1,
        views: CacheConfig::view_order(),
        dtype: CacheDtype::F16,
    };
    CacheWriter::open(dir.path(), config).unwrap();
    let ours = EncoderRecord::Compact {
        dir: "runs/v/encoder".into(),
        hash: "00000000000000bb".into(),
    };
    let err = open_cache(dir.path(), &ours, Some("train"), 64)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("encoder"),
        "{err}"
    );
    let theirs = EncoderRecord::Compact {
        dir: "runs/other/encoder".into(),
        hash: "00000000000000aa".into(),
    };
    assert!(open_cache(dir.path(), &theirs, Some("train"), 64).is_ok());
    let err = open_cache(dir.path(), &theirs, Some("valid_seen"), 64)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("split"),
        "{err}"
    );
}

#[test]
fn an_episode_the_expert_cannot_solve_is_skipped_by_the_encoding_as_by_the_labelling() {
    // Episode 484 of series 1 has a subgoal no reachable pose serves: the expert fails there.
    let source = Source::procedural(1);
    let labelled = nav_episodes(
        &source,
        &[484],
        NavPreset::Paper,
        Reading::Subtasks,
        &Silent,
    )
    .unwrap();
    assert_eq!(labelled.skipped.len(), 1);
    let encoder = EncoderRecord::Untrained { seed: 1 }.open().unwrap();
    let (features, skipped) =
        hacr_episodes::navigation::encode_episodes(&source, &[0, 484], &encoder, 0, 1, &Silent)
            .unwrap();
    assert_eq!(skipped.len(), 1);
    assert_eq!(skipped[0].key, "procedural-1-484");
    assert!(
        skipped[0].reason.contains("the expert failed"),
        "{}",
        skipped[0].reason
    );
    assert!(hacr_master_policy::StateFeatures::load(&features, "procedural-1-0", 0).is_ok());
    assert!(hacr_master_policy::StateFeatures::load(&features, "procedural-1-484", 0).is_err());
}

#[test]
fn an_ego_only_master_trains_on_encoded_views_and_navigates() {
    let source = Source::procedural(3);
    let run = tempfile::tempdir().unwrap();
    let mut options = training((0..3).collect(), NavPreset::Paper);
    options.views = Views::EgoOnly;
    let report = train_master(&source, run.path(), &options, &Silent).unwrap();
    assert_eq!(report.epochs.len(), 1);
    let master = RunMaster::load(run.path()).unwrap();
    assert_eq!(master.model.config().views, Views::EgoOnly);
    let config = NavEvalConfig {
        annotations: 1,
        max_steps: 10,
        ..NavEvalConfig::default()
    };
    let learned = eval_nav(
        &source,
        &[5],
        &*master.factory(),
        &master.encoder,
        None,
        &config,
        &Silent,
    )
    .unwrap();
    assert!(learned.overall.evals >= 1);
}

#[test]
fn a_master_reads_its_reading_and_the_oem_the_code_s_subtask_texts() {
    let source = Source::procedural(3);
    let episodes = [0, 1, 2, 3];
    let label = |reading| nav_episodes(&source, &episodes, NavPreset::Paper, reading, &Silent);
    let code = label(Reading::Subtasks).unwrap();
    let goal_only = label(Reading::GoalOnly).unwrap();
    assert_eq!(goal_only.episodes.len(), code.episodes.len());
    for (i, e) in goal_only.episodes.iter().enumerate() {
        let k: usize = e.key.rsplit('-').next().unwrap().parse().unwrap();
        let goals = source.goals(k).unwrap();
        for (a, texts) in e.annotations.iter().enumerate() {
            assert!(texts.iter().all(|t| *t == goals[a].trim()), "{texts:?}");
        }
        // The OEM's texts are the code's, whatever the master reads; the labels do not move.
        assert_eq!(goal_only.oem_texts[i], code.episodes[i].annotations);
        assert_eq!(code.oem_texts[i], code.episodes[i].annotations);
        assert_eq!(e.steps, code.episodes[i].steps);
    }
    // A master trained on blank language records it, and its vocabulary holds nothing else.
    let run = tempfile::tempdir().unwrap();
    let mut options = training((0..3).collect(), NavPreset::Paper);
    options.reading = Reading::Blank;
    train_master(&source, run.path(), &options, &Silent).unwrap();
    let master = RunMaster::load(run.path()).unwrap();
    assert_eq!(master.reading, Reading::Blank);
    let words = hacr_language::tokenize(hacr_alfred::BLANK_TEXT);
    assert_eq!(
        master.model.vocab.len(),
        2 + words.len(),
        "<pad>, <unk> and {words:?}"
    );
    // A master of the default reading records it too.
    let other = tempfile::tempdir().unwrap();
    train_master(
        &source,
        other.path(),
        &training((0..3).collect(), NavPreset::Paper),
        &Silent,
    )
    .unwrap();
    assert_eq!(
        RunMaster::load(other.path()).unwrap().reading,
        Reading::Subtasks
    );
}
