//! The per-trajectory channel shuffle.

use hacr_types::RgbFrame;
use hacr_vision::ChannelShuffle;

#[test]
fn a_trajectory_keeps_one_order_and_copies_are_shuffled() {
    let a = ChannelShuffle::for_trajectory(7, "pick_heat/trial_1", 1);
    assert_eq!(a, ChannelShuffle::for_trajectory(7, "pick_heat/trial_1", 1));
    assert!(ChannelShuffle::for_trajectory(7, "pick_heat/trial_1", 0).is_identity());
    let mut orders = std::collections::BTreeSet::new();
    for k in 0..60 {
        let s = ChannelShuffle::for_trajectory(7, &format!("trial_{k}"), 1);
        assert!(!s.is_identity(), "copy 1 of trial_{k} is not shuffled");
        orders.insert(s.order);
    }
    // All five non-identity orders turn up over 60 trajectories.
    assert_eq!(orders.len(), 5);
    // The seed changes the draw for some trajectory.
    assert!((0..20).any(|k| {
        let key = format!("trial_{k}");
        ChannelShuffle::for_trajectory(7, &key, 1) != ChannelShuffle::for_trajectory(8, &key, 1)
    }));
}

#[test]
fn shuffling_reorders_every_pixel_the_same_way() {
    let s = ChannelShuffle { order: [2, 0, 1] };
    let frame = RgbFrame {
        size: 2,
        pixels: vec![[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]],
    };
    let out = s.frame(&frame);
    assert_eq!(
        out.pixels,
        vec![[3, 1, 2], [6, 4, 5], [9, 7, 8], [12, 10, 11]]
    );
}
