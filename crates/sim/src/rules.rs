//! ALFRED's action rules: what each of the 12 actions does to the world, and the typed reason
//! when it does nothing.
//!
//! Every action either succeeds or fails with a [`Failure`]; a failed action changes nothing.
//! PutObject ignores the receptacle table (`VAL_RECEPTACLE_OBJECTS`), as ALFRED's does: it puts with
//! `forceAction`, which skips AI2-THOR's placement restrictions (its experts put knives in
//! fridges). One deliberate difference from ALFRED: turning a faucet on with no sink basin in view fails
//! *and leaves the faucet off* (ALFRED reports the failure but leaves the faucet running).

use hacr_types::{Action, InteractionTarget, LowAction, ObjectClass, FRAME_SIZE};

use crate::mask_rule::resolve_mask;
use crate::render::render_instances;
use crate::visibility::{camera_axes, is_visible};
use crate::world::{ObjectHandle, World, HORIZON_RANGE};

/// Why an action did nothing.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Failure {
    /// MoveAhead into a wall, furniture or outside the floor plan.
    #[error("blocked")]
    Blocked,
    /// LookUp or LookDown past the camera's range (-30..=60 degrees).
    #[error("camera pitch limit")]
    HorizonLimit,
    /// An interaction without a target, or a target on a navigation action.
    #[error("{0:?} needs an object target")]
    NoTarget(LowAction),
    /// A mask whose size is not the frame size the simulator renders for masks (300).
    #[error("a {0}x{0} mask; interaction masks are 300x300")]
    MaskSize(usize),
    /// The mask selects no interactable object (an empty mask included).
    #[error("the mask covers no interactable object")]
    MaskSelectsNothing,
    /// `Stop` is a model token, not a simulator action.
    #[error("Stop is not a simulator action")]
    Stop,
    /// No existing object has this id.
    #[error("no object {0}")]
    UnknownObject(String),
    /// Out of view, occluded, farther than 1.5 m or inside a closed receptacle.
    #[error("{0} is not visible")]
    NotVisible(String),
    /// The target is the object in hand.
    #[error("{0} is in hand")]
    TargetHeld(String),
    /// PickupObject on something that cannot be picked up.
    #[error("{0} cannot be picked up")]
    NotPickupable(String),
    /// PickupObject with something already in hand.
    #[error("the hand is full")]
    HandFull,
    /// PutObject or SliceObject with nothing in hand.
    #[error("the hand is empty")]
    HandEmpty,
    /// PutObject onto something that is not a receptacle.
    #[error("{0} is not a receptacle")]
    NotReceptacle(String),
    /// PutObject or PickupObject inside a closed openable receptacle.
    #[error("{0} is closed")]
    ReceptacleClosed(String),
    /// PutObject into something the held object itself holds.
    #[error("{0} is inside the held object")]
    InsideHeld(String),
    /// OpenObject or CloseObject on something that does not open.
    #[error("{0} does not open")]
    NotOpenable(String),
    /// OpenObject on an open object.
    #[error("{0} is already open")]
    AlreadyOpen(String),
    /// CloseObject on a closed object.
    #[error("{0} is already closed")]
    AlreadyClosed(String),
    /// A toggle on something without a switch.
    #[error("{0} has no switch")]
    NotToggleable(String),
    /// ToggleObjectOn on something already on.
    #[error("{0} is already on")]
    AlreadyOn(String),
    /// ToggleObjectOff on something already off.
    #[error("{0} is already off")]
    AlreadyOff(String),
    /// SliceObject on something that does not slice (slices included).
    #[error("{0} cannot be sliced")]
    NotSliceable(String),
    /// SliceObject without a knife (any class containing `Knife`) in hand.
    #[error("slicing needs a knife in hand")]
    NeedsKnife,
    /// A faucet turned on with no sink basin in view.
    #[error("no sink basin in view of {0}")]
    NoBasinInView(String),
}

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
    pub fn step(&mut self, action: &Action) -> Result<(), Failure> {
        let kind = action.kind;
        if kind == LowAction::Stop {
            return Err(Failure::Stop);
        }
        if kind.is_navigation() {
            if action.target.is_some() {
                return Err(Failure::NoTarget(kind));
            }
            return self.navigate(kind);
        }
        let target = match &action.target {
            None => return Err(Failure::NoTarget(kind)),
            Some(InteractionTarget::Mask(mask)) => {
                if mask.size() != FRAME_SIZE {
                    return Err(Failure::MaskSize(mask.size()));
                }
                let frame = render_instances(self, self.agent.pose, FRAME_SIZE);
                resolve_mask(self, mask, &frame).ok_or(Failure::MaskSelectsNothing)?
            }
            Some(InteractionTarget::ObjectId(id)) => self
                .find(id)
                .ok_or_else(|| Failure::UnknownObject(id.clone()))?,
        };
        let id = self.object(target).id.clone();
        if self.agent.held == Some(target) {
            return Err(Failure::TargetHeld(id));
        }
        if !is_visible(self, target) {
            return Err(Failure::NotVisible(id));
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

    fn navigate(&mut self, kind: LowAction) -> Result<(), Failure> {
        let next = self.agent.pose.after(kind);
        match kind {
            LowAction::MoveAhead if !self.grid.is_free(next.gx, next.gz) => Err(Failure::Blocked),
            LowAction::LookUp | LowAction::LookDown
                if next.horizon < HORIZON_RANGE.0 || next.horizon > HORIZON_RANGE.1 =>
            {
                Err(Failure::HorizonLimit)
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

    fn pickup(&mut self, target: ObjectHandle, id: String) -> Result<(), Failure> {
        if !self.object(target).class.props().pickupable {
            return Err(Failure::NotPickupable(id));
        }
        if self.agent.held.is_some() {
            return Err(Failure::HandFull);
        }
        self.detach(target);
        self.agent.held = Some(target);
        self.carry_held();
        Ok(())
    }

    fn put(&mut self, receptacle: ObjectHandle, id: String) -> Result<(), Failure> {
        let Some(held) = self.agent.held else {
            return Err(Failure::HandEmpty);
        };
        let r = self.object(receptacle);
        let props = r.class.props();
        if !props.receptacle {
            return Err(Failure::NotReceptacle(id));
        }
        if props.openable && !r.state.open {
            return Err(Failure::ReceptacleClosed(id));
        }
        if self.ancestors(receptacle).contains(&held) {
            return Err(Failure::InsideHeld(id));
        }
        self.agent.held = None;
        self.place_clear(held, receptacle);
        Ok(())
    }

    fn open_close(&mut self, target: ObjectHandle, id: String, open: bool) -> Result<(), Failure> {
        let o = self.object(target);
        if !o.class.props().openable {
            return Err(Failure::NotOpenable(id));
        }
        match (open, o.state.open) {
            (true, true) => return Err(Failure::AlreadyOpen(id)),
            (false, false) => return Err(Failure::AlreadyClosed(id)),
            _ => {}
        }
        self.object_mut(target).state.open = open;
        if !open && self.object(target).class.name() == "Fridge" {
            let contents = self.object(target).contents.clone();
            self.cooled.extend(contents);
        }
        Ok(())
    }

    fn toggle(&mut self, target: ObjectHandle, id: String, on: bool) -> Result<(), Failure> {
        let o = self.object(target);
        if !o.class.props().toggleable {
            return Err(Failure::NotToggleable(id));
        }
        match (on, o.state.on) {
            (true, true) => return Err(Failure::AlreadyOn(id)),
            (false, false) => return Err(Failure::AlreadyOff(id)),
            _ => {}
        }
        if on {
            match o.class.name() {
                "Faucet" => {
                    let basin = self
                        .closest_visible_basin(target)
                        .ok_or(Failure::NoBasinInView(id))?;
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

    fn slice(&mut self, target: ObjectHandle, id: String) -> Result<(), Failure> {
        let o = self.object(target);
        let Some((slice_class, count)) = slicing(o.class) else {
            return Err(Failure::NotSliceable(id));
        };
        let knife = self
            .agent
            .held
            .is_some_and(|h| self.object(h).class.name().contains("Knife"));
        if !knife {
            return Err(Failure::NeedsKnife);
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
