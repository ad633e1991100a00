//! The segmenter's decoding: region proposals from per-cell probabilities, scored per class.

use std::ops::Range;

use hacr_mask_rcnn_adapter::segmenter::{instances_of, proposals, MAX_CANDIDATES, OUTPUT_SIZE};
use hacr_types::{ObjectClass, FRAME_SIZE, N_OBJECT_CLASSES};

fn class(name: &str) -> ObjectClass {
    ObjectClass::from_name(name).unwrap()
}

/// A block of cells (rows, columns) and the probabilities of its classes; the remainder goes to
/// background.
type Block<'a> = (Range<usize>, Range<usize>, Vec<(&'a str, f32)>);

/// Per-cell probabilities that are background everywhere but in the given blocks.
fn probabilities(blocks: &[Block]) -> Vec<f32> {
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let mut probs = vec![0f32; N_OBJECT_CLASSES * cells];
    probs[..cells].fill(1.0);
    for (rows, cols, mass) in blocks {
        for r in rows.clone() {
            for c in cols.clone() {
                let i = r * OUTPUT_SIZE + c;
                probs[i] = 1.0 - mass.iter().map(|m| m.1).sum::<f32>();
                for &(name, p) in mass {
                    probs[class(name).index() * cells + i] = p;
                }
            }
        }
    }
    probs
}

#[test]
fn every_region_one_class_wins_is_a_candidate_scored_by_the_queried_class() {
    let probs = probabilities(&[
        // A tomato-looking region with some apple in it, touching a bowl.
        (10..20, 10..20, vec![("Tomato", 0.6), ("Apple", 0.3)]),
        (10..20, 20..30, vec![("Bowl", 0.9), ("Apple", 0.05)]),
        // A clear apple.
        (50..55, 50..55, vec![("Apple", 0.8)]),
    ]);
    // Touching regions of different classes stay apart; background is no proposal.
    let regions = proposals(&probs);
    assert_eq!(regions.len(), 3);
    assert_eq!(
        regions.iter().map(Vec::len).collect::<Vec<_>>(),
        [100, 100, 25]
    );
    let apples = instances_of(&probs, class("Apple"), FRAME_SIZE);
    let scores: Vec<f32> = apples.iter().map(|m| m.score).collect();
    assert_eq!(scores.len(), 3);
    for (got, want) in scores.iter().zip([0.8, 0.3, 0.05]) {
        assert!((got - want).abs() < 1e-6, "{scores:?}");
    }
    let cell = |r: usize, c: usize| (r * FRAME_SIZE / OUTPUT_SIZE, c * FRAME_SIZE / OUTPUT_SIZE);
    let (r, c) = cell(52, 52);
    assert!(apples[0].mask.get(r, c));
    assert_eq!(apples[0].mask.area(), 25 * 16);
    let (r, c) = cell(15, 15);
    let (_, c_bowl) = cell(15, 25);
    assert!(apples[1].mask.get(r, c) && !apples[1].mask.get(r, c_bowl));
    assert!(apples.iter().all(|m| m.class == class("Apple")));
    // The tomato query puts the same region first.
    let tomatoes = instances_of(&probs, class("Tomato"), FRAME_SIZE);
    assert_eq!(tomatoes[0].mask, apples[1].mask);
    assert!((tomatoes[0].score - 0.6).abs() < 1e-6);
}

#[test]
fn a_query_returns_at_most_the_capped_number_of_candidates_best_first() {
    // A checkerboard of look-alikes makes one proposal per cell, far more than the cap; the
    // apple's probability grows along the grid, so the best candidates are the last cells.
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let mut probs = vec![0f32; N_OBJECT_CLASSES * cells];
    let (tomato, bowl, apple) = (class("Tomato"), class("Bowl"), class("Apple"));
    for i in 0..cells {
        let p = 0.4 * i as f32 / cells as f32;
        let (r, c) = (i / OUTPUT_SIZE, i % OUTPUT_SIZE);
        let winner = if (r + c) % 2 == 0 { tomato } else { bowl };
        probs[winner.index() * cells + i] = 0.6;
        probs[apple.index() * cells + i] = p;
        probs[i] = 0.4 - p;
    }
    assert_eq!(proposals(&probs).len(), cells);
    let found = instances_of(&probs, apple, FRAME_SIZE);
    assert_eq!(found.len(), MAX_CANDIDATES);
    assert!(found.windows(2).all(|w| w[0].score > w[1].score));
    let (r, c) = (OUTPUT_SIZE - 1, OUTPUT_SIZE - 1);
    assert!(found[0].mask.get(r * 4 + 1, c * 4 + 1));
    assert_eq!(found[0].mask.area(), 16);
}
