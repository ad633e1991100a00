//! Binary interaction masks over the 300x300 frame.

use serde::{Deserialize, Serialize};

use crate::TypesError;

/// Side of ALFRED's square frames in pixels.
pub const FRAME_SIZE: usize = 300;

/// A binary mask over a square frame, stored one byte per pixel in row-major order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    size: usize,
    pixels: Vec<u8>,
}

impl Mask {
    /// An all-zero mask of the given side.
    pub fn empty(size: usize) -> Mask {
        Mask {
            size,
            pixels: vec![0; size * size],
        }
    }

    /// Decodes ALFRED's mask encoding: `[start, length]` runs over the row-major flattened
    /// 300x300 frame (not COCO RLE; a run may wrap onto the next row).
    pub fn from_alfred_runs(runs: &[[usize; 2]]) -> Result<Mask, TypesError> {
        let mut mask = Mask::empty(FRAME_SIZE);
        let n = FRAME_SIZE * FRAME_SIZE;
        for &[start, length] in runs {
            if start.checked_add(length).is_none_or(|end| end > n) {
                return Err(TypesError::MaskOutOfFrame {
                    start,
                    length,
                    size: FRAME_SIZE,
                });
            }
            mask.pixels[start..start + length].fill(1);
        }
        Ok(mask)
    }

    /// Side of the frame.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Whether pixel (`row`, `col`) is set.
    pub fn get(&self, row: usize, col: usize) -> bool {
        self.pixels[row * self.size + col] != 0
    }

    /// Sets pixel (`row`, `col`).
    pub fn set(&mut self, row: usize, col: usize, on: bool) {
        self.pixels[row * self.size + col] = u8::from(on);
    }

    /// Number of set pixels.
    pub fn area(&self) -> usize {
        self.pixels.iter().filter(|&&p| p != 0).count()
    }

    /// The pixels, one byte each, row-major.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }
}
