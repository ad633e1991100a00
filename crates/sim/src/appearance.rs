//! How much a pixel's colour alone gives away its class: a per-pixel colour -> class lookup
//! fitted on frames of some rooms and scored on the object pixels of frames of other rooms.
//!
//! Colours are quantised to 4 bits per channel (4,096 bins); each bin predicts the class most
//! often seen in it during fitting, and bins never seen predict the most frequent class overall.
//! Floor, wall and obstacle pixels (no instance) are left out of both fitting and scoring. If
//! appearance is doing its job (shared hues, per-instance colour shifts, patterns, per-room
//! light), the lookup is right on well under half of the object pixels.

use std::collections::HashMap;

use hacr_types::{Pose, SeededRng};

use crate::procedural::{generate_room, RoomType};
use crate::render::render;
use crate::world::{Cell, ObjectHandle, World, HORIZON_RANGE};

/// The result of a colour-lookup test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LookupScore {
    /// Object pixels the lookup classified correctly in the test frames.
    pub accuracy: f64,
    /// Object pixels scored.
    pub pixels: usize,
    /// Frames rendered for fitting and for testing.
    pub frames: usize,
}

impl LookupScore {
    /// What `render-stats` prints for a lookup fitted on `rooms` rooms of each type from seed
    /// `fit_seed` and scored on as many from `test_seed`, at `size` pixels, in `wall_s` seconds.
    pub fn summary(&self, rooms: usize, size: usize, seeds: (u64, u64), wall_s: f64) -> String {
        let (seed, test_seed) = seeds;
        let mut table = hacr_types::Table::new(&["metric", "value"]);
        table.row(["object pixels scored".into(), self.pixels.to_string()]);
        table.row([
            "object-pixel accuracy".into(),
            hacr_types::percent(self.accuracy),
        ]);
        format!(
            "colour -> class lookup (4 bits per channel) fitted on {rooms} rooms per type (seeds {seed}..), scored on {rooms} others (seeds {test_seed}..): {} frames of {size}x{size}, {wall_s:.1} s\n{table}",
            self.frames
        )
    }

    /// The score of frames of `size` pixels as JSON.
    pub fn to_json(&self, size: usize) -> serde_json::Value {
        serde_json::json!({"object_pixel_accuracy": self.accuracy, "pixels": self.pixels, "frames": self.frames, "size": size})
    }
}

/// Random poses on free cells of a room.
fn poses(world: &World, count: usize, rng: &mut SeededRng) -> Vec<Pose> {
    let g = &world.grid;
    let free: Vec<(i32, i32)> = (0..g.depth as i32)
        .flat_map(|z| (0..g.width as i32).map(move |x| (x + g.min_gx, z + g.min_gz)))
        .filter(|&(x, z)| g.cell(x, z) == Cell::Free)
        .collect();
    (0..count)
        .map(|_| {
            let (gx, gz) = free[rng.below(free.len())];
            let steps = ((HORIZON_RANGE.1 - HORIZON_RANGE.0) / 15 + 1) as usize;
            Pose {
                gx,
                gz,
                rotation: 90 * rng.below(4) as i32,
                horizon: HORIZON_RANGE.0 + 15 * rng.below(steps) as i32,
            }
        })
        .collect()
}

fn bin(rgb: [u8; 3]) -> u16 {
    (u16::from(rgb[0] >> 4) << 8) | (u16::from(rgb[1] >> 4) << 4) | u16::from(rgb[2] >> 4)
}

/// Fits the lookup on `rooms` rooms of each type from seeds `fit_seed..`, scores it on as many
/// rooms from seeds `test_seed..`, `frames` random views of `size` pixels per room.
pub fn colour_lookup_score(
    rooms: usize,
    frames: usize,
    size: usize,
    fit_seed: u64,
    test_seed: u64,
) -> LookupScore {
    let mut votes: HashMap<u16, HashMap<u16, usize>> = HashMap::new();
    let mut class_totals: HashMap<u16, usize> = HashMap::new();
    let mut rendered = 0;
    let mut each_frame = |seed: u64, visit: &mut dyn FnMut(u16, u16)| {
        for room in RoomType::ALL {
            for r in 0..rooms as u64 {
                let world = generate_room(room, seed + r).world;
                let mut rng = SeededRng::derive(seed + r, room as u64);
                for pose in poses(&world, frames, &mut rng) {
                    let frame = render(&world, pose, size, &world.palette());
                    rendered += 1;
                    for (rgb, &id) in frame.rgb.iter().zip(&frame.instance) {
                        if let Some(h) = ObjectHandle::from_instance_id(id) {
                            visit(bin(*rgb), world.object(h).class.index() as u16);
                        }
                    }
                }
            }
        }
    };
    each_frame(fit_seed, &mut |b, c| {
        *votes.entry(b).or_default().entry(c).or_default() += 1;
        *class_totals.entry(c).or_default() += 1;
    });
    let fallback = class_totals
        .iter()
        .max_by_key(|&(c, n)| (*n, std::cmp::Reverse(*c)))
        .map_or(0, |(c, _)| *c);
    let lookup: HashMap<u16, u16> = votes
        .into_iter()
        .map(|(b, counts)| {
            let best = counts
                .into_iter()
                .max_by_key(|&(c, n)| (n, std::cmp::Reverse(c)))
                .map_or(fallback, |(c, _)| c);
            (b, best)
        })
        .collect();
    let (mut right, mut total) = (0usize, 0usize);
    each_frame(test_seed, &mut |b, c| {
        total += 1;
        right += usize::from(lookup.get(&b).copied().unwrap_or(fallback) == c);
    });
    LookupScore {
        accuracy: if total == 0 {
            0.0
        } else {
            right as f64 / total as f64
        },
        pixels: total,
        frames: rendered,
    }
}
