//! The training sets built from walked episodes: one sample per state of the right kind.

use hacr_episodes::samples::{aux_samples, probe_frames, segmenter_samples};
use hacr_episodes::{Silent, Source};
use hacr_mask_rcnn_adapter::segmenter::OUTPUT_SIZE;
use hacr_types::FRAME_SIZE;
use hacr_vision::Sampling;

/// What the samples of one state kind are checked against.
#[derive(Debug, Default, PartialEq)]
struct Counted {
    interactions: usize,
    steps_of_three: usize,
    /// Navigation states whose step is a multiple of three.
    navigation_of_three: usize,
    /// The next target's class index of each navigation state, in order.
    navigation_targets: Vec<Option<u16>>,
}

fn count(source: &Source, episodes: &[usize]) -> Counted {
    let mut counted = Counted::default();
    for &k in episodes {
        source
            .walk(k, |state| {
                counted.interactions += usize::from(state.interaction.is_some());
                counted.steps_of_three += usize::from(state.step.is_multiple_of(3));
                if state.navigating() {
                    counted.navigation_of_three += usize::from(state.step.is_multiple_of(3));
                    counted
                        .navigation_targets
                        .push(state.next_target.map(|c| c.index() as u16));
                }
                Ok::<(), std::convert::Infallible>(())
            })
            .unwrap();
    }
    counted
}

const EPISODES: [usize; 2] = [0, 1];

#[test]
fn the_segmenter_gets_one_frame_per_interaction_state() {
    let source = Source::procedural(3);
    let counted = count(&source, &EPISODES);
    let built = segmenter_samples(&source, &EPISODES, (false, 0), &Silent);
    assert!(built.skipped.is_empty(), "{:?}", built.skipped);
    assert!(counted.interactions > 0);
    assert_eq!(built.items.len(), counted.interactions);
    for sample in &built.items {
        assert_eq!(sample.labels.len(), OUTPUT_SIZE * OUTPUT_SIZE);
        assert_eq!(sample.frame.size, FRAME_SIZE);
        assert!(sample.boundaries.is_empty());
        // An interaction frame shows some object.
        assert!(sample.labels.iter().any(|&l| l != 0));
    }
    let with_boundaries = segmenter_samples(&source, &EPISODES, (true, 0), &Silent);
    assert_eq!(with_boundaries.items.len(), counted.interactions);
    assert!(with_boundaries
        .items
        .iter()
        .all(|s| s.boundaries.len() == OUTPUT_SIZE * OUTPUT_SIZE));
}

#[test]
fn the_segmenter_adds_every_nth_navigation_frame_when_asked() {
    let source = Source::procedural(3);
    let counted = count(&source, &EPISODES);
    let built = segmenter_samples(&source, &EPISODES, (false, 3), &Silent);
    assert!(counted.navigation_of_three > 0);
    assert_eq!(
        built.items.len(),
        counted.interactions + counted.navigation_of_three
    );
    // Some of the added views show no object at all, or another than an interaction's.
    let plain = segmenter_samples(&source, &EPISODES, (false, 0), &Silent);
    let interaction_labels: Vec<&Vec<u32>> = plain.items.iter().map(|s| &s.labels).collect();
    assert!(built
        .items
        .iter()
        .any(|s| !interaction_labels.contains(&&s.labels)));
}

#[test]
fn aux_samples_take_every_third_state() {
    let source = Source::procedural(3);
    let counted = count(&source, &EPISODES);
    let built = aux_samples(&source, &EPISODES, 3, 11, Sampling::Point, &Silent);
    assert!(built.skipped.is_empty(), "{:?}", built.skipped);
    assert_eq!(built.items.len(), counted.steps_of_three);
    // The same seed draws the same views.
    let again = aux_samples(&source, &EPISODES, 3, 11, Sampling::Point, &Silent);
    assert_eq!(again.items.len(), built.items.len());
    assert!(built
        .items
        .iter()
        .zip(&again.items)
        .all(|(a, b)| a.pixels == b.pixels && a.occupied == b.occupied));
}

#[test]
fn probe_frames_come_only_from_navigation_states() {
    let source = Source::procedural(3);
    let counted = count(&source, &EPISODES);
    let built = probe_frames(&source, &EPISODES, 1, Sampling::Point, &Silent);
    assert!(built.skipped.is_empty(), "{:?}", built.skipped);
    assert!(!counted.navigation_targets.is_empty());
    let targets: Vec<Option<u16>> = built.items.iter().map(|f| f.target).collect();
    assert_eq!(targets, counted.navigation_targets);
    for frame in &built.items {
        assert!(
            frame.present.windows(2).all(|w| w[0] < w[1]),
            "{:?}",
            frame.present
        );
    }
}

#[test]
fn an_episode_that_cannot_be_walked_is_listed_as_skipped() {
    let source = crate::replica_source("valid_seen");
    let past = source.count().unwrap();
    let built = segmenter_samples(&source, &[past], (false, 0), &Silent);
    assert!(built.items.is_empty());
    assert_eq!(built.skipped.len(), 1);
    assert_eq!(built.skipped[0].key, format!("valid_seen#{past}"));
    assert!(
        built.skipped[0].reason.contains("trajectories"),
        "{:?}",
        built.skipped
    );
}
