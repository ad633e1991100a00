//! Masks: ALFRED's run encoding both ways, and centroids.

use hacr_types::{Mask, TypesError};

#[test]
fn runs_round_trip_and_wrap_across_rows() {
    let mut mask = Mask::empty(4);
    // A run that wraps from the end of row 0 into row 1, and a lone pixel in the last corner.
    for (r, c) in [(0, 2), (0, 3), (1, 0), (3, 3)] {
        mask.set(r, c, true);
    }
    let runs = mask.to_runs();
    assert_eq!(runs, vec![[2, 3], [15, 1]]);
    assert_eq!(Mask::from_runs(4, &runs).unwrap(), mask);
    assert_eq!(Mask::empty(4).to_runs(), Vec::<[usize; 2]>::new());
    assert_eq!(
        Mask::from_runs(4, &[[15, 2]]).unwrap_err(),
        TypesError::MaskOutOfFrame {
            start: 15,
            length: 2,
            size: 4
        }
    );
}

#[test]
fn the_centroid_is_the_mean_pixel() {
    let mut mask = Mask::empty(10);
    assert_eq!(mask.centroid(), None);
    for (r, c) in [(2, 2), (2, 4), (4, 2), (4, 4)] {
        mask.set(r, c, true);
    }
    assert_eq!(mask.centroid(), Some((3.0, 3.0)));
}
