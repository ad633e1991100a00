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

    /// How sure the masker is that an instance of `class` shows in the view, in [0, 1]; `None`
    /// when it has no candidate at all. The agent's MANIPULATE gate compares it with a
    /// threshold. A masker whose instance scores also weigh which instance to act on (so that
    /// they say little about whether one shows) answers with the evidence for the class alone;
    /// the default is the best score among [`ObjectMasker::instances`].
    fn presence(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Option<f32>, Self::Error> {
        Ok(self
            .instances(observation, class)?
            .iter()
            .filter(|m| m.class == class)
            .map(|m| m.score)
            .reduce(f32::max))
    }
}
