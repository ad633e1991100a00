//! The paper's RGB channel-order shuffle (HACR appendix A.3), drawn once per trajectory so that
//! every frame and view of one expert episode sees the same permutation (hacr-model.md §2.2,
//! `aug_scope = per_trajectory`).

use hacr_types::{fnv1a_64, RgbFrame, SeededRng};

/// The six orders of the R, G, B channels; the first is the identity.
pub const CHANNEL_ORDERS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [0, 2, 1],
    [1, 0, 2],
    [1, 2, 0],
    [2, 0, 1],
    [2, 1, 0],
];

/// A channel order: output channel `i` is input channel `order[i]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ChannelShuffle {
    /// Source channel of each output channel.
    pub order: [usize; 3],
}

impl ChannelShuffle {
    /// The identity (no augmentation).
    pub const IDENTITY: ChannelShuffle = ChannelShuffle { order: [0, 1, 2] };

    /// The permutation of copy `copy` (from 1) of trajectory `key` under `seed`: one of the five
    /// non-identity orders, the same for every frame of the trajectory and every run with the
    /// seed. Copy 0 is the original frame.
    pub fn for_trajectory(seed: u64, key: &str, copy: usize) -> ChannelShuffle {
        if copy == 0 {
            return ChannelShuffle::IDENTITY;
        }
        let mut rng = SeededRng::derive(seed ^ fnv1a_64(key.as_bytes()), copy as u64);
        ChannelShuffle {
            order: CHANNEL_ORDERS[1 + rng.below(CHANNEL_ORDERS.len() - 1)],
        }
    }

    /// Whether this is the identity.
    pub fn is_identity(self) -> bool {
        self == ChannelShuffle::IDENTITY
    }

    /// One pixel with its channels reordered.
    pub fn pixel(self, p: [u8; 3]) -> [u8; 3] {
        [p[self.order[0]], p[self.order[1]], p[self.order[2]]]
    }

    /// A frame with its channels reordered.
    pub fn frame(self, frame: &RgbFrame) -> RgbFrame {
        RgbFrame {
            size: frame.size,
            pixels: frame.pixels.iter().map(|&p| self.pixel(p)).collect(),
        }
    }
}
