//! The learned masker: it learns a toy segmentation, and a saved checkpoint loads back exactly.

use hacr_mask_rcnn_adapter::regions::RegionHead;
use std::collections::BTreeMap;

use hacr_mask_rcnn_adapter::segmenter::{cell_labels, proposals, region_mask, SegmenterConfig};
use hacr_mask_rcnn_adapter::{LearnedMasker, MaskerError, MaskerTrainConfig, SegSample};
use hacr_types::{InstanceFrame, ObjectClass, ObjectMasker, Observation, RgbFrame, FRAME_SIZE};

/// A frame as an observation, as an agent's loop hands it to a masker.
fn seen(frame: &RgbFrame) -> Observation {
    Observation {
        rgb: frame.clone(),
        failure: None,
        instances: None,
    }
}

/// A grey 300x300 frame with a red square of side 120 at (`row`, `col`), and its labels (the
/// square is an apple, the rest background).
fn toy(row: usize, col: usize) -> (RgbFrame, SegSample) {
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mut pixels = vec![[120u8, 120, 120]; FRAME_SIZE * FRAME_SIZE];
    let mut instance = vec![0u32; FRAME_SIZE * FRAME_SIZE];
    for r in row..row + 120 {
        for c in col..col + 120 {
            pixels[r * FRAME_SIZE + c] = [220, 30, 30];
            instance[r * FRAME_SIZE + c] = 1;
        }
    }
    let frame = RgbFrame {
        size: FRAME_SIZE,
        pixels,
    };
    let truth = InstanceFrame {
        size: FRAME_SIZE,
        ids: instance,
        classes: BTreeMap::from([(1, apple)]),
    };
    let labels = cell_labels(&truth);
    let sample = SegSample {
        frame: frame.clone(),
        labels,
        boundaries: Vec::new(),
    };
    (frame, sample)
}

#[test]
fn the_masker_learns_a_toy_scene_and_reloads_to_the_same_answers() {
    let samples: Vec<SegSample> = [(20, 20), (100, 170), (170, 30), (150, 150)]
        .iter()
        .map(|&(r, c)| toy(r, c).1)
        .collect();
    let config = SegmenterConfig {
        stem: 8,
        context: 8,
        decoder: 8,
        full_stem: 4,
        boundaries: false,
    };
    let mut masker = LearnedMasker::untrained(config, 3).unwrap();
    let train = MaskerTrainConfig {
        epochs: 80,
        batch: 2,
        lr: 3e-3,
        seed: 3,
        class_weight_cap: 0.0,
    };
    let epochs = masker.train(&samples, train, |_, _, _, _| {}).unwrap();
    let (first, last) = (epochs[0], *epochs.last().unwrap());
    assert!(
        last.loss < first.loss / 4.0,
        "loss {} -> {}",
        first.loss,
        last.loss
    );
    assert!(last.object_cell_accuracy > 0.9, "{last:?}");
    // A square where none was seen in training is found as one apple over it.
    let (frame, _) = toy(120, 60);
    let apple = ObjectClass::from_name("Apple").unwrap();
    let found = masker.instances(&seen(&frame), apple).unwrap();
    assert!(!found.is_empty());
    let m = &found[0].mask;
    assert!(m.get(150, 90) && !m.get(10, 280));
    assert!(found[0].score > 0.5);
    // Its presence score says whether an apple shows: high over the square, low on a frame
    // without one, and low for a class the square is not.
    let grey = RgbFrame {
        size: FRAME_SIZE,
        pixels: vec![[120u8, 120, 120]; FRAME_SIZE * FRAME_SIZE],
    };
    let mug = ObjectClass::from_name("Mug").unwrap();
    let shown = masker.presence(&seen(&frame), apple).unwrap().unwrap();
    assert!(shown > 0.5, "{shown}");
    for (absent, what) in [
        (masker.presence(&seen(&grey), apple).unwrap(), "no square"),
        (masker.presence(&seen(&frame), mug).unwrap(), "a mug"),
    ] {
        assert!(absent.is_none_or(|p| p < 0.1), "{what}: {absent:?}");
    }
    // Saved and loaded, it gives the same probabilities.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("masker");
    masker
        .save(&run, Default::default(), Default::default())
        .unwrap();
    let mut loaded = LearnedMasker::load(&run).unwrap();
    assert_eq!(
        loaded.cell_probabilities(&frame).unwrap(),
        masker.cell_probabilities(&frame).unwrap()
    );
    // With a region classifier the candidates are proposals of the segmenter, scored by it.
    loaded.set_regions(Some(RegionHead::untrained(1, true).unwrap()));
    assert!(loaded.has_regions() && !masker.has_regions());
    let rescored = loaded.candidates(&frame, apple).unwrap();
    let probs = masker.cell_probabilities(&frame).unwrap();
    let all: Vec<Vec<u8>> = proposals(&probs, None)
        .iter()
        .map(|r| region_mask(r, FRAME_SIZE).pixels().to_vec())
        .collect();
    assert!(!rescored.is_empty());
    assert!(rescored
        .iter()
        .all(|c| all.contains(&c.mask.pixels().to_vec())));
    assert!(rescored.windows(2).all(|w| w[0].score >= w[1].score));
    assert!(rescored.iter().all(|i| (0.0..=1.0).contains(&i.score)));
    // With it, presence is its probability of the class, at least each candidate's score (its
    // probability times an aim of at most 1).
    let presence = loaded.presence(&seen(&frame), apple).unwrap().unwrap();
    assert!((0.0..=1.0).contains(&presence));
    assert!(rescored.iter().all(|c| c.score <= presence + 1e-6));
    // Given regions are scored as its own proposals are; a cell off the grid is refused.
    let given = proposals(&probs, None);
    let of_given = loaded.candidates_of_regions(&frame, apple, &given).unwrap();
    assert_eq!(of_given, rescored);
    let err = loaded
        .candidates_of_regions(&frame, apple, &[vec![0], vec![3, 75 * 75]])
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        "region 1 holds cell 5625, the masker's output grid has 5625 cells"
    );
    // A folder without a checkpoint says so.
    let err = LearnedMasker::load(dir.path()).unwrap_err();
    assert!(matches!(err, MaskerError::Checkpoint(_)));
    assert!(
        err.to_string().contains("manifest.json is missing"),
        "{err}"
    );
}

#[test]
fn an_interrupted_run_resumes_to_the_weights_of_an_uninterrupted_one() {
    let samples: Vec<SegSample> = [(20, 20), (100, 170), (170, 30)]
        .iter()
        .map(|&(r, c)| toy(r, c).1)
        .collect();
    let config = SegmenterConfig {
        stem: 4,
        context: 4,
        decoder: 4,
        full_stem: 0,
        boundaries: false,
    };
    let train = MaskerTrainConfig {
        epochs: 4,
        batch: 2,
        lr: 3e-3,
        seed: 9,
        class_weight_cap: 5.0,
    };
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    // The uninterrupted run; the folder as it stood after epoch 1 is copied aside, as if the
    // run had stopped there.
    let mut uninterrupted = LearnedMasker::untrained(config, 9).unwrap();
    let (all, resumed) = uninterrupted
        .train_into(
            &whole,
            &samples,
            train,
            false,
            &Default::default(),
            |epoch, step, _, _| {
                if epoch == 2 && step == 0 {
                    std::fs::create_dir_all(&cut).unwrap();
                    for entry in std::fs::read_dir(&whole).unwrap() {
                        let path = entry.unwrap().path();
                        std::fs::copy(&path, cut.join(path.file_name().unwrap())).unwrap();
                    }
                }
            },
        )
        .unwrap();
    assert_eq!((all.len(), resumed), (4, 0));
    // Resumes the run copied aside, into `masker`.
    let resume = |masker: &mut LearnedMasker, train: MaskerTrainConfig, samples: &[SegSample]| {
        masker.train_into(
            &cut,
            samples,
            train,
            true,
            &Default::default(),
            |_, _, _, _| {},
        )
    };
    let mut again = LearnedMasker::untrained(config, 9).unwrap();
    let (epochs, resumed) = resume(&mut again, train, &samples).unwrap();
    assert_eq!(resumed, 2);
    assert_eq!(epochs, all);
    let (frame, _) = toy(120, 60);
    assert_eq!(
        again.cell_probabilities(&frame).unwrap(),
        uninterrupted.cell_probabilities(&frame).unwrap()
    );
    assert_eq!(
        std::fs::read(cut.join("model.safetensors")).unwrap(),
        std::fs::read(whole.join("model.safetensors")).unwrap()
    );
    // Other settings, or other frames, are refused, naming what differs.
    let refused = |train: MaskerTrainConfig, samples: &[SegSample]| {
        let mut fresh = LearnedMasker::untrained(config, 9).unwrap();
        resume(&mut fresh, train, samples).unwrap_err().to_string()
    };
    let other = MaskerTrainConfig { lr: 1e-3, ..train };
    let err = refused(other, &samples);
    assert!(
        err.contains("cannot resume") && err.contains("train_state.json"),
        "{err}"
    );
    let err = refused(train, &samples[..2]);
    assert!(err.contains("3 samples, now 2"), "{err}");
    // A save cut off before its manifest cannot be resumed.
    std::fs::remove_file(cut.join("manifest.json")).unwrap();
    let err = refused(train, &samples);
    assert!(err.contains("interrupted"), "{err}");
}

#[test]
fn a_checkpoint_written_before_the_full_resolution_layer_and_boundaries_still_loads() {
    let dir = tempfile::tempdir().unwrap();
    let (frame, _) = toy(120, 60);
    // Saves a segmenter and drops `full_stem` and `boundaries` from its config, as the first
    // checkpoints lack them.
    let saved_without_field = |full_stem: usize| {
        let config = SegmenterConfig {
            stem: 4,
            context: 4,
            decoder: 4,
            full_stem,
            boundaries: false,
        };
        let masker = LearnedMasker::untrained(config, 2).unwrap();
        let run = dir.path().join(format!("full{full_stem}"));
        masker
            .save(&run, Default::default(), Default::default())
            .unwrap();
        let path = run.join("config.json");
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(json["full_stem"], full_stem);
        json.as_object_mut().unwrap().remove("full_stem");
        json.as_object_mut().unwrap().remove("boundaries");
        std::fs::write(&path, json.to_string()).unwrap();
        (masker, run)
    };
    // Without the field the segmenter averages the frame down, as those checkpoints did.
    let (masker, run) = saved_without_field(0);
    let loaded = LearnedMasker::load(&run).unwrap();
    assert_eq!(
        loaded.cell_probabilities(&frame).unwrap(),
        masker.cell_probabilities(&frame).unwrap()
    );
    // Weights of a full-resolution segmenter under such a config are refused, naming a tensor.
    let (_, run) = saved_without_field(4);
    let err = LearnedMasker::load(&run).unwrap_err().to_string();
    assert!(err.contains("masker.stem.weight"), "{err}");
}

#[test]
fn a_segmenter_with_boundaries_learns_to_part_two_apples_side_by_side() {
    // Two apples of 60 x 60 pixels side by side, a dark line of 4 pixels between them.
    let apple = ObjectClass::from_name("Apple").unwrap();
    let pair = |row: usize, col: usize| {
        let mut pixels = vec![[120u8, 120, 120]; FRAME_SIZE * FRAME_SIZE];
        let mut instance = vec![0u32; FRAME_SIZE * FRAME_SIZE];
        for r in row..row + 60 {
            for c in col..col + 124 {
                let (id, colour) = match c - col {
                    ..60 => (1, [220, 30, 30]),
                    60..64 => (1, [60, 10, 10]),
                    _ => (2, [220, 30, 30]),
                };
                pixels[r * FRAME_SIZE + c] = colour;
                instance[r * FRAME_SIZE + c] = id;
            }
        }
        let truth = InstanceFrame {
            size: FRAME_SIZE,
            ids: instance,
            classes: BTreeMap::from([(1, apple), (2, apple)]),
        };
        let frame = RgbFrame {
            size: FRAME_SIZE,
            pixels,
        };
        SegSample::new(frame, &truth, true)
    };
    let samples: Vec<SegSample> = [(20, 20), (100, 140), (200, 40), (140, 100)]
        .iter()
        .map(|&(r, c)| pair(r, c))
        .collect();
    let config = SegmenterConfig {
        stem: 8,
        context: 8,
        decoder: 8,
        full_stem: 4,
        boundaries: true,
    };
    let train = MaskerTrainConfig {
        epochs: 80,
        batch: 2,
        lr: 3e-3,
        seed: 3,
        class_weight_cap: 0.0,
    };
    // Samples without boundary targets are refused, naming the first.
    let mut masker = LearnedMasker::untrained(config, 3).unwrap();
    let bare: Vec<SegSample> = samples
        .iter()
        .map(|s| SegSample {
            boundaries: Vec::new(),
            ..s.clone()
        })
        .collect();
    let err = masker.train(&bare, train, |_, _, _, _| {}).unwrap_err();
    assert!(
        err.to_string().contains("sample 0 has 0 boundary targets"),
        "{err}"
    );
    masker.train(&samples, train, |_, _, _, _| {}).unwrap();
    // On a pair placed where none was seen, the apples are two proposals, each mostly one apple.
    let test = pair(60, 80);
    let (probs, regions) = masker.proposals(&test.frame).unwrap();
    let big: Vec<&Vec<usize>> = regions.iter().filter(|r| r.len() >= 100).collect();
    assert_eq!(
        big.len(),
        2,
        "{:?}",
        regions.iter().map(Vec::len).collect::<Vec<_>>()
    );
    for r in &big {
        let apples = r
            .iter()
            .filter(|&&i| test.labels[i] == apple.index() as u32)
            .count();
        assert!(apples * 10 >= r.len() * 9);
    }
    // Without the cut they are one region.
    let merged = proposals(&probs, None);
    assert!(merged.iter().filter(|r| r.len() >= 100).count() < 2);
    let found = masker.instances(&seen(&test.frame), apple).unwrap();
    assert!(found.len() >= 2);
}
