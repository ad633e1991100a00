//! Integration tests of hacr-loop-escape, one module per concern, all in one test binary.

mod config;
mod detect;
mod distance;
mod escape;
mod lifecycle;

/// A periodic sequence `0, 1, ..., period - 1, 0, 1, ...` of `len` values after `prefix`
/// distinct values that never recur (they are negative).
pub fn cycle(prefix: usize, period: i64, len: usize) -> Vec<i64> {
    let head = (0..prefix).map(|i| -1 - i as i64);
    let tail = (0..len - prefix).map(|i| i as i64 % period);
    head.chain(tail).collect()
}

/// A tiny xorshift generator for test data, independent of the crate's own generator.
pub fn noise(seed: u64, len: usize) -> Vec<f64> {
    let mut state = seed | 1;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}
