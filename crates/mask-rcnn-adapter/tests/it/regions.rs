//! The region classifier: its features and labels, what it learns, and its checkpoint.

use hacr_mask_rcnn_adapter::regions::{
    region_features, region_label, RegionHead, RegionSample, RegionTrainConfig, REGION_FEATURES,
};
use hacr_mask_rcnn_adapter::segmenter::{INPUT_SIZE, OUTPUT_SIZE};
use hacr_mask_rcnn_adapter::MaskerError;
use hacr_types::{ObjectClass, N_OBJECT_CLASSES};

fn index(name: &str) -> usize {
    ObjectClass::from_name(name).unwrap().index()
}

/// The features of a proposal whose mean probabilities are `mass` (the rest background), over a
/// 2 x 3 block of cells at the grid's origin, with one colour.
fn features(mass: &[(&str, f32)], colour: [f32; 3]) -> Vec<f32> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let mut probs = vec![0f32; N_OBJECT_CLASSES * cells];
    let region: Vec<usize> = (0..2)
        .flat_map(|r| (0..3).map(move |c| r * OUTPUT_SIZE + c))
        .collect();
    for &i in &region {
        probs[i] = 1.0 - mass.iter().map(|m| m.1).sum::<f32>();
        for &(name, p) in mass {
            probs[index(name) * cells + i] = p;
        }
    }
    let plane = INPUT_SIZE * INPUT_SIZE;
    let mut pixels = vec![0f32; 3 * plane];
    for (k, v) in colour.iter().enumerate() {
        pixels[k * plane..(k + 1) * plane].fill(*v);
    }
    region_features(&probs, &pixels, &region)
}

#[test]
fn features_hold_the_mean_probabilities_shape_and_colour_and_labels_the_majority() {
    let f = features(&[("Tomato", 0.6), ("Apple", 0.3)], [0.8, 0.2, 0.1]);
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
        close(g[5], 0.8) && close(g[6], 0.2) && close(g[7], 0.1),
        "{g:?}"
    );
    assert!(g[8..].iter().all(|&s| close(s, 0.0)), "{g:?}");
    // The most frequent label wins; a tie goes to the lower class.
    assert_eq!(region_label(&[0, 5, 5, 7, 7, 7], &[0, 1, 2, 3, 4, 5]), 7);
    assert_eq!(region_label(&[0, 5, 5, 7, 7, 7], &[1, 2, 3, 4]), 5);
    assert_eq!(region_label(&[3, 0, 0], &[0, 1, 2]), 0);
}

#[test]
fn the_head_learns_what_the_segmenter_confuses_and_reloads_to_the_same_answers() {
    // The segmenter says "tomato, maybe apple" for both; only the colour tells them apart.
    let look_alike = [("Tomato", 0.6), ("Apple", 0.3)];
    let apple = features(&look_alike, [0.9, 0.2, 0.2]);
    let tomato = features(&look_alike, [0.3, 0.1, 0.1]);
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
    let mut head = RegionHead::untrained(5).unwrap();
    let train = RegionTrainConfig {
        epochs: 150,
        batch: 16,
        lr: 2e-2,
        seed: 5,
    };
    let epochs = head.train(&samples, train, |_, _, _, _| {}).unwrap();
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
    std::fs::write(&config, r#"{"features": 3, "classes": 119}"#).unwrap();
    let err = RegionHead::load(&run).unwrap_err();
    assert!(matches!(err, MaskerError::Checkpoint(_)));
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
    let err = head.train(&bad, train, |_, _, _, _| {}).unwrap_err();
    assert!(err.to_string().contains("sample 0 has 4 features"), "{err}");
}
