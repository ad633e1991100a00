//! The simulator's step benchmark, shared by `cargo bench -p hacr-sim` and `cargo xtask bench
//! sim`: random actions in a procedural room, each followed by a rendered ego view.

use hacr_types::{Action, LowAction, SeededRng};

use crate::procedural::{generate_room, RoomType};
use crate::render::{panorama, render, Frame};
use crate::world::World;

/// A procedural room driven by seeded random actions.
#[derive(Debug)]
pub struct SimBench {
    start: World,
    world: World,
    rng: SeededRng,
    size: usize,
    steps: usize,
}

impl SimBench {
    /// A room of `room` type from `seed`, rendering `size` x `size` frames.
    pub fn new(room: RoomType, seed: u64, size: usize) -> SimBench {
        let world = generate_room(room, seed).world;
        SimBench {
            start: world.clone(),
            world,
            rng: SeededRng::new(seed),
            size,
            steps: 0,
        }
    }

    /// One step: a random action (mostly navigation, as in ALFRED's expert data, otherwise an
    /// interaction with a random object), then the ego view rendered. The room restarts every
    /// 500 steps so the scene does not drift.
    pub fn step(&mut self) -> Frame {
        if self.steps.is_multiple_of(500) {
            self.world = self.start.clone();
        }
        self.steps += 1;
        let action = if self.rng.below(10) < 8 {
            let nav = LowAction::NAVIGATION;
            Action::plain(nav[self.rng.below(nav.len())])
        } else {
            // The seven interactions follow the navigation actions in `LowAction::ALL`.
            let interactions = &LowAction::ALL[5..12];
            let kind = interactions[self.rng.below(interactions.len())];
            let i = self.rng.below(self.world.objects.len());
            Action::on_object(kind, self.world.objects[i].id.clone())
        };
        // Failures are normal outcomes here; only the cost of deciding them is measured.
        let _ = self.world.step(&action);
        render(
            &self.world,
            self.world.agent.pose,
            self.size,
            &self.world.palette(),
        )
    }

    /// The five panoramic views of the current pose.
    pub fn panorama(&self) -> [Frame; 5] {
        panorama(&self.world, self.size)
    }
}
