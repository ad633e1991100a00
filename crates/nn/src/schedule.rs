//! The epoch schedule of every resumable trainer: [`crate::EpochLoop`]'s orders and rates, and
//! those of the trainers that run their own loop (the visual encoder's).

use hacr_types::SeededRng;

/// Each epoch's learning rate and sample order: the samples are shuffled afresh every epoch
/// from one seeded stream (each shuffle continues the last one's order), and the last of
/// several epochs runs at a tenth of the rate.
#[derive(Debug, Clone)]
pub struct EpochSchedule {
    rng: SeededRng,
    order: Vec<usize>,
    epochs: usize,
    lr: f64,
    next: usize,
}

impl EpochSchedule {
    /// The schedule of `epochs` passes over `samples` samples at rate `lr`, its order drawn
    /// from `SeededRng::derive(seed, stream)`.
    pub fn new(samples: usize, epochs: usize, lr: f64, seed: u64, stream: u64) -> EpochSchedule {
        EpochSchedule {
            rng: SeededRng::derive(seed, stream),
            order: (0..samples).collect(),
            epochs,
            lr,
            next: 0,
        }
    }

    /// The next epoch: its index, learning rate and sample order; `None` after the last.
    /// An epoch a resumed run skips must still be drawn, so later epochs keep their order.
    pub fn next_epoch(&mut self) -> Option<(usize, f64, &[usize])> {
        if self.next >= self.epochs {
            return None;
        }
        let epoch = self.next;
        self.next += 1;
        let lr = if epoch + 1 == self.epochs && self.epochs > 1 {
            self.lr / 10.0
        } else {
            self.lr
        };
        self.rng.shuffle(&mut self.order);
        Some((epoch, lr, &self.order))
    }

    /// The order the last [`EpochSchedule::next_epoch`] drew (before the first, the samples in
    /// their own order).
    pub fn order(&self) -> &[usize] {
        &self.order
    }
}
