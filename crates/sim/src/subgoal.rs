//! When an interaction subgoal is done, judged on the world alone (ALFRED's `env/reward.py`, as
//! `alfred-facts.md` §4.1 restates it), never on a policy's own STOP.

use hacr_types::{LowAction, SubgoalKind};

use crate::{ObjectHandle, World};

/// The condition of one interaction subgoal: its type and the objects it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubgoalCondition {
    /// The subgoal type.
    pub kind: SubgoalKind,
    /// The object acted on: picked up, put, heated, cooled, cleaned, sliced or toggled.
    pub object: ObjectHandle,
    /// For Put, the receptacle it goes into.
    pub receptacle: Option<ObjectHandle>,
}

impl SubgoalCondition {
    /// The condition of a subgoal of `kind` the expert solves from `start` with `run` (each
    /// action with the object it aims at): the object is the target of the run's Pickup, Slice
    /// or ToggleOn, or for Put, Heat, Cool and Clean the object in hand at the start (the one
    /// the run puts down and, but for Put, takes back); Put's receptacle is its target.
    pub fn from_expert(
        kind: SubgoalKind,
        start: &World,
        run: &[(LowAction, Option<ObjectHandle>)],
    ) -> Result<SubgoalCondition, String> {
        let target_of = |action: LowAction| {
            run.iter()
                .rev()
                .find(|(a, _)| *a == action)
                .and_then(|(_, t)| *t)
                .ok_or_else(|| format!("the expert's {kind:?} run has no aimed {action:?}"))
        };
        let held = || {
            start
                .agent
                .held
                .ok_or_else(|| format!("nothing is in hand when the {kind:?} subgoal starts"))
        };
        let (object, receptacle) = match kind {
            SubgoalKind::Pickup => (target_of(LowAction::Pickup)?, None),
            SubgoalKind::Put => (held()?, Some(target_of(LowAction::Put)?)),
            SubgoalKind::Heat | SubgoalKind::Cool | SubgoalKind::Clean => (held()?, None),
            SubgoalKind::Slice => (target_of(LowAction::Slice)?, None),
            SubgoalKind::Toggle => (target_of(LowAction::ToggleOn)?, None),
            SubgoalKind::Goto | SubgoalKind::NoOp => {
                return Err(format!("{kind:?} is not an interaction subgoal"))
            }
        };
        Ok(SubgoalCondition {
            kind,
            object,
            receptacle,
        })
    }

    /// Whether the subgoal is done in `world`: Pickup, the object or a slice of it in hand;
    /// Put, the object among the receptacle's contents; Heat, Clean, the object in the heated
    /// or cleaned set; Cool, in the cooled set and in hand again; Slice, the object sliced;
    /// Toggle, the object on.
    pub fn holds(&self, world: &World) -> bool {
        let object = world.object(self.object);
        let in_hand = || {
            world.agent.held.is_some_and(|h| {
                let held = &world.object(h).id;
                h == self.object || held.starts_with(&format!("{}|", object.id))
            })
        };
        match self.kind {
            SubgoalKind::Pickup => in_hand(),
            SubgoalKind::Put => self
                .receptacle
                .is_some_and(|r| world.object(r).contents.contains(&self.object)),
            SubgoalKind::Heat => world.heated.contains(&self.object),
            SubgoalKind::Clean => world.cleaned.contains(&self.object),
            SubgoalKind::Cool => world.cooled.contains(&self.object) && in_hand(),
            SubgoalKind::Slice => !object.exists,
            SubgoalKind::Toggle => object.state.on,
            SubgoalKind::Goto | SubgoalKind::NoOp => false,
        }
    }
}
