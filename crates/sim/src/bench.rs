//! The simulator's step benchmark, shared by `cargo bench -p hacr-sim` and `cargo xtask bench
//! sim`: random actions in a procedural room, each followed by a rendered ego view.

use hacr_types::{Action, LowAction, Panorama, SeededRng};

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
    pub fn panorama(&self) -> Panorama<Frame> {
        panorama(&self.world, self.size)
    }
}

/// Steps per second and the median panorama time in one room type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomTiming {
    /// The room type.
    pub room: RoomType,
    /// Steps (a random action and a render each) per second.
    pub steps_per_s: f64,
    /// The median of 20 five-view panoramas, milliseconds.
    pub panorama_ms: f64,
    /// Steps timed.
    pub steps: usize,
    /// Seconds they took.
    pub seconds: f64,
}

/// Times `steps` steps of [`SimBench`] (after `warmup` untimed ones) in a room of each type
/// (seed 1), and 20 panoramas after them, at `size` pixels, on the calling thread.
pub fn time_rooms(steps: usize, warmup: usize, size: usize) -> Vec<RoomTiming> {
    RoomType::ALL
        .into_iter()
        .map(|room| {
            let mut bench = SimBench::new(room, 1, size);
            for _ in 0..warmup {
                bench.step();
            }
            let steps = steps.max(1);
            let start = std::time::Instant::now();
            for _ in 0..steps {
                std::hint::black_box(bench.step());
            }
            let seconds = start.elapsed().as_secs_f64();
            let mut views: Vec<f64> = (0..20)
                .map(|_| {
                    let t = std::time::Instant::now();
                    std::hint::black_box(bench.panorama());
                    t.elapsed().as_secs_f64() * 1000.0
                })
                .collect();
            views.sort_by(f64::total_cmp);
            RoomTiming {
                room,
                steps_per_s: steps as f64 / seconds,
                panorama_ms: views[views.len() / 2],
                steps,
                seconds,
            }
        })
        .collect()
}
