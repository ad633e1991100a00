//! ALFRED's goal conditions (alfred-facts.md §5): how many of a task's conditions the final
//! state satisfies (`s`) out of how many there are (`ts`).
//!
//! Class matching follows ALFRED exactly, quirks included: an object "is of class X" when X is a
//! substring of its objectId and it has the property the role needs (pickupable for targets and
//! movable containers, receptacle for parents, toggleable for lamps). So `Pen` also matches
//! `Pencil`, `Pot` matches `Potato`, `Knife` matches `ButterKnife`, `Box` matches `TissueBox`,
//! and parent `Toilet` matches `ToiletPaperHanger`. In hacr a receptacle's contents are the
//! objects directly in or on it, and an object's parent receptacles are every receptacle holding
//! it, innermost first.

use std::collections::BTreeSet;

use hacr_types::{GoalProgress, PddlParams, TaskType};

use crate::visibility::is_visible;
use crate::world::{ObjectHandle, World};

/// Which property a role's class match requires.
#[derive(Clone, Copy)]
enum Role {
    Pickupable,
    Receptacle,
    Toggleable,
}

fn matching(world: &World, class: Option<&str>, role: Role) -> Vec<ObjectHandle> {
    let Some(class) = class.filter(|c| !c.is_empty()) else {
        return Vec::new();
    };
    world
        .handles()
        .filter(|&h| {
            let o = world.object(h);
            let props = o.class.props();
            let has = match role {
                Role::Pickupable => props.pickupable,
                Role::Receptacle => props.receptacle,
                Role::Toggleable => props.toggleable,
            };
            has && o.id.contains(class)
        })
        .collect()
}

/// The goal conditions of a task of `task_type` with `params`, judged on `world`.
pub fn goal_progress(world: &World, task_type: TaskType, params: &PddlParams) -> GoalProgress {
    let sliced = params.object_sliced;
    let target = params.object_target.as_deref().map(|t| {
        if sliced {
            format!("{t}Sliced")
        } else {
            t.to_string()
        }
    });
    let matched = Matched {
        world,
        objects: matching(world, target.as_deref(), Role::Pickupable),
        parents: matching(world, params.parent_target.as_deref(), Role::Receptacle),
    };
    // The slice bonus: one more condition, met when a slice of the target exists.
    let slice_bonus = usize::from(sliced && matched.slices() > 0);
    let (mut satisfied, mut total) = match task_type {
        TaskType::PickAndPlaceSimple => (usize::from(matched.placed()), 1),
        // The generic slice bonus below does not apply to this type.
        TaskType::PickTwoObjAndPlace => return matched.two_objects(sliced),
        TaskType::LookAtObjInLight => matched.in_light(params),
        TaskType::PickCleanThenPlace => matched.changed_and_placed(&world.cleaned),
        TaskType::PickHeatThenPlace => matched.changed_and_placed(&world.heated),
        TaskType::PickCoolThenPlace => matched.changed_and_placed(&world.cooled),
        TaskType::PickAndPlaceWithMovableRecep => matched.in_movable_receptacle(params),
    };
    if sliced {
        total += 1;
        satisfied += slice_bonus;
    }
    GoalProgress { satisfied, total }
}

/// The objects of a task's target class and of its parent class, in one world.
struct Matched<'a> {
    world: &'a World,
    objects: Vec<ObjectHandle>,
    parents: Vec<ObjectHandle>,
}

impl Matched<'_> {
    /// Whether `o` is directly in or on `r`.
    fn inside(&self, o: ObjectHandle, r: ObjectHandle) -> bool {
        self.world.object(r).contents.contains(&o)
    }

    /// Whether `o` is directly in or on some parent.
    fn in_some_parent(&self, o: ObjectHandle) -> bool {
        self.parents.iter().any(|&r| self.inside(o, r))
    }

    /// Whether some target object is in or on some parent.
    fn placed(&self) -> bool {
        self.objects.iter().any(|&o| self.in_some_parent(o))
    }

    /// Target objects that are slices.
    fn slices(&self) -> usize {
        self.objects
            .iter()
            .filter(|&&o| self.world.object(o).id.contains("Sliced"))
            .count()
    }

    /// Two target objects in one parent, and for a sliced task two slices.
    fn two_objects(&self, sliced: bool) -> GoalProgress {
        let best = self
            .parents
            .iter()
            .map(|&r| self.objects.iter().filter(|&&o| self.inside(o, r)).count())
            .max()
            .unwrap_or(0);
        let mut s = best.min(2);
        let mut ts = 2;
        if sliced {
            ts += 2;
            s += self.slices().min(2);
        }
        GoalProgress {
            satisfied: s,
            total: ts,
        }
    }

    /// A target object held, and a lamp of the toggle class on and in view.
    fn in_light(&self, params: &PddlParams) -> (usize, usize) {
        let world = self.world;
        let holding = world.agent.held.is_some_and(|h| self.objects.contains(&h));
        let lamps = matching(world, params.toggle_target.as_deref(), Role::Toggleable);
        let lit = lamps
            .iter()
            .any(|&l| world.object(l).state.on && is_visible(world, l));
        (usize::from(holding) + usize::from(lit), 2)
    }

    /// A target object placed, one in `changed` (cleaned, heated or cooled), and one both.
    fn changed_and_placed(&self, changed: &BTreeSet<ObjectHandle>) -> (usize, usize) {
        let placed = self.placed();
        let changed_any = self.objects.iter().any(|o| changed.contains(o));
        let both = self
            .objects
            .iter()
            .any(|o| changed.contains(o) && self.in_some_parent(*o));
        (
            usize::from(placed) + usize::from(changed_any) + usize::from(both),
            3,
        )
    }

    /// A target object in a movable container, a container in a parent, and one container
    /// holding a target object somewhere inside a parent.
    fn in_movable_receptacle(&self, params: &PddlParams) -> (usize, usize) {
        let world = self.world;
        let containers = matching(world, params.mrecep_target.as_deref(), Role::Pickupable);
        let object_in_container = self
            .objects
            .iter()
            .any(|&o| containers.iter().any(|&m| self.inside(o, m)));
        let container_in_parent = containers.iter().any(|&m| self.in_some_parent(m));
        let both = containers.iter().any(|&m| {
            self.objects.iter().any(|&o| self.inside(o, m))
                && world.ancestors(m).iter().any(|a| self.parents.contains(a))
        });
        (
            usize::from(object_in_container) + usize::from(container_in_parent) + usize::from(both),
            3,
        )
    }
}
