//! Integration tests of hacr-vision, one binary.

mod augment;
mod cache;
mod encoder;
mod probe;
mod probe_figures;
mod resnet;

use hacr_types::RgbFrame;

/// A 300x300 frame of `background` with a `side`-pixel square of `colour` at (`row`, `col`).
pub fn square_frame(
    background: [u8; 3],
    colour: [u8; 3],
    (row, col): (usize, usize),
    side: usize,
) -> RgbFrame {
    let mut pixels = vec![background; 300 * 300];
    for r in row..(row + side).min(300) {
        for c in col..(col + side).min(300) {
            pixels[r * 300 + c] = colour;
        }
    }
    RgbFrame { size: 300, pixels }
}
