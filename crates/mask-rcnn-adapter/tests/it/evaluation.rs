//! Scoring a masker at an interaction: area bands, tallies and their breakdowns, the scoring
//! of one interaction with the choice rule's memory, pictures of misses, and the proposals'
//! one definition of competing for a class.

use std::collections::BTreeMap;

use hacr_mask_rcnn_adapter::evaluation::{
    area_band, area_band_low, area_band_name, class_group, miss_picture, score_interaction, Scored,
    ScoredInteraction, Tallies, Tally, AREA_BANDS,
};
use hacr_mask_rcnn_adapter::regions::{
    competes, query_aims, region_query, RegionQuery, RegionSample, COMPETING_PROBABILITY,
    REGION_FEATURES,
};
use hacr_mask_rcnn_adapter::segmenter::{instance_regions, labelled_with, OUTPUT_SIZE};
use hacr_mask_rcnn_adapter::InstanceChoice;
use hacr_types::{
    false_colour, InstanceFrame, Mask, ObjectClass, Observation, RgbFrame, ScoredMask, FRAME_SIZE,
    NO_INSTANCE, N_OBJECT_CLASSES,
};

fn class(name: &str) -> ObjectClass {
    ObjectClass::from_name(name).unwrap()
}

// Area bands.

fn check_band(pixels: usize, band: usize, name: &str) {
    assert_eq!(area_band(pixels), band, "band of {pixels} px");
    assert_eq!(area_band_name(band), name, "name of band {band}");
}

#[test]
fn areas_fall_in_bands_four_times_wider_each() {
    check_band(0, 0, "0-100 px");
    check_band(99, 0, "0-100 px");
    check_band(100, 1, "100-400 px");
    check_band(399, 1, "100-400 px");
    check_band(400, 2, "400-1600 px");
    check_band(1_599, 2, "400-1600 px");
    check_band(1_600, 3, "1600-6400 px");
    check_band(6_399, 3, "1600-6400 px");
    check_band(6_400, 4, "6400+ px");
    check_band(FRAME_SIZE * FRAME_SIZE, 4, "6400+ px");
}

#[test]
fn a_bands_low_end_is_the_high_end_of_the_one_before() {
    let lows: Vec<usize> = (0..=AREA_BANDS.len()).map(area_band_low).collect();
    assert_eq!(lows, [0, 100, 400, 1_600, 6_400]);
    for band in 0..=AREA_BANDS.len() {
        assert_eq!(area_band(area_band_low(band)), band, "band {band}");
    }
}

// Tallies.

/// A scored interaction of `class` with `area` pixels, hit or missed for `missed_for`.
fn scored(class: &str, area: usize, missed_for: Option<&str>, iou: f64) -> Scored {
    let hit = missed_for.is_none();
    Scored {
        class: ObjectClass::from_name(class).unwrap(),
        hit,
        hit_alone: hit && area > 100,
        class_hit: hit || missed_for == Some("another instance"),
        iou,
        recalled: hit || missed_for == Some("another instance"),
        proposed: missed_for != Some("no candidate"),
        missed_for: missed_for.map(str::to_string),
        area,
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn a_tally_counts_and_its_summary_gives_shares() {
    let mut tally = Tally::default();
    for s in [
        scored("Apple", 50, None, 0.9),
        scored("Apple", 150, None, 0.7),
        scored("Apple", 150, Some("another instance"), 0.0),
        scored("Mug", 20, Some("no candidate"), 0.2),
    ] {
        tally.add(&s);
    }
    assert_eq!(tally.interactions, 4);
    assert_eq!(tally.hits, 2);
    assert_eq!(tally.hits_alone, 1);
    assert_eq!(tally.class_hits, 3);
    assert_eq!(tally.recalled, 3);
    assert_eq!(tally.proposed, 3);
    let summary = tally.summary();
    assert_eq!(summary.interactions, 4);
    assert!(close(summary.hit_rate, 0.5), "{summary:?}");
    assert!(close(summary.top_score_hit_rate, 0.25), "{summary:?}");
    assert!(close(summary.class_hit_rate, 0.75), "{summary:?}");
    assert!(close(summary.mean_iou, 1.8 / 4.0), "{summary:?}");
    assert!(close(summary.candidate_recall, 0.75), "{summary:?}");
    assert!(close(summary.proposal_recall, 0.75), "{summary:?}");
}

#[test]
fn an_empty_tally_has_shares_of_zero() {
    let summary = Tally::default().summary();
    assert_eq!(summary.interactions, 0);
    assert_eq!(summary.hit_rate, 0.0);
    assert_eq!(summary.mean_iou, 0.0);
}

#[test]
fn misses_come_most_frequent_first_then_by_class_and_what() {
    let mut tallies = Tallies::default();
    let misses = [
        ("Mug", "no object", 2),
        ("Apple", "Mug", 1),
        ("Bowl", "no candidate", 3),
        ("Apple", "no object", 2),
        ("Apple", "another instance", 2),
    ];
    for (class, what, n) in misses {
        for _ in 0..n {
            tallies.add(&scored(class, 10, Some(what), 0.0));
        }
    }
    tallies.add(&scored("Apple", 10, None, 1.0));
    assert_eq!(
        tallies.misses_by_count(),
        [
            ("Bowl", "no candidate", 3),
            ("Apple", "another instance", 2),
            ("Apple", "no object", 2),
            ("Mug", "no object", 2),
            ("Apple", "Mug", 1),
        ]
    );
    assert_eq!(tallies.total.interactions, 11);
    assert_eq!(tallies.total.hits, 1);
}

#[test]
fn breakdowns_group_by_class_kind_and_by_area_band_with_its_bounds() {
    let mut tallies = Tallies::default();
    for s in [
        scored("Apple", 50, None, 1.0),
        scored("Apple", 150, Some("Mug"), 0.0),
        scored("Mug", 7_000, None, 1.0),
        scored("Fridge", 7_000, Some("no object"), 0.0),
    ] {
        tallies.add(&s);
    }
    assert_eq!(class_group(class("Apple")), "small objects");
    assert_eq!(class_group(class("Mug")), "movable receptacles");
    assert_eq!(class_group(class("Fridge")), "fixed objects");
    let breakdowns = tallies.breakdowns();
    let groups: Vec<(&str, usize, f64)> = breakdowns
        .per_group
        .iter()
        .map(|(g, s)| (g.as_str(), s.interactions, s.hit_rate))
        .collect();
    assert_eq!(
        groups,
        [
            ("fixed objects", 1, 0.0),
            ("movable receptacles", 1, 1.0),
            ("small objects", 2, 0.5),
        ]
    );
    let sizes: Vec<(usize, Option<usize>, usize)> = breakdowns
        .per_size
        .iter()
        .map(|b| (b.min_pixels, b.max_pixels, b.summary.interactions))
        .collect();
    assert_eq!(
        sizes,
        [(0, Some(100), 1), (100, Some(400), 1), (6_400, None, 2)]
    );
    let misses: Vec<(&str, &str, usize)> = breakdowns
        .misses
        .iter()
        .map(|m| (m.target.as_str(), m.resolved_to.as_str(), m.count))
        .collect();
    assert_eq!(misses, [("Apple", "Mug", 1), ("Fridge", "no object", 1)]);
    // As JSON, a band's figures sit beside its bounds, and the open band has no upper end.
    let json = serde_json::to_value(&breakdowns).unwrap();
    assert_eq!(json["per_size"][2]["min_pixels"], 6_400);
    assert!(json["per_size"][2]["max_pixels"].is_null(), "{json}");
    assert_eq!(json["per_size"][0]["max_pixels"], 100);
    assert_eq!(json["per_size"][2]["hit_rate"], 0.5);
}

// Scoring one interaction.

/// A 12 x 12 view: two apples (instances 1 and 2) at the top corners and a mug (instance 3) at
/// the bottom.
fn observation() -> Observation {
    let size = 12;
    let mut ids = vec![NO_INSTANCE; size * size];
    for r in 0..size {
        for c in 0..size {
            ids[r * size + c] = match (r, c) {
                (0..3, 0..3) => 1,
                (0..4, 8..12) => 2,
                (8..12, 4..8) => 3,
                _ => NO_INSTANCE,
            };
        }
    }
    Observation {
        rgb: RgbFrame {
            size,
            pixels: vec![[90, 90, 90]; size * size],
        },
        failure: None,
        instances: Some(InstanceFrame {
            size,
            ids,
            classes: BTreeMap::from([(1, class("Apple")), (2, class("Apple")), (3, class("Mug"))]),
        }),
    }
}

/// A 12 x 12 mask of the block `rows` x `cols`.
fn block(rows: std::ops::Range<usize>, cols: std::ops::Range<usize>) -> Mask {
    let mut mask = Mask::empty(12);
    for r in rows {
        for c in cols.clone() {
            mask.set(r, c, true);
        }
    }
    mask
}

/// The instance with the most pixels under `mask`, none when it covers no object.
fn most_pixels(observation: &Observation) -> impl Fn(&Mask) -> Option<u32> + '_ {
    move |mask| {
        let truth = observation.instances.as_ref().unwrap();
        let mut count: BTreeMap<u32, usize> = BTreeMap::new();
        for (i, &id) in truth.ids.iter().enumerate() {
            if id != NO_INSTANCE && mask.pixels()[i] != 0 {
                *count.entry(id).or_default() += 1;
            }
        }
        count
            .into_iter()
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
            .map(|(id, _)| id)
    }
}

fn apple(mask: Mask, score: f32) -> ScoredMask {
    ScoredMask {
        class: class("Apple"),
        mask,
        score,
    }
}

/// The two apples' own masks, the first scored higher.
fn both_apples() -> Vec<ScoredMask> {
    vec![
        apple(block(0..3, 0..3), 0.9),
        apple(block(0..4, 8..12), 0.5),
    ]
}

/// Scores an interaction at `target` with a fresh choice rule.
fn score(target: (u32, &str), instances: &[ScoredMask], regions: &[Mask]) -> ScoredInteraction {
    let observation = observation();
    let mut choice = InstanceChoice::new(0.0);
    score_interaction(
        &mut choice,
        &observation,
        (target.0, class(target.1)),
        (instances, regions),
        most_pixels(&observation),
    )
}

fn regions_of(instances: &[ScoredMask]) -> Vec<Mask> {
    instances.iter().map(|i| i.mask.clone()).collect()
}

#[test]
fn choosing_the_target_is_a_hit() {
    let instances = both_apples();
    let s = score((1, "Apple"), &instances, &regions_of(&instances));
    let expected = Scored {
        class: class("Apple"),
        hit: true,
        hit_alone: true,
        class_hit: true,
        iou: 1.0,
        recalled: true,
        proposed: true,
        missed_for: None,
        area: 9,
    };
    assert_eq!(s.scored, expected);
    assert_eq!(s.chosen, Some(block(0..3, 0..3)));
    assert_eq!(s.target_mask, block(0..3, 0..3));
}

#[test]
fn choosing_another_apple_misses_for_another_instance() {
    let instances = both_apples();
    let s = score((2, "Apple"), &instances, &regions_of(&instances)).scored;
    assert!(!s.hit && !s.hit_alone, "{s:?}");
    assert!(s.class_hit, "{s:?}");
    assert_eq!(s.missed_for.as_deref(), Some("another instance"));
    assert_eq!(s.iou, 0.0);
    // The second candidate would have hit.
    assert!(s.recalled && s.proposed, "{s:?}");
    assert_eq!(s.area, 16);
}

#[test]
fn choosing_an_object_of_another_class_names_it() {
    // The masker calls the mug an apple.
    let instances = vec![apple(block(8..12, 4..8), 0.8)];
    let s = score((1, "Apple"), &instances, &regions_of(&instances)).scored;
    assert!(!s.hit && !s.class_hit, "{s:?}");
    assert_eq!(s.missed_for.as_deref(), Some("Mug"));
    assert!(!s.recalled && !s.proposed, "{s:?}");
}

#[test]
fn choosing_a_mask_over_no_object_misses_for_no_object() {
    let instances = vec![apple(block(5..7, 0..3), 0.8)];
    let s = score((1, "Apple"), &instances, &regions_of(&instances)).scored;
    assert_eq!(s.missed_for.as_deref(), Some("no object"));
    assert!(!s.class_hit, "{s:?}");
}

#[test]
fn no_candidate_misses_for_no_candidate_and_a_region_may_still_propose_the_target() {
    let s = score((1, "Apple"), &[], &[block(0..3, 0..3)]);
    assert_eq!(s.chosen, None);
    assert_eq!(s.scored.missed_for.as_deref(), Some("no candidate"));
    assert!(!s.scored.recalled && !s.scored.class_hit, "{:?}", s.scored);
    assert!(s.scored.proposed, "{:?}", s.scored);
    assert_eq!(s.scored.iou, 0.0);
    assert_eq!(s.scored.area, 9);
    let s = score((1, "Apple"), &[], &[]).scored;
    assert!(!s.proposed, "{s:?}");
}

#[test]
fn the_iou_is_the_chosen_masks_with_the_target() {
    // The chosen mask covers the apple's 9 pixels and 3 more of the background.
    let instances = vec![apple(block(0..4, 0..3), 0.8)];
    let s = score((1, "Apple"), &instances, &[]).scored;
    assert!(s.hit, "{s:?}");
    assert!(close(s.iou, 9.0 / 12.0), "{s:?}");
    assert!(!s.proposed, "no region was offered: {s:?}");
}

#[test]
fn a_second_choice_within_the_subgoal_takes_the_instance_nearest_the_previous_mask() {
    let observation = observation();
    let resolve = most_pixels(&observation);
    let mut choice = InstanceChoice::new(0.0);
    let first = score_interaction(
        &mut choice,
        &observation,
        (1, class("Apple")),
        (&both_apples(), &[]),
        &resolve,
    );
    assert!(first.scored.hit, "{:?}", first.scored);
    // Now the other apple scores higher, but the rule remembers where the first choice was.
    let swapped = vec![
        apple(block(0..3, 0..3), 0.2),
        apple(block(0..4, 8..12), 0.9),
    ];
    let second = score_interaction(
        &mut choice,
        &observation,
        (1, class("Apple")),
        (&swapped, &[]),
        &resolve,
    );
    assert!(second.scored.hit, "{:?}", second.scored);
    assert_eq!(second.chosen, Some(block(0..3, 0..3)));
    // The highest-scored candidate alone takes the other apple.
    assert!(!second.scored.hit_alone, "{:?}", second.scored);
    // After a reset, the rule takes the highest score again.
    choice.reset();
    let fresh = score_interaction(
        &mut choice,
        &observation,
        (1, class("Apple")),
        (&swapped, &[]),
        &resolve,
    );
    assert_eq!(fresh.scored.missed_for.as_deref(), Some("another instance"));
}

// Pictures of misses.

#[test]
fn a_miss_picture_edges_the_target_green_the_choice_red_and_shows_the_regions_beside() {
    let size = 8;
    let frame = RgbFrame {
        size,
        pixels: vec![[100, 100, 100]; size * size],
    };
    let square = |r0: usize, c0: usize, side: usize| {
        let mut mask = Mask::empty(size);
        for r in r0..r0 + side {
            for c in c0..c0 + side {
                mask.set(r, c, true);
            }
        }
        mask
    };
    // The target is the 3 x 3 square at (2, 2), the choice the one at (4, 4): they share (4, 4).
    let target = square(2, 2, 3);
    let chosen = square(4, 4, 3);
    let mut top = Mask::empty(size);
    for c in 0..size {
        top.set(0, c, true);
        top.set(1, c, true);
    }
    let left = square(1, 0, 2);
    let picture = miss_picture(&frame, &target, Some(&chosen), &[top, left]);
    assert_eq!((picture.width, picture.height), (2 * size, size));
    assert_eq!(picture.pixels.len(), 2 * size * size);
    let at = |r: usize, c: usize| picture.pixels[r * picture.width + c];
    // The target's edge, also where the choice overlaps it.
    assert_eq!(at(2, 2), [0, 255, 0]);
    assert_eq!(at(4, 4), [0, 255, 0]);
    // The target's inside: half the frame, half green.
    assert_eq!(at(3, 3), [50, 177, 50]);
    // The choice's edge and inside outside the target.
    assert_eq!(at(6, 6), [255, 0, 0]);
    assert_eq!(at(5, 5), [177, 50, 50]);
    // Neither: the frame as it is.
    assert_eq!(at(0, 7), [100, 100, 100]);
    // Beside it, region j in the colour of instance j + 1 (a later region over an earlier
    // one), black where no region is.
    assert_eq!(at(0, size + 5), false_colour(1));
    assert_eq!(at(1, size), false_colour(2));
    assert_eq!(at(2, size + 1), false_colour(2));
    assert_eq!(at(1, size + 4), false_colour(1));
    assert_eq!(at(5, size + 5), [0, 0, 0]);
    assert_eq!(at(7, 2 * size - 1), [0, 0, 0]);
}

#[test]
fn a_miss_picture_without_a_choice_edges_only_the_target() {
    let size = 6;
    let frame = RgbFrame {
        size,
        pixels: vec![[10, 20, 30]; size * size],
    };
    let mut target = Mask::empty(size);
    target.set(0, 0, true);
    let picture = miss_picture(&frame, &target, None, &[]);
    assert_eq!(picture.pixels[0], [0, 255, 0]);
    assert_eq!(picture.pixels[1], [10, 20, 30]);
    assert_eq!(picture.pixels[2 * size * size - 1], [0, 0, 0]);
}

// The true instances as proposals.

/// A 300 x 300 instance frame: instance 3 over the top-left 8 x 8 pixels (four cells),
/// instance 5 on the single pixel (20, 20), the centre of no cell, and instance 7 over the
/// bottom-right 4 x 4 block (one cell).
fn instance_frame() -> InstanceFrame {
    let mut ids = vec![NO_INSTANCE; FRAME_SIZE * FRAME_SIZE];
    for r in 0..8 {
        for c in 0..8 {
            ids[r * FRAME_SIZE + c] = 3;
        }
    }
    ids[20 * FRAME_SIZE + 20] = 5;
    for r in FRAME_SIZE - 4..FRAME_SIZE {
        for c in FRAME_SIZE - 4..FRAME_SIZE {
            ids[r * FRAME_SIZE + c] = 7;
        }
    }
    InstanceFrame {
        size: FRAME_SIZE,
        ids,
        classes: BTreeMap::from([(3, class("Apple")), (5, class("Mug")), (7, class("Bowl"))]),
    }
}

#[test]
fn instance_regions_take_each_instance_at_its_cells_centres() {
    let truth = instance_frame();
    let last = OUTPUT_SIZE * OUTPUT_SIZE - 1;
    assert_eq!(
        instance_regions(&truth, |_| true),
        vec![vec![0, 1, OUTPUT_SIZE, OUTPUT_SIZE + 1], vec![last]]
    );
    assert_eq!(instance_regions(&truth, |id| id == 7), vec![vec![last]]);
    assert!(instance_regions(&truth, |id| id == 5).is_empty());
}

// Competing for a class: one definition for training and inference.

#[test]
fn a_proposal_competes_by_its_probability_or_its_label() {
    assert!(competes(COMPETING_PROBABILITY, false));
    assert!(competes(0.5, false));
    assert!(!competes(0.009, false));
    assert!(!competes(0.0, false));
    assert!(competes(0.0, true));
}

/// A hand-made proposal: the segmenter's mean probability of the queried class, and the class
/// (index) the region classifier's row favours.
struct Proposal {
    probability: f32,
    favoured: usize,
}

/// Features (the first `N_OBJECT_CLASSES` entries the segmenter's mean probabilities) and the
/// region classifier's rows of `proposals`, for queried class index `k`.
fn features_and_rows(proposals: &[Proposal], k: usize) -> (Vec<f32>, Vec<f32>) {
    let mut features = vec![0f32; proposals.len() * REGION_FEATURES];
    let mut rows = vec![0.001f32; proposals.len() * N_OBJECT_CLASSES];
    for (j, p) in proposals.iter().enumerate() {
        features[j * REGION_FEATURES + k] = p.probability;
        rows[j * N_OBJECT_CLASSES + p.favoured] = 0.9;
    }
    (features, rows)
}

/// Checks `query_aims` against `competes`, and that `region_query` lets exactly the same
/// proposals compete (plus the one that selects the target) when their labels are the head's
/// favourites. Proposal `target` (one cell at the origin) covers the target.
fn check_one_definition(proposals: &[Proposal], target: usize, expected_aims: &[f32]) {
    let apple = class("Apple");
    let k = apple.index();
    let (features, rows) = features_and_rows(proposals, k);
    let aim: Vec<f32> = (0..proposals.len()).map(|j| 0.1 * (j + 1) as f32).collect();
    let aims = query_aims(&features, &rows, &aim, apple, 0.5);
    assert_eq!(aims.len(), expected_aims.len());
    for (j, (got, want)) in aims.iter().zip(expected_aims).enumerate() {
        assert!(
            (got - want).abs() < 1e-6,
            "aim {j}: {aims:?} against {expected_aims:?}"
        );
    }
    let competing: Vec<usize> = (0..proposals.len())
        .filter(|&j| {
            let row = &rows[j * N_OBJECT_CLASSES..(j + 1) * N_OBJECT_CLASSES];
            competes(features[j * REGION_FEATURES + k], labelled_with(row, k))
        })
        .collect();
    if !competing.is_empty() {
        for (j, &a) in aims.iter().enumerate() {
            assert_eq!(a == 0.0, !competing.contains(&j), "proposal {j}: {aims:?}");
        }
    }
    // The same proposals in training: the target's cell at the origin, the others further on
    // the first row, each labelled with the head's favourite.
    let mut ids = vec![NO_INSTANCE; FRAME_SIZE * FRAME_SIZE];
    for r in 0..4 {
        for c in 0..4 {
            ids[r * FRAME_SIZE + c] = 1;
        }
    }
    let truth = InstanceFrame {
        size: FRAME_SIZE,
        ids,
        classes: BTreeMap::from([(1, apple)]),
    };
    let regions: Vec<Vec<usize>> = (0..proposals.len())
        .map(|j| {
            if j == target {
                vec![0]
            } else {
                vec![10 + 2 * j]
            }
        })
        .collect();
    let samples: Vec<RegionSample> = proposals
        .iter()
        .enumerate()
        .map(|(j, p)| RegionSample {
            features: features[j * REGION_FEATURES..(j + 1) * REGION_FEATURES].to_vec(),
            label: p.favoured as u32,
            cells: 1,
        })
        .collect();
    let first = 40;
    let query = region_query(&truth, (1, apple), &regions, &samples, first, |m| {
        m.get(0, 0)
    })
    .expect("the target's proposal selects it");
    let mut expected: Vec<usize> = competing.clone();
    if !expected.contains(&target) {
        expected.push(target);
        expected.sort_unstable();
    }
    assert_eq!(
        query,
        RegionQuery {
            proposals: expected.iter().map(|j| j + first).collect(),
            class: k as u32,
            target: expected.iter().position(|&j| j == target).unwrap(),
        }
    );
}

#[test]
fn training_and_inference_let_the_same_proposals_compete() {
    let (apple, bowl) = (class("Apple").index(), class("Bowl").index());
    check_one_definition(
        &[
            // Competes by its probability.
            Proposal {
                probability: 0.5,
                favoured: bowl,
            },
            // Competes by its label.
            Proposal {
                probability: 0.001,
                favoured: apple,
            },
            // Does not compete.
            Proposal {
                probability: 0.009,
                favoured: bowl,
            },
            // Competes at exactly the threshold.
            Proposal {
                probability: COMPETING_PROBABILITY,
                favoured: 0,
            },
        ],
        1,
        &[0.1f32.sqrt(), 0.2f32.sqrt(), 0.0, 0.4f32.sqrt()],
    );
}

#[test]
fn the_proposal_that_selects_the_target_joins_the_query_though_it_does_not_compete() {
    let (apple, bowl) = (class("Apple").index(), class("Bowl").index());
    check_one_definition(
        &[
            Proposal {
                probability: 0.2,
                favoured: apple,
            },
            Proposal {
                probability: 0.0,
                favoured: bowl,
            },
            Proposal {
                probability: 0.005,
                favoured: 0,
            },
        ],
        2,
        &[0.1f32.sqrt(), 0.0, 0.0],
    );
}

#[test]
fn when_no_proposal_competes_none_is_left_out() {
    let bowl = class("Bowl").index();
    let none = |favoured| Proposal {
        probability: 0.0,
        favoured,
    };
    check_one_definition(
        &[none(bowl), none(0), none(bowl)],
        0,
        &[0.1f32.sqrt(), 0.2f32.sqrt(), 0.3f32.sqrt()],
    );
}

#[test]
fn no_query_when_no_proposal_selects_the_target() {
    let apple = class("Apple");
    let truth = instance_frame();
    let regions = vec![vec![0, 1], vec![500]];
    let samples: Vec<RegionSample> = (0..2)
        .map(|_| RegionSample {
            features: vec![0.5; REGION_FEATURES],
            label: apple.index() as u32,
            cells: 2,
        })
        .collect();
    assert_eq!(
        region_query(&truth, (3, apple), &regions, &samples, 0, |_| false),
        None
    );
    // A proposal that selects but does not overlap the target is no choice either.
    assert_eq!(
        region_query(&truth, (3, apple), &[vec![500]], &samples[..1], 0, |_| true),
        None
    );
}
