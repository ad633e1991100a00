//! Masks from the ground-truth instances of a view: what a perfect detector would return.

use std::collections::BTreeMap;

use hacr_types::{Mask, ObjectClass, ObjectMasker, Observation, ScoredMask};

use crate::MaskerError;

/// A masker that reads the ground-truth instances an environment adds to its observations
/// (`SimEnvironment::with_instances`) instead of the RGB: every instance of the class in view,
/// score 1, largest first. It keeps no state, so any number of workers can share the rule.
#[derive(Debug, Clone, Copy, Default)]
pub struct OracleMasker;

impl OracleMasker {
    /// The oracle.
    pub fn new() -> OracleMasker {
        OracleMasker
    }
}

impl ObjectMasker for OracleMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        let truth = observation
            .instances
            .as_ref()
            .ok_or(MaskerError::NoInstances)?;
        if truth.size != observation.rgb.size {
            return Err(MaskerError::FrameSize {
                expected: observation.rgb.size,
                got: truth.size,
            });
        }
        let mut masks: BTreeMap<u32, Mask> = BTreeMap::new();
        for (i, &id) in truth.ids.iter().enumerate() {
            if truth.class_of(id) == Some(class) {
                masks
                    .entry(id)
                    .or_insert_with(|| Mask::empty(truth.size))
                    .set(i / truth.size, i % truth.size, true);
            }
        }
        let mut masks: Vec<(u32, Mask)> = masks.into_iter().collect();
        // Largest first; equal areas keep the order of the instance ids.
        masks.sort_by_key(|(id, m)| (std::cmp::Reverse(m.area()), *id));
        Ok(masks
            .into_iter()
            .map(|(_, mask)| ScoredMask {
                class,
                mask,
                score: 1.0,
            })
            .collect())
    }
}
