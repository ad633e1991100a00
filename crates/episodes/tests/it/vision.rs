//! The encoder's jobs on expert episodes: what `eval_encoder` refuses.

use hacr_episodes::vision::{eval_encoder, EncoderEvaluation};
use hacr_episodes::{EpisodeError, Silent};
use hacr_vision::{EncoderConfig, VisualEncoder};

use crate::replica_source;

#[test]
fn the_probe_is_not_fitted_on_the_split_it_scores() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path();
    VisualEncoder::untrained(EncoderConfig::default(), 1)
        .unwrap()
        .save(&run.join("encoder"), Default::default(), Default::default())
        .unwrap();
    // The saved encoder loads, so a refusal is about the splits.
    VisualEncoder::load(&run.join("encoder")).unwrap();
    let evaluation = EncoderEvaluation {
        split: "valid_seen".into(),
        limit: 1,
        probe_split: "valid_seen".into(),
        probe_trajectories: 1,
        every: 5,
        seed: 1,
    };
    match eval_encoder(&replica_source("train"), run, &evaluation, &Silent) {
        Err(EpisodeError::Invalid(message)) => {
            assert!(message.contains("--probe-split valid_seen"), "{message}");
        }
        other => panic!("expected a refusal, got {:?}", other.map(|r| r.split)),
    }
}
