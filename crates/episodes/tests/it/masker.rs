//! Scoring maskers at the experts' interactions, and training the segmenter into a run folder.

use hacr_episodes::masker::{
    eval_masker, train_segmenter, MaskerEvaluation, MaskerUnderTest, SegmenterTraining,
};
use hacr_episodes::{EpisodeError, Silent, Source, TrainedOn};
use hacr_mask_rcnn_adapter::regions::AIM_POWER;
use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
use hacr_mask_rcnn_adapter::{LearnedMasker, MaskerTrainConfig, COMPONENT, DEFAULT_THRESHOLD};

fn oracle(limit: usize) -> MaskerEvaluation {
    MaskerEvaluation {
        masker: MaskerUnderTest::Oracle,
        limit: Some(limit),
        held_out: false,
        min_score: 0.0,
    }
}

/// Interaction states of episodes `0..n` of `source`, counted by walking.
fn interaction_states(source: &Source, n: usize) -> usize {
    let mut interactions = 0;
    for k in 0..n {
        source
            .walk(k, |state| {
                interactions += usize::from(state.interaction.is_some());
                Ok::<(), std::convert::Infallible>(())
            })
            .unwrap();
    }
    interactions
}

#[test]
fn the_oracle_is_scored_at_every_interaction_and_names_the_right_class() {
    let source = Source::procedural(2);
    let report = eval_masker(&source, &oracle(6), None, &Silent).unwrap();
    assert_eq!(report.episodes, 6);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let total = &report.tallies.total;
    assert_eq!(
        total.interactions + report.unaimed,
        interaction_states(&source, 6)
    );
    assert!(total.interactions > 0);
    let summary = total.summary();
    assert_eq!(summary.class_hit_rate, 1.0, "{summary:?}");
    assert!(summary.hit_rate > 0.8, "{summary:?}");
    // Every miss is named, and counted once.
    let misses: usize = report.tallies.misses.values().sum();
    assert_eq!(misses, total.interactions - total.hits);
    // Parallel workers give the same figures run after run.
    let again = eval_masker(&source, &oracle(6), None, &Silent).unwrap();
    assert_eq!(again.tallies, report.tallies);
    assert_eq!(again.unaimed, report.unaimed);
}

#[test]
fn the_masker_report_writes_its_figures_as_json() {
    let report = eval_masker(&Source::procedural(2), &oracle(2), None, &Silent).unwrap();
    let json = report.to_json();
    for key in [
        "hit_rate",
        "per_group",
        "per_size",
        "misses",
        "episodes",
        "unscored_interactions",
        "skipped_episodes",
    ] {
        assert!(json.get(key).is_some(), "no {key} in {json}");
    }
    assert_eq!(json["episodes"], 2);
    assert_eq!(
        json["hit_rate"].as_f64().unwrap(),
        report.tallies.total.summary().hit_rate
    );
    assert_eq!(json["unscored_interactions"], report.unaimed);
    assert_eq!(json["split"], serde_json::Value::Null);
}

#[test]
fn a_tiny_segmenter_trains_into_a_run_folder_that_records_its_data() {
    let source = Source::procedural(1);
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let options = SegmenterTraining {
        trajectories: 4,
        layers: SegmenterConfig {
            stem: 4,
            context: 4,
            decoder: 4,
            full_stem: 4,
            boundaries: false,
        },
        init: None,
        train: MaskerTrainConfig {
            epochs: 1,
            batch: 8,
            ..MaskerTrainConfig::default()
        },
        navigation_every: 0,
        resume: false,
        threads: 1,
    };
    let trained = train_segmenter(&source, &run, &options, &Silent).unwrap();
    assert_eq!(trained.dir, run.join(COMPONENT));
    assert_eq!(trained.episodes, 4);
    assert_eq!(trained.epochs.len(), 1);
    assert!(trained.frames > 0);
    let masker = LearnedMasker::load(&run.join(COMPONENT)).unwrap();
    assert_eq!(masker.config(), options.layers);
    let record = TrainedOn::read(&run.join(COMPONENT), COMPONENT).unwrap();
    assert_eq!(
        record,
        TrainedOn {
            source: "procedural episodes of series 1".into(),
            episodes: 4,
            initialised_from: None,
        }
    );
    // Held-out trajectories need ALFRED's: a procedural series has no end to hold out from.
    let held_out = MaskerEvaluation {
        masker: MaskerUnderTest::Learned {
            run: run.clone(),
            regions: true,
            threshold: DEFAULT_THRESHOLD,
            aim_power: AIM_POWER,
            true_proposals: None,
        },
        limit: Some(2),
        held_out: true,
        min_score: 0.0,
    };
    match eval_masker(&source, &held_out, None, &Silent) {
        Err(EpisodeError::Invalid(message)) => {
            assert!(message.contains("--held-out"), "{message}");
            assert!(message.contains("ALFRED"), "{message}");
        }
        other => panic!("expected a refusal, got {:?}", other.map(|r| r.tallies)),
    }
}
