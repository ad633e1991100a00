//! The interface to an object detector: an observation and a class in, instance masks with scores
//! out.

use crate::{Mask, ObjectClass, Observation};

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

/// Something that finds the instances of an object class in an observation: a segmenter trained
/// on rendered frames or an external Mask R-CNN reads its RGB frame; the oracle reads the
/// ground-truth instances an environment adds when asked to. Every masker is driven through this
/// one method, so one episode loop serves them all; a caller that runs episodes in parallel gives
/// each worker its own masker.
///
/// Which instance an interaction then uses is a separate rule (highest score for a new class,
/// nearest centroid to the previous mask for the same class), applied by the caller.
pub trait ObjectMasker {
    /// Why the masker could not answer (a crashed detector process, a malformed reply).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Every instance of `class` in the observation's view, highest score first; empty when
    /// there is none.
    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, Self::Error>;

    /// [`ObjectMasker::instances`], and every region the masker chose them from whatever its
    /// class, for diagnostics (how often some region outlines a target that the scoring then
    /// misses). A masker without such regions offers its instances' own masks, the default.
    fn instances_and_regions(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<(Vec<ScoredMask>, Vec<Mask>), Self::Error> {
        let instances = self.instances(observation, class)?;
        let regions = instances.iter().map(|i| i.mask.clone()).collect();
        Ok((instances, regions))
    }
}
