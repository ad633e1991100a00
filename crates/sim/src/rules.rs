//! ALFRED's action rules: what each of the 12 actions does to the world, and the typed reason
//! when it does nothing.
//!
//! Every action either succeeds or fails with an [`ActionFailure`](hacr_types::ActionFailure); a
//! failed action changes nothing.
//! PutObject ignores the receptacle table (`VAL_RECEPTACLE_OBJECTS`), as ALFRED's does: it puts with
//! `forceAction`, which skips AI2-THOR's placement restrictions (its experts put knives in
//! fridges). One deliberate difference from ALFRED: turning a faucet on with no sink basin in view fails
//! *and leaves the faucet off* (ALFRED reports the failure but leaves the faucet running).

use hacr_types::{Action, ActionFailure, InteractionTarget, LowAction, ObjectClass, FRAME_SIZE};

use crate::mask_rule::resolve_mask;
use crate::render::render_instances;
use crate::visibility::{camera_axes, is_visible};
use crate::world::{ObjectHandle, World, HORIZON_RANGE};

/// How many slices each sliceable class falls into, and the slices' class. The counts are the
/// largest slice index in ALFRED's train trajectories (slice ids count from 1); Egg cracks into
/// one `EggCracked`.
fn slicing(class: ObjectClass) -> Option<(&'static str, usize)> {
    Some(match class.name() {
        "Apple" => ("AppleSliced", 2),
        "Bread" => ("BreadSliced", 8),
        "Lettuce" => ("LettuceSliced", 7),
        "Potato" => ("PotatoSliced", 8),
        "Tomato" => ("TomatoSliced", 6),
        "Egg" => ("EggCracked", 1),
        _ => return None,
    })
}

impl World {
    /// Performs one action. On failure the world is unchanged.
    pub fn step(&mut self, action: &Action) -> Result<(), ActionFailure> {
        let kind = action.kind;
        if kind == LowAction::Stop {
            return Err(ActionFailure::Stop);
        }
        if kind.is_navigation() {
            if action.target.is_some() {
                return Err(ActionFailure::NoTarget(kind));
            }
            return self.navigate(kind);
        }
        let target = match &action.target {
            None => return Err(ActionFailure::NoTarget(kind)),
            Some(InteractionTarget::Mask(mask)) => {
                if mask.size() != FRAME_SIZE {
                    return Err(ActionFailure::MaskSize(mask.size()));
                }
                let frame = render_instances(self, self.agent.pose, FRAME_SIZE);
                resolve_mask(self, mask, &frame).ok_or(ActionFailure::MaskSelectsNothing)?
            }
            Some(InteractionTarget::ObjectId(id)) => self
                .find(id)
                .ok_or_else(|| ActionFailure::UnknownObject(id.clone()))?,
        };
        let id = self.object(target).id.clone();
        if self.agent.held == Some(target) {
            return Err(ActionFailure::TargetHeld(id));
        }
        if !is_visible(self, target) {
            return Err(ActionFailure::NotVisible(id));
        }
        match kind {
            LowAction::Pickup => self.pickup(target, id),
            LowAction::Put => self.put(target, id),
            LowAction::Open | LowAction::Close => {
                self.open_close(target, id, kind == LowAction::Open)
            }
            LowAction::ToggleOn | LowAction::ToggleOff => {
                self.toggle(target, id, kind == LowAction::ToggleOn)
            }
            LowAction::Slice => self.slice(target, id),
            _ => unreachable!("navigation and Stop are handled above"),
        }
    }

    fn navigate(&mut self, kind: LowAction) -> Result<(), ActionFailure> {
        let next = self.agent.pose.after(kind);
        match kind {
            LowAction::MoveAhead if !self.grid.is_free(next.gx, next.gz) => {
                Err(ActionFailure::Blocked)
            }
            LowAction::LookUp | LowAction::LookDown
                if next.horizon < HORIZON_RANGE.0 || next.horizon > HORIZON_RANGE.1 =>
            {
                Err(ActionFailure::HorizonLimit)
            }
            _ => {
                self.agent.pose = next;
                self.carry_held();
                Ok(())
            }
        }
    }

    /// Keeps the held object in the lower right of the view, 0.4 m ahead of the camera, as a
    /// hand would hold it (whatever the pitch), so it hides little of the scene.
    pub(crate) fn carry_held(&mut self) {
        let Some(held) = self.agent.held else { return };
        let camera = self.agent.camera();
        let [forward, right, up] = camera_axes(self.agent.pose);
        let target: [f64; 3] =
            std::array::from_fn(|i| camera[i] + 0.4 * forward[i] + 0.16 * right[i] - 0.16 * up[i]);
        self.move_tree(held, target);
    }

    fn pickup(&mut self, target: ObjectHandle, id: String) -> Result<(), ActionFailure> {
        if !self.object(target).class.props().pickupable {
            return Err(ActionFailure::NotPickupable(id));
        }
        if self.agent.held.is_some() {
            return Err(ActionFailure::HandFull);
        }
        self.detach(target);
        self.agent.held = Some(target);
        self.carry_held();
        Ok(())
    }

    fn put(&mut self, receptacle: ObjectHandle, id: String) -> Result<(), ActionFailure> {
        let Some(held) = self.agent.held else {
            return Err(ActionFailure::HandEmpty);
        };
        let r = self.object(receptacle);
        let props = r.class.props();
        if !props.receptacle {
            return Err(ActionFailure::NotReceptacle(id));
        }
        if props.openable && !r.state.open {
            return Err(ActionFailure::ReceptacleClosed(id));
        }
        if self.ancestors(receptacle).contains(&held) {
            return Err(ActionFailure::InsideHeld(id));
        }
        self.agent.held = None;
        self.place_clear(held, receptacle);
        Ok(())
    }

    fn open_close(
        &mut self,
        target: ObjectHandle,
        id: String,
        open: bool,
    ) -> Result<(), ActionFailure> {
        let o = self.object(target);
        if !o.class.props().openable {
            return Err(ActionFailure::NotOpenable(id));
        }
        match (open, o.state.open) {
            (true, true) => return Err(ActionFailure::AlreadyOpen(id)),
            (false, false) => return Err(ActionFailure::AlreadyClosed(id)),
            _ => {}
        }
        self.object_mut(target).state.open = open;
        if !open && self.object(target).class.name() == "Fridge" {
            let contents = self.object(target).contents.clone();
            self.cooled.extend(contents);
        }
        Ok(())
    }

    fn toggle(&mut self, target: ObjectHandle, id: String, on: bool) -> Result<(), ActionFailure> {
        let o = self.object(target);
        if !o.class.props().toggleable {
            return Err(ActionFailure::NotToggleable(id));
        }
        match (on, o.state.on) {
            (true, true) => return Err(ActionFailure::AlreadyOn(id)),
            (false, false) => return Err(ActionFailure::AlreadyOff(id)),
            _ => {}
        }
        if on {
            match o.class.name() {
                "Faucet" => {
                    let basin = self
                        .closest_visible_basin(target)
                        .ok_or(ActionFailure::NoBasinInView(id))?;
                    let contents = self.object(basin).contents.clone();
                    for &c in &contents {
                        self.object_mut(c).state.dirty = false;
                    }
                    self.cleaned.extend(contents);
                }
                "Microwave" => {
                    let contents = self.object(target).contents.clone();
                    self.heated.extend(contents);
                }
                _ => {}
            }
        }
        self.object_mut(target).state.on = on;
        Ok(())
    }

    /// The visible `SinkBasin` nearest the faucet (3-D distance), as ALFRED's env picks it.
    fn closest_visible_basin(&self, faucet: ObjectHandle) -> Option<ObjectHandle> {
        let basins = self
            .handles()
            .filter(|&h| self.object(h).class.name() == "SinkBasin" && is_visible(self, h));
        self.nearest(self.object(faucet).position, basins)
    }

    fn slice(&mut self, target: ObjectHandle, id: String) -> Result<(), ActionFailure> {
        let o = self.object(target);
        let Some((slice_class, count)) = slicing(o.class) else {
            return Err(ActionFailure::NotSliceable(id));
        };
        let knife = self
            .agent
            .held
            .is_some_and(|h| self.object(h).class.name().contains("Knife"));
        if !knife {
            return Err(ActionFailure::NeedsKnife);
        }
        let class =
            ObjectClass::from_name(slice_class).expect("slice classes are in the vocabulary");
        let (position, half, parent, dirty) = (o.position, o.half_size, o.parent, o.state.dirty);
        // Slices lie side by side along the object's longest horizontal extent.
        let along_x = half[0] >= half[2];
        let length = 2.0 * if along_x { half[0] } else { half[2] };
        let piece = length / count as f64;
        self.detach(target);
        let gone = self.object_mut(target);
        gone.exists = false;
        for i in 0..count {
            let offset = -length / 2.0 + piece * (i as f64 + 0.5);
            let mut at = position;
            let mut slice_half = half;
            if along_x {
                at[0] += offset;
                slice_half[0] = piece / 2.0;
            } else {
                at[2] += offset;
                slice_half[2] = piece / 2.0;
            }
            let slice = self.add_object(
                format!("{id}|{slice_class}_{}", i + 1),
                class,
                at,
                slice_half,
            );
            self.object_mut(slice).state.dirty = dirty;
            if let Some(p) = parent {
                self.object_mut(slice).parent = Some(p);
                self.object_mut(p).contents.push(slice);
            }
        }
        Ok(())
    }
}
