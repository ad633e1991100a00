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
        Mask::from_runs(FRAME_SIZE, runs)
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

    /// A mask of side `size` from runs in ALFRED's encoding (see [`Mask::from_alfred_runs`]).
    pub fn from_runs(size: usize, runs: &[[usize; 2]]) -> Result<Mask, TypesError> {
        let mut mask = Mask::empty(size);
        for &[start, length] in runs {
            if start
                .checked_add(length)
                .is_none_or(|end| end > size * size)
            {
                return Err(TypesError::MaskOutOfFrame {
                    start,
                    length,
                    size,
                });
            }
            mask.pixels[start..start + length].fill(1);
        }
        Ok(mask)
    }

    /// The set pixels as `[start, length]` runs over the row-major frame, ALFRED's encoding.
    pub fn to_runs(&self) -> Vec<[usize; 2]> {
        let mut runs = Vec::new();
        let mut start = None;
        for (i, &p) in self.pixels.iter().enumerate() {
            match (p != 0, start) {
                (true, None) => start = Some(i),
                (false, Some(s)) => {
                    runs.push([s, i - s]);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            runs.push([s, self.pixels.len() - s]);
        }
        runs
    }

    /// Intersection over union of the set pixels of two masks of one size (0 when both are
    /// empty).
    pub fn iou(&self, other: &Mask) -> f64 {
        let (mut inter, mut union) = (0usize, 0usize);
        for (x, y) in self.pixels.iter().zip(&other.pixels) {
            inter += usize::from(*x != 0 && *y != 0);
            union += usize::from(*x != 0 || *y != 0);
        }
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }

    /// The mean (row, column) of the set pixels, `None` for an empty mask.
    pub fn centroid(&self) -> Option<(f64, f64)> {
        let (mut n, mut r, mut c) = (0usize, 0.0, 0.0);
        for (i, &p) in self.pixels.iter().enumerate() {
            if p != 0 {
                n += 1;
                r += (i / self.size) as f64;
                c += (i % self.size) as f64;
            }
        }
        (n > 0).then(|| (r / n as f64, c / n as f64))
    }
}
