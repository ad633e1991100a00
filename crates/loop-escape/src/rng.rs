//! The seeded SplitMix64 generator behind the escape draws, and the per-episode seed mixer.

/// The SplitMix64 increment (the golden-ratio constant).
const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function: a bijective mix of 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives the escape seed of one episode from a global seed and the episode id.
///
/// The result is a SplitMix64 mix of both inputs, so neighbouring episode ids (0, 1, 2, ...) and
/// neighbouring global seeds give unrelated streams. It is a pure function: the same pair always
/// gives the same seed, on every platform.
///
/// ```
/// use hacr_loop_escape::episode_seed;
///
/// assert_eq!(episode_seed(7, 3), episode_seed(7, 3));
/// assert_ne!(episode_seed(7, 3), episode_seed(7, 4));
/// assert_ne!(episode_seed(7, 3), episode_seed(8, 3));
/// ```
pub fn episode_seed(global: u64, episode: u64) -> u64 {
    let episode_mixed = mix64(episode.wrapping_add(GOLDEN_GAMMA));
    mix64(global.wrapping_mul(GOLDEN_GAMMA) ^ episode_mixed)
}

/// SplitMix64 (Steele, Lea and Flood, 2014): small, fast, and identical on every platform.
///
/// It is not cryptographic; it only has to make escape draws uniform and replayable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose stream is fixed by `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix64(self.state)
    }

    /// A uniform index in `0..n` for `n > 0`, without modulo bias (Lemire's method with
    /// rejection).
    pub(crate) fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0, "SplitMix64::below needs n > 0");
        let n = n as u64;
        // Products whose low half falls under this threshold would over-represent some
        // indices, so they are drawn again.
        let threshold = n.wrapping_neg() % n;
        loop {
            let product = u128::from(self.next_u64()) * u128::from(n);
            if (product as u64) >= threshold {
                return (product >> 64) as usize;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_splitmix64_stream() {
        // The first outputs of SplitMix64 seeded with 1234567, as published with the
        // reference implementation.
        let mut rng = SplitMix64::new(1_234_567);
        assert_eq!(rng.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(rng.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(rng.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn below_stays_in_range() {
        let mut rng = SplitMix64::new(9);
        for n in 1..50 {
            for _ in 0..100 {
                assert!(rng.below(n) < n);
            }
        }
    }
}
