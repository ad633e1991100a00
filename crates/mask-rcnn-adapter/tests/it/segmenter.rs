//! The segmenter's decoding: region proposals from per-cell probabilities, scored per class.

use std::collections::BTreeMap;
use std::ops::Range;

use hacr_mask_rcnn_adapter::segmenter::{
    boundary_loss, cell_boundaries, instances_of, proposals, ranked_candidates, region_mask,
    MAX_CANDIDATES, OUTPUT_SIZE,
};
use hacr_types::{InstanceFrame, ObjectClass, FRAME_SIZE, N_OBJECT_CLASSES};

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
fn a_query_keeps_the_proposals_its_class_wins_and_the_best_scored_one() {
    let probs = probabilities(&[
        // A tomato-looking region with some apple in it, touching a bowl.
        (10..20, 10..20, vec![("Tomato", 0.5), ("Apple", 0.45)]),
        (10..20, 20..30, vec![("Bowl", 0.9), ("Apple", 0.05)]),
        // A clear apple and a doubtful one.
        (50..55, 50..55, vec![("Apple", 0.4), ("Tomato", 0.3)]),
        (60..62, 60..62, vec![("Apple", 0.36), ("Bowl", 0.3)]),
    ]);
    // Touching regions of different classes stay apart; background is no proposal.
    let regions = proposals(&probs, None);
    assert_eq!(
        regions.iter().map(Vec::len).collect::<Vec<_>>(),
        [100, 100, 25, 4]
    );
    // The tomato region scores the apple highest, so it stays; the bowl does not.
    let apples = instances_of(&probs, class("Apple"), FRAME_SIZE);
    let scores: Vec<f32> = apples.iter().map(|m| m.score).collect();
    assert_eq!(scores.len(), 3, "{scores:?}");
    for (got, want) in scores.iter().zip([0.45, 0.4, 0.36]) {
        assert!((got - want).abs() < 1e-6, "{scores:?}");
    }
    let cell = |r: usize, c: usize| (r * FRAME_SIZE / OUTPUT_SIZE, c * FRAME_SIZE / OUTPUT_SIZE);
    let (r, c) = cell(15, 15);
    let (_, c_bowl) = cell(15, 25);
    assert!(apples[0].mask.get(r, c) && !apples[0].mask.get(r, c_bowl));
    assert_eq!(apples[0].mask.area(), 100 * 16);
    let (r, c) = cell(52, 52);
    assert!(apples[1].mask.get(r, c));
    assert!(apples.iter().all(|m| m.class == class("Apple")));
    // The tomato query keeps the one region tomato wins; the apple it lost to is not its.
    let tomatoes = instances_of(&probs, class("Tomato"), FRAME_SIZE);
    assert_eq!(tomatoes.len(), 1);
    assert_eq!(tomatoes[0].mask, apples[0].mask);
    // A class no proposal wins keeps only its best-scored proposal (the first of equals).
    let potatoes = instances_of(&probs, class("Potato"), FRAME_SIZE);
    assert_eq!(potatoes.len(), 1);
    assert_eq!(potatoes[0].score, 0.0);
}

#[test]
fn a_query_returns_at_most_the_capped_number_of_candidates_best_first() {
    // A checkerboard of apples and tomatoes makes one proposal per cell, far more than the cap;
    // the apples' probability grows along the grid, so the best candidates are the last cells.
    let cells = OUTPUT_SIZE * OUTPUT_SIZE;
    let mut probs = vec![0f32; N_OBJECT_CLASSES * cells];
    let (tomato, apple) = (class("Tomato"), class("Apple"));
    for i in 0..cells {
        let (r, c) = (i / OUTPUT_SIZE, i % OUTPUT_SIZE);
        if (r + c) % 2 == 0 {
            let p = 0.5 + 0.4 * i as f32 / cells as f32;
            probs[apple.index() * cells + i] = p;
            probs[i] = 1.0 - p;
        } else {
            probs[tomato.index() * cells + i] = 0.6;
            probs[i] = 0.4;
        }
    }
    assert_eq!(proposals(&probs, None).len(), cells);
    let found = instances_of(&probs, apple, FRAME_SIZE);
    assert_eq!(found.len(), MAX_CANDIDATES);
    assert!(found.windows(2).all(|w| w[0].score > w[1].score));
    let (r, c) = (OUTPUT_SIZE - 1, OUTPUT_SIZE - 1);
    assert!(found[0].mask.get(r * 4 + 1, c * 4 + 1));
    assert_eq!(found[0].mask.area(), 16);
}

#[test]
fn an_aim_reorders_the_candidates_of_a_class_but_labels_stay_the_classes() {
    let (apple, bowl) = (class("Apple"), class("Bowl"));
    let regions: Vec<Vec<usize>> = vec![vec![0], vec![10], vec![20]];
    let mut class_probs = vec![0f32; 3 * N_OBJECT_CLASSES];
    // Two apples, the first surer, and a bowl with a little apple in it.
    class_probs[apple.index()] = 0.9;
    class_probs[N_OBJECT_CLASSES + apple.index()] = 0.8;
    class_probs[2 * N_OBJECT_CLASSES + bowl.index()] = 0.7;
    class_probs[2 * N_OBJECT_CLASSES + apple.index()] = 0.3;
    let aim = [0.2, 0.9, 1.0];
    let found = ranked_candidates(&regions, &class_probs, Some(&aim), 0.0, apple, FRAME_SIZE);
    // The aimed-at apple comes first, scored by the product; the bowl, aimed at or not, is no
    // apple candidate (only the best-scored proposal joins whatever its label, and that is an
    // apple).
    let scores: Vec<f32> = found.iter().map(|m| m.score).collect();
    assert_eq!(scores.len(), 2, "{scores:?}");
    assert!(
        (scores[0] - 0.72).abs() < 1e-6 && (scores[1] - 0.18).abs() < 1e-6,
        "{scores:?}"
    );
    assert_eq!(found[0].mask, region_mask(&regions[1], FRAME_SIZE));
    // Without an aim the class probability alone orders them.
    let plain = ranked_candidates(&regions, &class_probs, None, 0.0, apple, FRAME_SIZE);
    assert_eq!(plain[0].mask, region_mask(&regions[0], FRAME_SIZE));
    assert_eq!(plain.len(), 2);
    // A threshold drops the weak apple but never the best one.
    let strong = ranked_candidates(&regions, &class_probs, Some(&aim), 0.5, apple, FRAME_SIZE);
    assert_eq!(strong.len(), 1);
    assert_eq!(strong[0].mask, region_mask(&regions[1], FRAME_SIZE));
    let none = ranked_candidates(&regions, &class_probs, Some(&aim), 0.99, apple, FRAME_SIZE);
    assert_eq!(none.len(), 1);
    assert!((none[0].score - 0.72).abs() < 1e-6);
}

#[test]
fn boundary_targets_mark_both_sides_of_a_border_between_instances_of_one_class() {
    // Two apples side by side (ids 1 and 2) and a tomato (id 3) against the second; 4x4 pixels a
    // cell.
    let (apple, tomato) = (class("Apple"), class("Tomato"));
    let mut instance = vec![0u32; FRAME_SIZE * FRAME_SIZE];
    for r in 40..80 {
        for c in 40..160 {
            instance[r * FRAME_SIZE + c] = if c < 80 {
                1
            } else if c < 120 {
                2
            } else {
                3
            };
        }
    }
    let truth = InstanceFrame {
        size: FRAME_SIZE,
        ids: instance,
        classes: BTreeMap::from([(1, apple), (2, apple), (3, tomato)]),
    };
    let marked = cell_boundaries(&truth);
    let marked_columns: Vec<usize> = (0..OUTPUT_SIZE)
        .filter(|&c| marked[12 * OUTPUT_SIZE + c])
        .collect();
    // Cells 10..20 are the first apple, 20..30 the second: only the cells either side of their
    // border are marked, not the apple's border with the tomato nor with background.
    assert_eq!(marked_columns, [19, 20]);
    assert_eq!(marked.iter().filter(|&&m| m).count(), 2 * 10);
}

#[test]
fn boundaries_split_a_region_of_one_class_and_every_cell_stays_in_some_proposal() {
    // Two apples in one block of apple cells, and a strip of apple cells on its own.
    let probs = probabilities(&[
        (10..20, 10..30, vec![("Apple", 0.9)]),
        (40..42, 40..50, vec![("Apple", 0.9)]),
    ]);
    assert_eq!(proposals(&probs, None).len(), 2);
    // The boundary between the apples at columns 19 and 20; the strip all boundary.
    let mut boundary = vec![0f32; OUTPUT_SIZE * OUTPUT_SIZE];
    for r in 10..20 {
        boundary[r * OUTPUT_SIZE + 19] = 0.9;
        boundary[r * OUTPUT_SIZE + 20] = 0.8;
    }
    for r in 40..42 {
        for c in 40..50 {
            boundary[r * OUTPUT_SIZE + c] = 0.7;
        }
    }
    let mut regions = proposals(&probs, Some(&boundary));
    for r in &mut regions {
        r.sort_unstable();
    }
    assert_eq!(
        regions.len(),
        3,
        "{:?}",
        regions.iter().map(Vec::len).collect::<Vec<_>>()
    );
    // The cut cells join the apple each touches; the strip is a proposal of its own.
    let cells = |rows: Range<usize>, cols: Range<usize>| -> Vec<usize> {
        rows.flat_map(|r| cols.clone().map(move |c| r * OUTPUT_SIZE + c))
            .collect()
    };
    assert_eq!(regions[0], cells(10..20, 10..20));
    assert_eq!(regions[1], cells(10..20, 20..30));
    assert_eq!(regions[2], cells(40..42, 40..50));
    // A boundary at or under one half cuts nothing.
    let weak: Vec<f32> = boundary.iter().map(|&b| b.min(0.5)).collect();
    assert_eq!(proposals(&probs, Some(&weak)), proposals(&probs, None));
}

#[test]
fn the_boundary_loss_weighs_boundary_cells_more_and_leaves_out_background() {
    let logits = candle_core::Tensor::new(&[0f32, 2.0, 9.0], &candle_core::Device::Cpu).unwrap();
    // A boundary cell at logit 0, an inner object cell at 2, a background cell at 9 (ignored).
    let loss = boundary_loss(&logits, &[true, false, true], &[4, 4, 0])
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    let inner = 2.0 + (1.0 + (-2f32).exp()).ln();
    let want = (5.0 * 2f32.ln() + inner) / 6.0;
    assert!((loss - want).abs() < 1e-5, "{loss} against {want}");
}
