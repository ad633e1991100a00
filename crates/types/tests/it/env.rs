//! The environment vocabulary: views and panoramas, the episode budget, instance frames, mask
//! overlap and false colours.

use std::collections::BTreeMap;

use hacr_types::{
    false_colour, Budget, EpisodeBudget, EpisodeStatus, InstanceFrame, Mask, ObjectClass, Panorama,
    Pose, View, NO_INSTANCE,
};
use EpisodeStatus::{OutOfSteps, Running, Stopped, TooManyFailures};

/// One event of an episode as the budget sees it.
#[derive(Debug, Clone, Copy)]
enum Event {
    Ok,
    Failed,
    Stop,
}

/// Feeds `events` to a fresh budget and checks the status after each, then the final counts.
fn check_budget(
    budget: Budget,
    events: &[Event],
    statuses: &[EpisodeStatus],
    steps: usize,
    failures: usize,
) {
    let mut episode = EpisodeBudget::new(budget);
    assert_eq!(episode.status(), EpisodeStatus::Running);
    let seen: Vec<EpisodeStatus> = events
        .iter()
        .map(|event| match event {
            Event::Ok => episode.record(false),
            Event::Failed => episode.record(true),
            Event::Stop => episode.stop(),
        })
        .collect();
    assert_eq!(seen, statuses, "statuses after {events:?}");
    assert_eq!(episode.status(), *statuses.last().unwrap());
    assert_eq!(episode.steps(), steps, "steps after {events:?}");
    assert_eq!(episode.failures(), failures, "failures after {events:?}");
}

const SMALL: Budget = Budget {
    max_steps: 3,
    max_failures: 2,
};

#[test]
fn views_come_in_one_order_with_their_names() {
    assert_eq!(
        View::ALL,
        [View::Ego, View::Left, View::Right, View::Up, View::Down]
    );
    let names: Vec<&str> = View::ALL.iter().map(|v| v.name()).collect();
    assert_eq!(names, ["ego", "left", "right", "up", "down"]);
    for (i, view) in View::ALL.iter().enumerate() {
        assert_eq!(view.index(), i, "{view:?}");
    }
}

#[test]
fn view_poses_turn_a_quarter_or_tilt_fifteen_degrees() {
    let pose = Pose {
        gx: 3,
        gz: -2,
        rotation: 0,
        horizon: 30,
    };
    let at = |rotation, horizon| Pose {
        rotation,
        horizon,
        ..pose
    };
    assert_eq!(View::Ego.pose(pose), pose);
    assert_eq!(View::Left.pose(pose), at(270, 30));
    assert_eq!(View::Right.pose(pose), at(90, 30));
    assert_eq!(View::Up.pose(pose), at(0, 15));
    assert_eq!(View::Down.pose(pose), at(0, 45));
    // A right turn from 270 degrees wraps to 0.
    assert_eq!(View::Right.pose(at(270, 0)), at(0, 0));
}

#[test]
fn panoramas_follow_the_order_of_views() {
    let panorama = Panorama::from_fn(|view| view.name().to_string());
    for view in View::ALL {
        assert_eq!(panorama.get(view), view.name());
        assert_eq!(panorama.as_array()[view.index()], view.name());
    }
    assert_eq!(panorama.ego, "ego");
    assert_eq!(panorama.down, "down");
    let lengths = panorama.clone().map(|name| name.len());
    assert_eq!(lengths.into_array(), [3, 4, 5, 2, 4]);
    assert_eq!(
        panorama.into_array(),
        ["ego", "left", "right", "up", "down"].map(String::from)
    );
}

#[test]
fn from_fn_calls_in_the_order_of_views() {
    let mut calls = Vec::new();
    let panorama = Panorama::from_fn(|view| {
        calls.push(view);
        calls.len()
    });
    assert_eq!(calls, View::ALL);
    assert_eq!(panorama.into_array(), [1, 2, 3, 4, 5]);
}

#[test]
fn stop_ends_the_episode_without_counting() {
    check_budget(SMALL, &[Event::Stop], &[Stopped], 0, 0);
    check_budget(
        SMALL,
        &[Event::Failed, Event::Stop],
        &[Running, Stopped],
        1,
        1,
    );
}

#[test]
fn the_last_allowed_step_ends_the_episode() {
    check_budget(
        SMALL,
        &[Event::Ok, Event::Ok, Event::Ok],
        &[Running, Running, OutOfSteps],
        3,
        0,
    );
    check_budget(
        SMALL,
        &[Event::Ok, Event::Failed, Event::Ok],
        &[Running, Running, OutOfSteps],
        3,
        1,
    );
}

#[test]
fn the_max_failures_th_failure_ends_the_episode() {
    check_budget(
        SMALL,
        &[Event::Failed, Event::Failed],
        &[Running, TooManyFailures],
        2,
        2,
    );
    check_budget(
        SMALL,
        &[Event::Failed, Event::Ok, Event::Failed],
        &[Running, Running, TooManyFailures],
        3,
        2,
    );
}

#[test]
fn a_single_failure_budget_ends_at_the_first_failure() {
    let budget = Budget {
        max_steps: 10,
        max_failures: 1,
    };
    check_budget(
        budget,
        &[Event::Ok, Event::Failed],
        &[Running, TooManyFailures],
        2,
        1,
    );
}

#[test]
fn alfreds_budget_is_a_thousand_steps_and_ten_failures() {
    assert_eq!(
        Budget::default(),
        Budget {
            max_steps: 1000,
            max_failures: 10
        }
    );
    assert!(!Running.is_over());
    for status in [Stopped, OutOfSteps, TooManyFailures] {
        assert!(status.is_over(), "{status:?}");
    }
}

/// A 3x3 frame: instance 4 (an Apple) on the top row, instance 9 (a Mug) at the centre.
fn small_frame() -> InstanceFrame {
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mug = ObjectClass::from_name("Mug").unwrap();
    InstanceFrame {
        size: 3,
        ids: vec![4, 4, 4, 0, 9, 0, 0, 0, 0],
        classes: BTreeMap::from([(4, apple), (9, mug)]),
    }
}

#[test]
fn instance_frames_give_classes_per_instance_and_per_pixel() {
    let frame = small_frame();
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mug = ObjectClass::from_name("Mug").unwrap();
    assert_eq!(frame.class_of(4), Some(apple));
    assert_eq!(frame.class_of(9), Some(mug));
    assert_eq!(frame.class_of(NO_INSTANCE), None);
    assert_eq!(frame.class_of(5), None);
    let a = apple.index() as u32;
    let m = mug.index() as u32;
    assert_eq!(frame.pixel_classes(), vec![a, a, a, 0, m, 0, 0, 0, 0]);
}

#[test]
fn the_mask_of_an_instance_covers_its_pixels() {
    let frame = small_frame();
    let (apple, area) = frame.mask_of(4);
    assert_eq!(area, 3);
    assert_eq!(apple.area(), 3);
    assert_eq!(apple.to_runs(), vec![[0, 3]]);
    let (mug, area) = frame.mask_of(9);
    assert_eq!(area, 1);
    assert!(mug.get(1, 1));
    let (absent, area) = frame.mask_of(77);
    assert_eq!(area, 0);
    assert_eq!(absent, Mask::empty(3));
}

/// A mask of side 10 covering the given pixel runs.
fn mask(runs: &[[usize; 2]]) -> Mask {
    Mask::from_runs(10, runs).unwrap()
}

fn check_iou(a: &Mask, b: &Mask, expected: f64) {
    assert!(
        (a.iou(b) - expected).abs() < 1e-12,
        "iou {} against {expected}",
        a.iou(b)
    );
    assert!((b.iou(a) - expected).abs() < 1e-12, "iou is symmetric");
}

#[test]
fn iou_of_identical_masks_is_one() {
    check_iou(&mask(&[[3, 7]]), &mask(&[[3, 7]]), 1.0);
}

#[test]
fn iou_of_disjoint_masks_is_zero() {
    check_iou(&mask(&[[0, 5]]), &mask(&[[10, 5]]), 0.0);
}

#[test]
fn iou_of_two_empty_masks_is_zero() {
    check_iou(&Mask::empty(10), &Mask::empty(10), 0.0);
}

#[test]
fn iou_of_a_partial_overlap_is_intersection_over_union() {
    // Pixels 0..6 and 4..10 share 2 of 10 pixels.
    check_iou(&mask(&[[0, 6]]), &mask(&[[4, 6]]), 0.2);
    // A mask inside another: 3 of 12 pixels.
    check_iou(&mask(&[[20, 12]]), &mask(&[[25, 3]]), 0.25);
}

#[test]
fn false_colours_are_black_only_for_no_instance() {
    assert_eq!(false_colour(NO_INSTANCE), [0, 0, 0]);
    let colours: Vec<[u8; 3]> = (1..=8).map(false_colour).collect();
    for (i, colour) in colours.iter().enumerate() {
        assert_ne!(*colour, [0, 0, 0], "instance {}", i + 1);
        for other in &colours[i + 1..] {
            assert_ne!(colour, other, "instance {} shares a colour", i + 1);
        }
    }
}
