//! The interface to an object detector: frame and class in, instance masks with scores out.

use crate::{Mask, ObjectClass, RgbFrame};

/// One instance a masker found: its class, its mask over the frame, and its confidence.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredMask {
    /// The class the instance was detected as.
    pub class: ObjectClass,
    /// Its pixels, over a frame of the input's size.
    pub mask: Mask,
    /// The detector's confidence in [0, 1].
    pub score: f32,
}

/// Something that finds the instances of an object class in an RGB frame: the simulator's own
/// instance ids, a segmenter trained on rendered frames, or an external Mask R-CNN.
///
/// Which instance an interaction then uses is a separate rule (highest score for a new class,
/// nearest centroid to the previous mask for the same class), applied by the caller.
pub trait ObjectMasker {
    /// Why the masker could not answer (a crashed detector process, a malformed reply).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Every instance of `class` in `frame`, highest score first; empty when there is none.
    fn instances(
        &mut self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, Self::Error>;
}
