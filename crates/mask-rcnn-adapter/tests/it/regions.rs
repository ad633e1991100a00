//! The region classifier: its features and labels, what it learns, and its checkpoint.

use hacr_mask_rcnn_adapter::regions::{
    query_aims, region_features, region_label, RegionHead, RegionQuery, RegionSample,
    RegionTrainConfig, COMPETING_PROBABILITY, PATTERN_FEATURES, REGION_FEATURES,
};
use hacr_mask_rcnn_adapter::segmenter::OUTPUT_SIZE;
use hacr_mask_rcnn_adapter::MaskerError;
use hacr_types::{ObjectClass, RgbFrame, FRAME_SIZE, N_OBJECT_CLASSES};

fn index(name: &str) -> usize {
    ObjectClass::from_name(name).unwrap().index()
}

/// Per-cell probabilities that are `mass` (the rest background) over `region`.
fn probabilities(mass: &[(&str, f32)], region: &[usize]) -> Vec<f32> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let mut probs = vec![0f32; N_OBJECT_CLASSES * cells];
    for &i in region {
        probs[i] = 1.0 - mass.iter().map(|m| m.1).sum::<f32>();
        for &(name, p) in mass {
            probs[index(name) * cells + i] = p;
        }
    }
    probs
}

/// The cells of a block of `rows` x `cols` at the grid's origin.
fn block(rows: usize, cols: usize) -> Vec<usize> {
    (0..rows)
        .flat_map(|r| (0..cols).map(move |c| r * OUTPUT_SIZE + c))
        .collect()
}

/// A 300 x 300 frame whose pixel (row, column) has colour `paint(row, column)`.
fn frame(paint: impl Fn(usize, usize) -> [u8; 3]) -> RgbFrame {
    RgbFrame {
        size: FRAME_SIZE,
        pixels: (0..FRAME_SIZE * FRAME_SIZE)
            .map(|i| paint(i / FRAME_SIZE, i % FRAME_SIZE))
            .collect(),
    }
}

/// The features of a proposal whose mean probabilities are `mass`, over a 2 x 3 block of cells
/// at the grid's origin, in one colour.
fn features(mass: &[(&str, f32)], colour: [u8; 3]) -> Vec<f32> {
    let region = block(2, 3);
    region_features(
        &probabilities(mass, &region),
        &frame(|_, _| colour),
        &region,
    )
}

#[test]
fn features_hold_the_mean_probabilities_shape_and_colour_and_labels_the_majority() {
    let f = features(&[("Tomato", 0.6), ("Apple", 0.3)], [204, 51, 26]);
    assert_eq!(f.len(), REGION_FEATURES);
    let close = |a: f32, b: f32| (a - b).abs() < 1e-5;
    assert!(close(f[index("Tomato")], 0.6) && close(f[index("Apple")], 0.3));
    assert!(close(f[0], 0.1));
    let g = &f[N_OBJECT_CLASSES..];
    let side = OUTPUT_SIZE as f32;
    let cells = (OUTPUT_SIZE * OUTPUT_SIZE) as f32;
    assert!(close(g[0], 7f32.ln() / (1.0 + cells).ln()), "{g:?}");
    assert!(close(g[1], 2.0 / side) && close(g[2], 3.0 / side), "{g:?}");
    assert!(close(g[3], 0.5 / side) && close(g[4], 1.0 / side), "{g:?}");
    assert!(
        close(g[5], 0.8) && close(g[6], 0.2) && close(g[7], 26.0 / 255.0),
        "{g:?}"
    );
    assert!(g[8..11].iter().all(|&s| close(s, 0.0)), "{g:?}");
    // A flat colour has no pattern: no darkening, no dark share, no crossings.
    assert_eq!(g[11..].len(), PATTERN_FEATURES);
    assert!(
        close(g[11], 1.0) && g[12..].iter().all(|&s| s == 0.0),
        "{g:?}"
    );
    // The most frequent label wins; a tie goes to the lower class.
    assert_eq!(region_label(&[0, 5, 5, 7, 7, 7], &[0, 1, 2, 3, 4, 5]), 7);
    assert_eq!(region_label(&[0, 5, 5, 7, 7, 7], &[1, 2, 3, 4]), 5);
    assert_eq!(region_label(&[3, 0, 0], &[0, 1, 2]), 0);
}

#[test]
fn pattern_features_measure_how_deep_how_dark_and_how_fine_a_pattern_is() {
    // Vertical stripes four pixels wide, light 200 and dark 140, over a block of 10 x 10 cells
    // (40 x 40 pixels): each row crosses 9 times in its 39 pairs inside the block.
    let region = block(10, 10);
    let stripes = frame(|_, c| if c / 4 % 2 == 0 { [200; 3] } else { [140; 3] });
    let f = region_features(
        &probabilities(&[("Apple", 0.8)], &region),
        &stripes,
        &region,
    );
    let p = &f[REGION_FEATURES - PATTERN_FEATURES..];
    let close = |a: f32, b: f32| (a - b).abs() < 1e-5;
    assert!(close(p[0], 0.7), "{p:?}");
    assert!(close(p[1], 0.5), "{p:?}");
    assert!(close(p[2], 9.0 / 39.0) && p[3] == 0.0, "{p:?}");
    assert!(close(p[4], 9.0 / 39.0 * 4.0) && p[5] == 0.0, "{p:?}");
    // Turned a quarter, the stripes swap the two directions.
    let turned = frame(|r, _| if r / 4 % 2 == 0 { [200; 3] } else { [140; 3] });
    let q = region_features(&probabilities(&[("Apple", 0.8)], &region), &turned, &region);
    let q = &q[REGION_FEATURES - PATTERN_FEATURES..];
    assert!(
        q[2] == 0.0 && close(q[3], p[2]) && close(q[5], p[4]),
        "{q:?}"
    );
    // Dots darken a smaller share than stripes.
    let dots = frame(|r, c| {
        if r % 8 < 3 && c % 8 < 3 {
            [140; 3]
        } else {
            [200; 3]
        }
    });
    let d = region_features(&probabilities(&[("Apple", 0.8)], &region), &dots, &region);
    let d = &d[REGION_FEATURES - PATTERN_FEATURES..];
    assert!(d[1] > 0.0 && d[1] < 0.2, "{d:?}");
}

#[test]
fn the_head_learns_what_the_segmenter_confuses_and_reloads_to_the_same_answers() {
    // The segmenter says "tomato, maybe apple" for both; only the colour tells them apart.
    let look_alike = [("Tomato", 0.6), ("Apple", 0.3)];
    let apple = features(&look_alike, [230, 51, 51]);
    let tomato = features(&look_alike, [77, 26, 26]);
    let samples: Vec<RegionSample> = (0..64)
        .map(|i| {
            let (features, name) = if i % 2 == 0 {
                (apple.clone(), "Apple")
            } else {
                (tomato.clone(), "Tomato")
            };
            RegionSample {
                features,
                label: index(name) as u32,
                cells: 1 + i % 5,
            }
        })
        .collect();
    let mut head = RegionHead::untrained(5, false).unwrap();
    let train = RegionTrainConfig {
        epochs: 150,
        batch: 16,
        lr: 2e-2,
        seed: 5,
        query_weight: 0.0,
    };
    let epochs = head.train(&samples, &[], train, |_, _, _, _| {}).unwrap();
    let (first, last) = (epochs[0], *epochs.last().unwrap());
    assert!(last.loss < first.loss / 4.0, "{first:?} -> {last:?}");
    assert!((last.accuracy - 1.0).abs() < 1e-9, "{last:?}");
    let both: Vec<f32> = apple.iter().chain(&tomato).copied().collect();
    let p = head.probabilities(&both, 2).unwrap();
    assert_eq!(p.len(), 2 * N_OBJECT_CLASSES);
    let (a, t) = (index("Apple"), index("Tomato"));
    assert!(
        p[a] > 0.5 && p[N_OBJECT_CLASSES + t] > 0.5,
        "{} {}",
        p[a],
        p[N_OBJECT_CLASSES + t]
    );
    assert!(head.probabilities(&[], 0).unwrap().is_empty());
    // Saved and loaded, it answers the same.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("masker-regions");
    head.save(&run, Default::default(), Default::default())
        .unwrap();
    let loaded = RegionHead::load(&run).unwrap();
    assert_eq!(loaded.probabilities(&both, 2).unwrap(), p);
    // A head built for other features is refused, naming the file.
    let config = run.join("config.json");
    std::fs::write(&config, r#"{"features": 3, "hidden": 256, "classes": 119}"#).unwrap();
    let err = RegionHead::load(&run).unwrap_err();
    assert!(matches!(err, MaskerError::Config { .. }));
    assert!(
        err.to_string().contains("config.json") && err.to_string().contains("3 features"),
        "{err}"
    );
    // Samples of the wrong width are refused before training.
    let bad = [RegionSample {
        features: vec![0.0; 4],
        label: 0,
        cells: 1,
    }];
    let err = head.train(&bad, &[], train, |_, _, _, _| {}).unwrap_err();
    assert!(err.to_string().contains("sample 0 has 4 features"), "{err}");
}

#[test]
fn the_choice_loss_ranks_the_aimed_instance_above_its_look_alikes() {
    // Every frame shows two cabinets the segmenter is equally sure of, one in the middle of the
    // view and one at its edge, and a patch of floor; the interaction aims at the middle one.
    // The class loss alone cannot tell the cabinets apart: both are cabinets.
    let cabinet = index("Cabinet");
    let at_column = |column: f32| {
        let mut f = features(&[("Cabinet", 0.9)], [120, 90, 60]);
        f[N_OBJECT_CLASSES + 4] = column;
        f
    };
    let (middle, edge) = (at_column(0.5), at_column(0.05));
    let floor = features(&[], [90, 90, 90]);
    let (mut samples, mut queries) = (Vec::new(), Vec::new());
    for k in 0..48 {
        let first = samples.len();
        // The aimed cabinet's place in the frame's list varies.
        let order = [[0, 1, 2], [1, 0, 2], [2, 1, 0]][k % 3];
        let mut target = 0;
        for (j, &which) in order.iter().enumerate() {
            let (features, label) = match which {
                0 => {
                    target = j;
                    (middle.clone(), cabinet)
                }
                1 => (edge.clone(), cabinet),
                _ => (floor.clone(), 0),
            };
            samples.push(RegionSample {
                features,
                label: label as u32,
                cells: 6,
            });
        }
        queries.push(RegionQuery {
            proposals: (first..first + 3).collect(),
            class: cabinet as u32,
            target,
        });
    }
    let train = RegionTrainConfig {
        epochs: 60,
        batch: 16,
        lr: 1e-2,
        seed: 3,
        query_weight: 1.0,
    };
    let mut head = RegionHead::untrained(3, true).unwrap();
    let epochs = head
        .train(&samples, &queries, train, |_, _, _, _| {})
        .unwrap();
    let (first, last) = (epochs[0], *epochs.last().unwrap());
    assert!(
        last.query_loss < first.query_loss / 2.0,
        "{first:?} -> {last:?}"
    );
    assert!((last.query_accuracy - 1.0).abs() < 1e-9, "{last:?}");
    let both: Vec<f32> = middle.iter().chain(&edge).copied().collect();
    let (p, aim) = head.predict(&both, 2).unwrap();
    let aim = aim.expect("the head has an aim");
    // Both stay cabinets to the class probabilities; the aim tells them apart.
    assert!(
        p[cabinet] > 0.5 && p[N_OBJECT_CLASSES + cabinet] > 0.5,
        "{p:?}"
    );
    assert!(aim[0] > 2.0 * aim[1], "aim {aim:?}");
    // Saved and loaded, the aim answers the same.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("masker-regions");
    head.save(&run, Default::default(), Default::default())
        .unwrap();
    let loaded = RegionHead::load(&run).unwrap();
    assert!(loaded.has_aim());
    assert_eq!(loaded.predict(&both, 2).unwrap().1.unwrap(), aim);
    // A query past the samples is refused before training, naming it.
    let bad = [RegionQuery {
        proposals: vec![0, samples.len()],
        class: cabinet as u32,
        target: 0,
    }];
    let err = head
        .train(&samples, &bad, train, |_, _, _, _| {})
        .unwrap_err();
    assert!(err.to_string().contains("query 0"), "{err}");
    // An aim with nothing to train it is refused, and so are queries for a head without one.
    let err = head
        .train(&samples, &[], train, |_, _, _, _| {})
        .unwrap_err();
    assert!(err.to_string().contains("aim"), "{err}");
    let mut plain = RegionHead::untrained(3, false).unwrap();
    let err = plain
        .train(&samples, &queries, train, |_, _, _, _| {})
        .unwrap_err();
    assert!(err.to_string().contains("aim"), "{err}");
}

#[test]
fn query_aims_temper_the_aims_and_leave_out_proposals_that_do_not_compete() {
    let (apple, bowl) = (ObjectClass::from_name("Apple").unwrap(), index("Bowl"));
    // Three proposals: the segmenter gives the first some apple; the head labels the second an
    // apple though the segmenter gives it none; the third is a bowl to both.
    let mut features = vec![0f32; 3 * REGION_FEATURES];
    features[apple.index()] = COMPETING_PROBABILITY;
    features[REGION_FEATURES + bowl] = 0.9;
    features[2 * REGION_FEATURES + bowl] = 0.9;
    let mut class_probs = vec![0f32; 3 * N_OBJECT_CLASSES];
    class_probs[bowl] = 0.6;
    class_probs[apple.index()] = 0.4;
    class_probs[N_OBJECT_CLASSES + apple.index()] = 0.5;
    class_probs[N_OBJECT_CLASSES + bowl] = 0.5;
    class_probs[2 * N_OBJECT_CLASSES + bowl] = 1.0;
    let aim = [0.25, 0.01, 1.0];
    let tempered = query_aims(&features, &class_probs, &aim, apple, 0.5);
    let expected = [0.5, 0.1, 0.0];
    for (got, want) in tempered.iter().zip(expected) {
        assert!((got - want).abs() < 1e-6, "{tempered:?}");
    }
    // Power 1 keeps the aims as trained.
    assert_eq!(
        query_aims(&features, &class_probs, &aim, apple, 1.0)[..2],
        aim[..2]
    );
    // For a class no proposal competes for, none is left out.
    let cup = ObjectClass::from_name("Cup").unwrap();
    assert_eq!(query_aims(&features, &class_probs, &aim, cup, 1.0), aim);
}

/// Proposals of two classes told apart by colour, and one choice per frame of three.
fn coloured_set() -> (Vec<RegionSample>, Vec<RegionQuery>) {
    let (tomato, apple) = (index("Tomato"), index("Apple"));
    let red = features(&[("Tomato", 0.6), ("Apple", 0.3)], [204, 51, 26]);
    let green = features(&[("Tomato", 0.6), ("Apple", 0.3)], [60, 160, 40]);
    let (mut samples, mut queries) = (Vec::new(), Vec::new());
    for k in 0..30 {
        let first = samples.len();
        for (f, label) in [(&red, tomato), (&green, apple), (&red, tomato)] {
            samples.push(RegionSample {
                features: f.clone(),
                label: label as u32,
                cells: 6,
            });
        }
        queries.push(RegionQuery {
            proposals: (first..first + 3).collect(),
            class: tomato as u32,
            target: 2 * (k % 2),
        });
    }
    (samples, queries)
}

#[test]
fn an_interrupted_run_resumes_to_the_weights_of_an_uninterrupted_one() {
    let (samples, queries) = coloured_set();
    let train = RegionTrainConfig {
        epochs: 4,
        batch: 8,
        lr: 1e-2,
        seed: 5,
        query_weight: 1.0,
    };
    let data = Default::default();
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    // The uninterrupted run; the folder as it stood after epoch 1 is copied aside, as if the
    // run had stopped there.
    let mut uninterrupted = RegionHead::untrained(5, true).unwrap();
    let (all, resumed) = uninterrupted
        .train_into(
            &whole,
            &samples,
            &queries,
            train,
            false,
            &data,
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
    // A fresh head (of another seed: its weights come from the folder) resumes the copy; only
    // the two epochs left are trained.
    let mut again = RegionHead::untrained(99, true).unwrap();
    let (epochs, resumed) = again
        .train_into(
            &cut,
            &samples,
            &queries,
            train,
            true,
            &data,
            |epoch, _, _, _| assert!(epoch >= 2, "epoch {epoch} trained again"),
        )
        .unwrap();
    assert_eq!(resumed, 2);
    // The resumed epochs' figures come back through JSON, exact to the last digit or so.
    assert_eq!(epochs.len(), all.len());
    for (a, b) in epochs.iter().zip(&all) {
        assert_eq!(a.epoch, b.epoch);
        for (x, y) in [
            (a.loss, b.loss),
            (a.accuracy, b.accuracy),
            (a.query_loss, b.query_loss),
        ] {
            assert!((x - y).abs() < 1e-12, "{a:?} against {b:?}");
        }
    }
    let probe: Vec<f32> = samples[..2]
        .iter()
        .flat_map(|s| s.features.clone())
        .collect();
    assert_eq!(
        again.predict(&probe, 2).unwrap(),
        uninterrupted.predict(&probe, 2).unwrap()
    );
    assert_eq!(
        std::fs::read(cut.join("model.safetensors")).unwrap(),
        std::fs::read(whole.join("model.safetensors")).unwrap()
    );
    // Other settings, or other proposals, are refused, naming the file.
    let refused = |train: RegionTrainConfig, samples: &[RegionSample]| {
        let mut fresh = RegionHead::untrained(5, true).unwrap();
        fresh
            .train_into(&cut, samples, &queries, train, true, &data, |_, _, _, _| {})
            .unwrap_err()
            .to_string()
    };
    let err = refused(RegionTrainConfig { lr: 1e-3, ..train }, &samples);
    assert!(
        err.contains("cannot resume") && err.contains("train_state.json"),
        "{err}"
    );
    let more: Vec<RegionSample> = samples.iter().chain(&samples[..1]).cloned().collect();
    let err = refused(train, &more);
    assert!(err.contains("90 samples, now 91"), "{err}");
}
