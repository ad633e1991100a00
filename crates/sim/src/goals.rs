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
    let objects = matching(world, target.as_deref(), Role::Pickupable);
    let parents = matching(world, params.parent_target.as_deref(), Role::Receptacle);
    let inside = |o: ObjectHandle, r: ObjectHandle| world.object(r).contents.contains(&o);
    let in_some_parent = |o: ObjectHandle| parents.iter().any(|&r| inside(o, r));
    // The slice bonus: one more condition, met when a slice of the target exists.
    let slice_bonus = usize::from(
        sliced
            && objects
                .iter()
                .any(|&o| world.object(o).id.contains("Sliced")),
    );
    let (mut satisfied, mut total) = match task_type {
        TaskType::PickAndPlaceSimple => {
            (usize::from(objects.iter().any(|&o| in_some_parent(o))), 1)
        }
        TaskType::PickTwoObjAndPlace => {
            let best = parents
                .iter()
                .map(|&r| objects.iter().filter(|&&o| inside(o, r)).count())
                .max()
                .unwrap_or(0);
            let mut s = best.min(2);
            let mut ts = 2;
            if sliced {
                ts += 2;
                let slices = objects
                    .iter()
                    .filter(|&&o| world.object(o).id.contains("Sliced"))
                    .count();
                s += slices.min(2);
            }
            // The generic slice bonus below does not apply to this type.
            return GoalProgress {
                satisfied: s,
                total: ts,
            };
        }
        TaskType::LookAtObjInLight => {
            let holding = world.agent.held.is_some_and(|h| objects.contains(&h));
            let lamps = matching(world, params.toggle_target.as_deref(), Role::Toggleable);
            let lit = lamps
                .iter()
                .any(|&l| world.object(l).state.on && is_visible(world, l));
            (usize::from(holding) + usize::from(lit), 2)
        }
        TaskType::PickCleanThenPlace
        | TaskType::PickHeatThenPlace
        | TaskType::PickCoolThenPlace => {
            let set = match task_type {
                TaskType::PickCleanThenPlace => &world.cleaned,
                TaskType::PickHeatThenPlace => &world.heated,
                _ => &world.cooled,
            };
            let placed = objects.iter().any(|&o| in_some_parent(o));
            let changed = objects.iter().any(|o| set.contains(o));
            let both = objects
                .iter()
                .any(|o| set.contains(o) && in_some_parent(*o));
            (
                usize::from(placed) + usize::from(changed) + usize::from(both),
                3,
            )
        }
        TaskType::PickAndPlaceWithMovableRecep => {
            let containers = matching(world, params.mrecep_target.as_deref(), Role::Pickupable);
            let object_in_container = objects
                .iter()
                .any(|&o| containers.iter().any(|&m| inside(o, m)));
            let container_in_parent = containers.iter().any(|&m| in_some_parent(m));
            let both = containers.iter().any(|&m| {
                objects.iter().any(|&o| inside(o, m))
                    && world.ancestors(m).iter().any(|a| parents.contains(a))
            });
            (
                usize::from(object_in_container)
                    + usize::from(container_in_parent)
                    + usize::from(both),
                3,
            )
        }
    };
    if sliced {
        total += 1;
        satisfied += slice_bonus;
    }
    GoalProgress { satisfied, total }
}
