//! The external adapter against the bundled colour-key detector and against broken peers.

use hacr_mask_rcnn_adapter::{ExternalMasker, MaskerError};
use hacr_types::{ObjectClass, ObjectMasker, Observation, RgbFrame};

const DETECTOR: &str = env!("CARGO_BIN_EXE_hacr-colour-key-detector");

/// A 20 x 20 grey frame with a red 3 x 3 square at (2, 2) and a red 2 x 2 square at (10, 12).
fn frame() -> RgbFrame {
    let mut pixels = vec![[90u8, 90, 90]; 400];
    for (r0, c0, side) in [(2, 2, 3), (10, 12, 2)] {
        for r in r0..r0 + side {
            for c in c0..c0 + side {
                pixels[r * 20 + c] = [255, 0, 0];
            }
        }
    }
    RgbFrame { size: 20, pixels }
}

/// The frame as an observation, as an agent's loop hands it to a masker.
fn seen(frame: &RgbFrame) -> Observation {
    Observation {
        rgb: frame.clone(),
        failure: None,
        instances: None,
    }
}

fn class(name: &str) -> ObjectClass {
    ObjectClass::from_name(name).unwrap()
}

#[test]
fn the_detector_process_answers_each_frame_with_scored_instance_masks() {
    let args = ["--key".to_string(), "Apple=255,0,0".to_string()];
    let mut masker = ExternalMasker::spawn(DETECTOR, &args).unwrap();
    let f = frame();
    for _ in 0..2 {
        let found = masker.instances(&seen(&f), class("Apple")).unwrap();
        assert_eq!(found.len(), 2);
        // The larger square scores higher and comes first.
        assert_eq!(found[0].mask.area(), 9);
        assert_eq!(found[1].mask.area(), 4);
        assert!(found[0].score > found[1].score);
        assert!(found[0].mask.get(2, 2) && found[0].mask.get(4, 4) && !found[0].mask.get(5, 5));
        assert!(found[1].mask.get(11, 13));
    }
    assert!(masker
        .instances(&seen(&f), class("Mug"))
        .unwrap()
        .is_empty());
}

#[test]
fn a_detector_that_dies_is_reported_with_the_unanswered_request() {
    let args = [
        "--key".to_string(),
        "Apple=255,0,0".to_string(),
        "--exit-after".to_string(),
        "1".to_string(),
    ];
    let mut masker = ExternalMasker::spawn(DETECTOR, &args).unwrap();
    assert_eq!(
        masker
            .instances(&seen(&frame()), class("Apple"))
            .unwrap()
            .len(),
        2
    );
    let err = masker
        .instances(&seen(&frame()), class("Apple"))
        .unwrap_err();
    assert!(matches!(err, MaskerError::Exited { id: 1, .. }), "{err}");
    assert!(
        err.to_string().contains("before answering request 1"),
        "{err}"
    );
}

#[test]
fn malformed_replies_name_the_field_and_missing_programs_the_command() {
    // A peer that answers every request with an instance lacking its runs.
    let script = r#"while read l; do echo '{"id": 0, "instances": [{"class": "Apple", "score": 0.5}]}'; done"#;
    let mut masker = ExternalMasker::spawn("sh", &["-c".into(), script.into()]).unwrap();
    let err = masker
        .instances(&seen(&frame()), class("Apple"))
        .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("instances[0]") && text.contains("runs"),
        "{text}"
    );
    // A peer that echoes the request back answers with neither instances nor an error.
    let mut echo = ExternalMasker::spawn("cat", &[]).unwrap();
    let err = echo.instances(&seen(&frame()), class("Apple")).unwrap_err();
    assert!(
        err.to_string()
            .contains("neither field instances nor field error"),
        "{err}"
    );
    // A reply for a class outside the vocabulary, and runs outside the frame.
    let script = r#"read l; echo '{"id": 0, "instances": [{"class": "Unicorn", "score": 0.5, "runs": []}]}'; read l; echo '{"id": 1, "instances": [{"class": "Apple", "score": 0.5, "runs": [[399, 5]]}]}'"#;
    let mut odd = ExternalMasker::spawn("sh", &["-c".into(), script.into()]).unwrap();
    let err = odd.instances(&seen(&frame()), class("Apple")).unwrap_err();
    assert!(err.to_string().contains("instances[0].class"), "{err}");
    let err = odd.instances(&seen(&frame()), class("Apple")).unwrap_err();
    assert!(err.to_string().contains("instances[0].runs"), "{err}");
    let err = ExternalMasker::spawn("/nonexistent/detector", &[]).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("cannot start detector \"/nonexistent/detector\""),
        "{err}"
    );
}
