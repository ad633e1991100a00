//! Masks from the simulator's instance ids: what a perfect detector would return.

use hacr_sim::{render_instances, World, NO_INSTANCE};
use hacr_types::{Mask, ObjectClass, ObjectMasker, RgbFrame, ScoredMask};

use crate::MaskerError;

/// A masker that reads the simulator's instance frame instead of the RGB: every visible
/// instance of the class, score 1, largest first. Call [`OracleMasker::observe`] after each step
/// so its instance frame matches the frame a policy is given.
#[derive(Debug, Clone)]
pub struct OracleMasker {
    size: usize,
    instance: Vec<u32>,
    classes: Vec<ObjectClass>,
}

impl OracleMasker {
    /// An oracle for frames of `size` pixels square; it sees nothing until it observes a world.
    pub fn new(size: usize) -> OracleMasker {
        OracleMasker {
            size,
            instance: vec![NO_INSTANCE; size * size],
            classes: Vec::new(),
        }
    }

    /// Renders `world`'s instance frame from the agent's pose.
    pub fn observe(&mut self, world: &World) {
        let frame = render_instances(world, world.agent.pose, self.size);
        self.instance = frame.instance;
        // Indexed by handle (instance id - 1), gone objects included: a sliced object stays in
        // the list, so skipping it would shift the classes of every object after it.
        self.classes = world.objects.iter().map(|o| o.class).collect();
    }
}

impl ObjectMasker for OracleMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        frame: &RgbFrame,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        if frame.size != self.size {
            return Err(MaskerError::FrameSize {
                expected: self.size,
                got: frame.size,
            });
        }
        let mut masks: Vec<(u32, Mask)> = Vec::new();
        for (i, &id) in self.instance.iter().enumerate() {
            if id == NO_INSTANCE || self.classes.get(id as usize - 1) != Some(&class) {
                continue;
            }
            let k = match masks.iter().position(|(m, _)| *m == id) {
                Some(k) => k,
                None => {
                    masks.push((id, Mask::empty(self.size)));
                    masks.len() - 1
                }
            };
            masks[k].1.set(i / self.size, i % self.size, true);
        }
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
