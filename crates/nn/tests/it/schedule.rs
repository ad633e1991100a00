//! The epoch schedule: seeded orders that are permutations, and the last epoch's lower rate.

use hacr_nn::EpochSchedule;
use hacr_types::SeededRng;

fn drain(mut s: EpochSchedule) -> Vec<(usize, f64, Vec<usize>)> {
    let mut out = Vec::new();
    while let Some((epoch, lr, order)) = s.next_epoch() {
        out.push((epoch, lr, order.to_vec()));
    }
    out
}

#[test]
fn each_epoch_is_a_seeded_permutation_and_the_last_runs_at_a_tenth() {
    let epochs = drain(EpochSchedule::new(50, 3, 0.5, 7, 17));
    assert_eq!(epochs.len(), 3);
    for (i, (epoch, lr, order)) in epochs.iter().enumerate() {
        assert_eq!(*epoch, i);
        assert_eq!(*lr, if i == 2 { 0.05 } else { 0.5 });
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
    }
    assert_ne!(epochs[0].2, epochs[1].2);
    // Each shuffle continues the previous order, from the stream derived from seed and stream.
    let mut rng = SeededRng::derive(7, 17);
    let mut order: Vec<usize> = (0..50).collect();
    for (_, _, drawn) in &epochs {
        rng.shuffle(&mut order);
        assert_eq!(&order, drawn);
    }
    // The same settings replay; another seed or stream does not; one epoch keeps its rate.
    assert_eq!(drain(EpochSchedule::new(50, 3, 0.5, 7, 17)), epochs);
    assert_ne!(
        drain(EpochSchedule::new(50, 3, 0.5, 8, 17))[0].2,
        epochs[0].2
    );
    assert_ne!(
        drain(EpochSchedule::new(50, 3, 0.5, 7, 23))[0].2,
        epochs[0].2
    );
    assert_eq!(drain(EpochSchedule::new(5, 1, 0.5, 7, 17))[0].1, 0.5);
    assert!(drain(EpochSchedule::new(5, 0, 0.5, 7, 17)).is_empty());
}
