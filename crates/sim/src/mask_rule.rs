//! ALFRED's mask-to-object rule (alfred-facts.md §3.1, `va_interact`): among the instances under
//! the mask, the one with the highest IoU, leaving out pixels of no object, the held object and
//! objects that cannot be interacted with. No minimum overlap: one shared pixel is enough.

use std::collections::BTreeMap;

use hacr_types::{Mask, NO_INSTANCE};

use crate::render::Frame;
use crate::world::{ObjectHandle, World};

/// The object a mask selects in `frame`, or `None` when no instance survives.
///
/// The mask and the frame must have the same size.
pub fn resolve_mask(world: &World, mask: &Mask, frame: &Frame) -> Option<ObjectHandle> {
    assert_eq!(mask.size(), frame.size, "mask and frame sizes differ");
    let n = frame.size;
    // Per instance: pixels under the mask, and pixels in total.
    let mut inside: BTreeMap<u32, usize> = BTreeMap::new();
    let mut area: BTreeMap<u32, usize> = BTreeMap::new();
    for (i, &id) in frame.instance.iter().enumerate() {
        if id == NO_INSTANCE {
            continue;
        }
        *area.entry(id).or_default() += 1;
        if mask.get(i / n, i % n) {
            *inside.entry(id).or_default() += 1;
        }
    }
    let mask_area = mask.area();
    let mut best: Option<(f64, ObjectHandle)> = None;
    for (&id, &both) in &inside {
        let Some(handle) = ObjectHandle::from_instance_id(id) else {
            continue;
        };
        let o = world.object(handle);
        if world.agent.held == Some(handle) || !o.class.props().interactable() {
            continue;
        }
        let union = mask_area + area[&id] - both;
        let iou = both as f64 / union as f64;
        // Ties go to the lower handle, so the choice is deterministic.
        if best.is_none_or(|(b, _)| iou > b) {
            best = Some((iou, handle));
        }
    }
    best.map(|(_, h)| h)
}
