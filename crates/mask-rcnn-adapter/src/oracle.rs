//! Masks from the ground-truth instances of a view: what a perfect detector would return.

use std::collections::BTreeMap;

use hacr_types::{InstanceFrame, Mask, ObjectClass, ObjectMasker, Observation, ScoredMask};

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
        let truth = ground_truth(observation)?;
        Ok(largest_first(
            class,
            class_masks(truth, class).into_iter().collect(),
        ))
    }
}

/// The ground-truth instances an observation carries, refused when absent or of another size
/// than its frame.
fn ground_truth(observation: &Observation) -> Result<&InstanceFrame, MaskerError> {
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
    Ok(truth)
}

/// The mask of every instance of `class` in `truth`, by instance id.
fn class_masks(truth: &InstanceFrame, class: ObjectClass) -> BTreeMap<u32, Mask> {
    let mut masks: BTreeMap<u32, Mask> = BTreeMap::new();
    for (i, &id) in truth.ids.iter().enumerate() {
        if truth.class_of(id) == Some(class) {
            masks
                .entry(id)
                .or_insert_with(|| Mask::empty(truth.size))
                .set(i / truth.size, i % truth.size, true);
        }
    }
    masks
}

/// Instance masks as scored masks of score 1, largest first (equal areas in instance-id order).
fn largest_first(class: ObjectClass, mut masks: Vec<(u32, Mask)>) -> Vec<ScoredMask> {
    masks.sort_by_key(|(id, m)| (std::cmp::Reverse(m.area()), *id));
    masks
        .into_iter()
        .map(|(_, mask)| ScoredMask {
            class,
            mask,
            score: 1.0,
        })
        .collect()
}

/// Perfect perception and choice for one interaction subgoal: the ground-truth instances an
/// observation carries, and for a class of the subgoal's own objects (their instance ids, given
/// by whoever knows the subgoal) only that object's mask; for any other class, every instance
/// of it, largest first, as the oracle gives them.
#[derive(Debug, Clone, Default)]
pub struct TargetMasker {
    preferred: Vec<u32>,
}

impl TargetMasker {
    /// A masker preferring the instances `preferred`.
    pub fn new(preferred: Vec<u32>) -> TargetMasker {
        TargetMasker { preferred }
    }
}

impl ObjectMasker for TargetMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        let mut masks = class_masks(ground_truth(observation)?, class);
        if let Some(id) = self.preferred.iter().find(|id| masks.contains_key(id)) {
            let mask = masks.remove(id).expect("checked");
            return Ok(vec![ScoredMask {
                class,
                mask,
                score: 1.0,
            }]);
        }
        Ok(largest_first(class, masks.into_iter().collect()))
    }
}
