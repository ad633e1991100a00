//! Tasks sampled where they are solvable, and the expert that solves them: ALFRED's high-level
//! plan per task type, each subgoal expanded into low-level actions as alfred-facts.md §2.2 lists
//! them, with a shortest-path navigator to a pose from which the targets are visible.
//!
//! The expert runs on the world itself, so its trajectory is what the simulator accepted, and the
//! episode ends with the task's goal conditions checked.

use std::collections::{HashMap, VecDeque};

use hacr_types::{
    Action, LowAction, ObjectClass, PddlParams, Pose, SeededRng, SubgoalKind, TaskType,
    MOVABLE_RECEPTACLES,
};

use crate::goals::goal_progress;
use crate::procedural::{generate_room, RoomType};
use crate::visibility::{in_sight, is_visible};
use crate::world::{ObjectHandle, World, HORIZON_RANGE};
use hacr_types::ActionFailure;

/// An object a subgoal is about: a handle, or "a slice of" an object sliced earlier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// This object.
    Object(ObjectHandle),
    /// The first existing slice of this (sliced) object.
    SliceOf(ObjectHandle),
}

/// One step of a high-level plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subgoal {
    /// Walk and look until the target (and, for a sink, its faucet) is in view.
    Goto(Target),
    /// Pick the target up (opening and closing what it is in, if closed).
    Pickup(Target),
    /// Put the held object in or on the receptacle (opening and closing it, if closed).
    Put(Target),
    /// Slice the target with the held knife.
    Slice(Target),
    /// Rinse the held object in a sink basin under its faucet.
    Clean(Target),
    /// Heat the held object in a microwave.
    Heat(Target),
    /// Cool the held object in a fridge.
    Cool(Target),
    /// Switch the lamp on.
    Toggle(Target),
}

impl Subgoal {
    /// The subgoal type.
    pub fn kind(self) -> SubgoalKind {
        match self {
            Subgoal::Goto(_) => SubgoalKind::Goto,
            Subgoal::Pickup(_) => SubgoalKind::Pickup,
            Subgoal::Put(_) => SubgoalKind::Put,
            Subgoal::Slice(_) => SubgoalKind::Slice,
            Subgoal::Clean(_) => SubgoalKind::Clean,
            Subgoal::Heat(_) => SubgoalKind::Heat,
            Subgoal::Cool(_) => SubgoalKind::Cool,
            Subgoal::Toggle(_) => SubgoalKind::Toggle,
        }
    }
}

/// A task: its type, ALFRED's goal parameters, and the plan the expert follows.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// The task type.
    pub task_type: TaskType,
    /// `pddl_params`.
    pub params: PddlParams,
    /// The high-level plan.
    pub plan: Vec<Subgoal>,
}

/// What the expert did.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertTrajectory {
    /// Low-level actions with the index of the subgoal each belongs to.
    pub actions: Vec<(usize, Action)>,
    /// Whether the final state meets every goal condition.
    pub success: bool,
    /// Goal conditions met and in total.
    pub satisfied: usize,
    /// Goal conditions of the task.
    pub total: usize,
}

/// Why the expert could not finish.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExpertError {
    /// No reachable pose shows the target.
    #[error("subgoal {subgoal}: no reachable pose sees {target}")]
    Unreachable {
        /// Index of the subgoal.
        subgoal: usize,
        /// The object sought.
        target: String,
    },
    /// The simulator refused an action of the plan.
    #[error("subgoal {subgoal}: {action:?} failed: {failure}")]
    Refused {
        /// Index of the subgoal.
        subgoal: usize,
        /// The refused action.
        action: LowAction,
        /// Why.
        failure: ActionFailure,
    },
    /// A slice was asked for before anything was sliced.
    #[error("subgoal {subgoal}: no slice of {object}")]
    NoSlice {
        /// Index of the subgoal.
        subgoal: usize,
        /// The object that should have been sliced.
        object: String,
    },
}

fn class_of(world: &World, h: ObjectHandle) -> ObjectClass {
    world.object(h).class
}

fn named(world: &World, class: &str) -> Vec<ObjectHandle> {
    world
        .handles()
        .filter(|&h| class_of(world, h).name() == class)
        .collect()
}

/// Receptacles (furniture, not movables) that take `class`, other than `except`.
fn places_for(
    world: &World,
    class: ObjectClass,
    except: Option<ObjectHandle>,
) -> Vec<ObjectHandle> {
    world
        .handles()
        .filter(|&r| {
            let c = class_of(world, r);
            c.props().receptacle && !c.props().pickupable && c.accepts(class) && Some(r) != except
        })
        .collect()
}

fn choose<T: Copy>(rng: &mut SeededRng, items: &[T]) -> Option<T> {
    (!items.is_empty()).then(|| items[rng.below(items.len())])
}

/// Samples a task of `task_type` solvable in `world`, or `None` when the room lacks what it needs.
/// `sliced` asks for the sliced variant (a knife and a sliceable target needed).
pub fn sample_task(
    world: &World,
    task_type: TaskType,
    sliced: bool,
    rng: &mut SeededRng,
) -> Option<Task> {
    let pickupables: Vec<ObjectHandle> = world
        .handles()
        .filter(|&h| class_of(world, h).props().pickupable)
        .collect();
    let knife = if sliced {
        let knives: Vec<ObjectHandle> = pickupables
            .iter()
            .copied()
            .filter(|&h| class_of(world, h).name().contains("Knife"))
            .collect();
        Some(choose(rng, &knives)?)
    } else {
        None
    };
    let objects = task_objects(world, &pickupables, task_type, sliced, knife);
    let object = choose(rng, &objects)?;
    let o_class = class_of(world, object);
    // After slicing, what moves is a slice, of the slice class.
    let moved_class = if sliced {
        ObjectClass::from_name(&format!("{}Sliced", o_class.name())).ok()?
    } else {
        o_class
    };
    let mut params = PddlParams {
        object_target: Some(o_class.name().to_string()),
        object_sliced: sliced,
        ..PddlParams::default()
    };
    let moved = if sliced {
        Target::SliceOf(object)
    } else {
        Target::Object(object)
    };
    let mut plan = Vec::new();
    if let Some(k) = knife {
        plan.extend(slicing_steps(world, k, object, rng)?);
    }
    plan.extend([Subgoal::Goto(moved), Subgoal::Pickup(moved)]);
    let chosen = Chosen {
        world,
        pickupables: &pickupables,
        object,
        o_class,
        moved_class,
        knife,
        sliced,
    };
    plan.extend(chosen.task_steps(task_type, &mut params, rng)?);
    // A task already met at the start teaches nothing.
    if goal_progress(world, task_type, &params).success() {
        return None;
    }
    Some(Task {
        task_type,
        params,
        plan,
    })
}

/// The pickupables a task of `task_type` may be about: they take the task's state change, can
/// be sliced when `sliced`, are no container in a movable-receptacle task, and are not `knife`.
fn task_objects(
    world: &World,
    pickupables: &[ObjectHandle],
    task_type: TaskType,
    sliced: bool,
    knife: Option<ObjectHandle>,
) -> Vec<ObjectHandle> {
    let wants = |h: ObjectHandle| {
        let c = class_of(world, h);
        let p = c.props();
        let state_ok = match task_type {
            TaskType::PickCleanThenPlace => p.cleanable,
            TaskType::PickHeatThenPlace => p.heatable,
            TaskType::PickCoolThenPlace => p.coolable,
            _ => true,
        };
        let slice_ok = !sliced || p.sliceable && c.name() != "Egg";
        let not_container = task_type != TaskType::PickAndPlaceWithMovableRecep
            || !MOVABLE_RECEPTACLES.contains(&c.name());
        state_ok && slice_ok && not_container && Some(h) != knife
    };
    pickupables.iter().copied().filter(|&h| wants(h)).collect()
}

/// The plan's opening for a sliced task: fetch the knife, slice `object` and put the knife
/// down somewhere, before coming back for a slice; `None` when no place takes the knife.
fn slicing_steps(
    world: &World,
    knife: ObjectHandle,
    object: ObjectHandle,
    rng: &mut SeededRng,
) -> Option<[Subgoal; 6]> {
    let rest = choose(rng, &places_for(world, class_of(world, knife), None))?;
    Some([
        Subgoal::Goto(Target::Object(knife)),
        Subgoal::Pickup(Target::Object(knife)),
        Subgoal::Goto(Target::Object(object)),
        Subgoal::Slice(Target::Object(object)),
        Subgoal::Goto(Target::Object(rest)),
        Subgoal::Put(Target::Object(rest)),
    ])
}

/// What [`sample_task`] has chosen before the steps that depend on the task type.
struct Chosen<'a> {
    world: &'a World,
    pickupables: &'a [ObjectHandle],
    /// The task's object (the whole one, for a sliced task).
    object: ObjectHandle,
    o_class: ObjectClass,
    /// The class of what is carried: a slice's for a sliced task.
    moved_class: ObjectClass,
    knife: Option<ObjectHandle>,
    sliced: bool,
}

impl Chosen<'_> {
    /// The plan's steps after the object is picked up, with the goal parameters they name set
    /// in `params`; `None` when the room cannot host them.
    fn task_steps(
        &self,
        task_type: TaskType,
        params: &mut PddlParams,
        rng: &mut SeededRng,
    ) -> Option<Vec<Subgoal>> {
        match task_type {
            TaskType::PickAndPlaceSimple => {
                let r = self.receptacle(self.moved_class, rng)?;
                params.parent_target = Some(class_of(self.world, r).name().to_string());
                Some(vec![
                    Subgoal::Goto(Target::Object(r)),
                    Subgoal::Put(Target::Object(r)),
                ])
            }
            TaskType::PickTwoObjAndPlace => self.two_objects_steps(params, rng),
            TaskType::LookAtObjInLight => self.light_steps(params, rng),
            TaskType::PickCleanThenPlace
            | TaskType::PickHeatThenPlace
            | TaskType::PickCoolThenPlace => self.state_change_steps(task_type, params, rng),
            TaskType::PickAndPlaceWithMovableRecep => self.movable_receptacle_steps(params, rng),
        }
    }

    /// A receptacle that takes `class`, other than where the object starts.
    fn receptacle(&self, class: ObjectClass, rng: &mut SeededRng) -> Option<ObjectHandle> {
        let parent = self.world.object(self.object).parent;
        choose(rng, &places_for(self.world, class, parent))
    }

    /// Put the object down, then fetch a second one of its class and put it beside the first.
    fn two_objects_steps(
        &self,
        params: &mut PddlParams,
        rng: &mut SeededRng,
    ) -> Option<Vec<Subgoal>> {
        if self.sliced {
            return None;
        }
        let twins: Vec<ObjectHandle> = self
            .pickupables
            .iter()
            .copied()
            .filter(|&h| h != self.object && class_of(self.world, h) == self.o_class)
            .collect();
        let second = choose(rng, &twins)?;
        let r = self.receptacle(self.o_class, rng)?;
        params.parent_target = Some(class_of(self.world, r).name().to_string());
        Some(vec![
            Subgoal::Goto(Target::Object(r)),
            Subgoal::Put(Target::Object(r)),
            Subgoal::Goto(Target::Object(second)),
            Subgoal::Pickup(Target::Object(second)),
            Subgoal::Goto(Target::Object(r)),
            Subgoal::Put(Target::Object(r)),
        ])
    }

    /// Walk to a lamp that is off and switch it on.
    fn light_steps(&self, params: &mut PddlParams, rng: &mut SeededRng) -> Option<Vec<Subgoal>> {
        if self.sliced {
            return None;
        }
        let world = self.world;
        let lamps: Vec<ObjectHandle> = world
            .handles()
            .filter(|&h| {
                let n = class_of(world, h).name();
                (n == "DeskLamp" || n == "FloorLamp") && !world.object(h).state.on
            })
            .collect();
        let lamp = choose(rng, &lamps)?;
        params.toggle_target = Some(class_of(world, lamp).name().to_string());
        Some(vec![
            Subgoal::Goto(Target::Object(lamp)),
            Subgoal::Toggle(Target::Object(lamp)),
        ])
    }

    /// Clean, heat or cool the object in its appliance, then put it down.
    fn state_change_steps(
        &self,
        task_type: TaskType,
        params: &mut PddlParams,
        rng: &mut SeededRng,
    ) -> Option<Vec<Subgoal>> {
        let (appliance, step): (&str, fn(Target) -> Subgoal) = match task_type {
            TaskType::PickCleanThenPlace => ("SinkBasin", Subgoal::Clean),
            TaskType::PickHeatThenPlace => ("Microwave", Subgoal::Heat),
            _ => ("Fridge", Subgoal::Cool),
        };
        let a = choose(rng, &named(self.world, appliance))?;
        if appliance == "SinkBasin" && named(self.world, "Faucet").is_empty() {
            return None;
        }
        let r = self.receptacle(self.moved_class, rng)?;
        params.parent_target = Some(class_of(self.world, r).name().to_string());
        Some(vec![
            Subgoal::Goto(Target::Object(a)),
            step(Target::Object(a)),
            Subgoal::Goto(Target::Object(r)),
            Subgoal::Put(Target::Object(r)),
        ])
    }

    /// Put the object in an empty movable container, then carry the container to a receptacle.
    fn movable_receptacle_steps(
        &self,
        params: &mut PddlParams,
        rng: &mut SeededRng,
    ) -> Option<Vec<Subgoal>> {
        let world = self.world;
        let containers: Vec<ObjectHandle> = self
            .pickupables
            .iter()
            .copied()
            .filter(|&m| {
                let c = class_of(world, m);
                MOVABLE_RECEPTACLES.contains(&c.name())
                    && c.accepts(self.moved_class)
                    && world.object(m).contents.is_empty()
                    && Some(m) != self.knife
            })
            .collect();
        let m = choose(rng, &containers)?;
        let r = self.receptacle(class_of(world, m), rng)?;
        if world.object(m).parent == Some(r) {
            return None;
        }
        params.mrecep_target = Some(class_of(world, m).name().to_string());
        params.parent_target = Some(class_of(world, r).name().to_string());
        Some(vec![
            Subgoal::Goto(Target::Object(m)),
            Subgoal::Put(Target::Object(m)),
            Subgoal::Pickup(Target::Object(m)),
            Subgoal::Goto(Target::Object(r)),
            Subgoal::Put(Target::Object(r)),
        ])
    }
}

/// Runs the expert on `world` (changing it) and returns its trajectory.
pub fn run_expert(world: &mut World, task: &Task) -> Result<ExpertTrajectory, ExpertError> {
    let mut actions = Vec::new();
    for (i, &subgoal) in task.plan.iter().enumerate() {
        expand(world, i, subgoal, &mut actions)?;
    }
    let progress = goal_progress(world, task.task_type, &task.params);
    Ok(ExpertTrajectory {
        actions,
        success: progress.success(),
        satisfied: progress.satisfied,
        total: progress.total,
    })
}

/// Every existing slice of `h`, in id order.
fn slices_of(world: &World, h: ObjectHandle) -> Vec<ObjectHandle> {
    let prefix = format!("{}|", world.object(h).id);
    world
        .handles()
        .filter(|&s| world.object(s).id.starts_with(&prefix))
        .collect()
}

/// The object a target names now: for a slice, one in view if there is one, else the first.
fn resolve(world: &World, subgoal: usize, target: Target) -> Result<ObjectHandle, ExpertError> {
    match target {
        Target::Object(h) => Ok(h),
        Target::SliceOf(h) => {
            let slices = slices_of(world, h);
            slices
                .iter()
                .copied()
                .find(|&s| is_visible(world, s))
                .or_else(|| slices.first().copied())
                .ok_or_else(|| ExpertError::NoSlice {
                    subgoal,
                    object: world.object(h).id.clone(),
                })
        }
    }
}

/// Performs one action of subgoal `i`, recording it.
fn act(
    world: &mut World,
    i: usize,
    action: Action,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    world
        .step(&action)
        .map_err(|failure| ExpertError::Refused {
            subgoal: i,
            action: action.kind,
            failure,
        })?;
    out.push((i, action));
    Ok(())
}

fn on(world: &World, kind: LowAction, h: ObjectHandle) -> Action {
    Action::on_object(kind, world.object(h).id.clone())
}

/// Heat or cool the held object: the appliance actions `before` (ending with the door open),
/// then take the object out and close the door, stepping to where both show if needed.
fn appliance_cycle(
    world: &mut World,
    i: usize,
    appliance: ObjectHandle,
    before: &[LowAction],
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let held = world.agent.held;
    for &kind in before {
        act(world, i, on(world, kind, appliance), out)?;
    }
    if let Some(h) = held {
        see(world, i, &[h, appliance], out)?;
        act(world, i, on(world, LowAction::Pickup, h), out)?;
    }
    see(world, i, &[appliance], out)?;
    act(world, i, on(world, LowAction::Close, appliance), out)
}

/// One interaction with `h`, opening (and afterwards closing) a closed receptacle that holds it
/// and stepping to where it shows if it is out of view.
fn interact(
    world: &mut World,
    i: usize,
    kind: LowAction,
    h: ObjectHandle,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let container = closed_container(world, h);
    if let Some(c) = container {
        act(world, i, on(world, LowAction::Open, c), out)?;
    }
    let mut needed = vec![h];
    needed.extend(container);
    see(world, i, &needed, out)?;
    act(world, i, on(world, kind, h), out)?;
    if let Some(c) = container {
        see(world, i, &[c], out)?;
        act(world, i, on(world, LowAction::Close, c), out)?;
    }
    Ok(())
}

/// Moves and looks, as few actions as possible, until every object in `needed` is visible.
fn see(
    world: &mut World,
    i: usize,
    needed: &[ObjectHandle],
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    if needed.iter().all(|&h| is_visible(world, h)) {
        return Ok(());
    }
    let path = navigate(world, needed, None, false).ok_or_else(|| ExpertError::Unreachable {
        subgoal: i,
        target: world.object(needed[0]).id.clone(),
    })?;
    for kind in path {
        act(world, i, Action::plain(kind), out)?;
    }
    Ok(())
}

/// The closed openable holding `h`, if any.
fn closed_container(world: &World, h: ObjectHandle) -> Option<ObjectHandle> {
    world.ancestors(h).into_iter().find(|&a| {
        let o = world.object(a);
        o.class.props().openable && !o.state.open
    })
}

/// Expands subgoal `i` into low-level actions, performing and recording each.
fn expand(
    world: &mut World,
    i: usize,
    subgoal: Subgoal,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    use LowAction::*;
    match subgoal {
        Subgoal::Goto(Target::SliceOf(whole)) => goto_slice(world, i, whole, out)?,
        Subgoal::Goto(target) => {
            let h = resolve(world, i, target)?;
            goto_object(world, i, h, out)?;
        }
        Subgoal::Pickup(target) => {
            let h = resolve(world, i, target)?;
            interact(world, i, Pickup, h, out)?;
        }
        Subgoal::Put(target) => {
            let r = resolve(world, i, target)?;
            put_into(world, i, r, out)?;
        }
        Subgoal::Slice(target) => {
            let h = resolve(world, i, target)?;
            interact(world, i, Slice, h, out)?;
        }
        Subgoal::Clean(target) => {
            let basin = resolve(world, i, target)?;
            clean_in(world, i, basin, out)?;
        }
        Subgoal::Heat(target) => {
            let microwave = resolve(world, i, target)?;
            let steps = [Open, Put, Close, ToggleOn, ToggleOff, Open];
            appliance_cycle(world, i, microwave, &steps, out)?;
        }
        Subgoal::Cool(target) => {
            let fridge = resolve(world, i, target)?;
            appliance_cycle(world, i, fridge, &[Open, Put, Close, Open], out)?;
        }
        Subgoal::Toggle(target) => {
            let h = resolve(world, i, target)?;
            act(world, i, on(world, ToggleOn, h), out)?;
        }
    }
    Ok(())
}

/// Performs the navigation actions of `path` for subgoal `i`, recording each.
fn walk(
    world: &mut World,
    i: usize,
    path: Vec<LowAction>,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    for kind in path {
        act(world, i, Action::plain(kind), out)?;
    }
    Ok(())
}

/// Walks to whichever slice of `whole` some pose shows, trying them in turn.
fn goto_slice(
    world: &mut World,
    i: usize,
    whole: ObjectHandle,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let slices = slices_of(world, whole);
    let path = slices
        .iter()
        .find_map(|&s| {
            let container = closed_container(world, s);
            let mut needed = vec![s];
            needed.extend(container);
            navigate(world, &needed, container, true)
        })
        .ok_or_else(|| ExpertError::Unreachable {
            subgoal: i,
            target: format!("a slice of {}", world.object(whole).id),
        })?;
    walk(world, i, path, out)
}

/// Walks to a pose that shows `h` (and, for a sink basin, its faucet).
fn goto_object(
    world: &mut World,
    i: usize,
    h: ObjectHandle,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let mut needed = vec![h];
    // Inside a closed receptacle: look for a pose that shows the receptacle and would
    // show the object once it is opened.
    let container = closed_container(world, h);
    needed.extend(container);
    if world.object(h).class.name() == "SinkBasin" {
        let at = world.object(h).position;
        needed.extend(world.nearest(at, named(world, "Faucet")));
    }
    let path =
        navigate(world, &needed, container, true).ok_or_else(|| ExpertError::Unreachable {
            subgoal: i,
            target: world.object(h).id.clone(),
        })?;
    walk(world, i, path, out)
}

/// Puts the held object in or on `r`, opening and afterwards closing `r` if it is closed.
fn put_into(
    world: &mut World,
    i: usize,
    r: ObjectHandle,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let o = world.object(r);
    if o.class.props().openable && !o.state.open {
        act(world, i, on(world, LowAction::Open, r), out)?;
        interact(world, i, LowAction::Put, r, out)?;
        see(world, i, &[r], out)?;
        act(world, i, on(world, LowAction::Close, r), out)?;
    } else {
        interact(world, i, LowAction::Put, r, out)?;
    }
    Ok(())
}

/// Rinses the held object in `basin`: put it in, run the nearest faucet, take it back.
fn clean_in(
    world: &mut World,
    i: usize,
    basin: ObjectHandle,
    out: &mut Vec<(usize, Action)>,
) -> Result<(), ExpertError> {
    let held = world.agent.held;
    act(world, i, on(world, LowAction::Put, basin), out)?;
    let at = world.object(basin).position;
    let faucet =
        world
            .nearest(at, named(world, "Faucet"))
            .ok_or_else(|| ExpertError::Unreachable {
                subgoal: i,
                target: "Faucet".into(),
            })?;
    see(world, i, &[faucet, basin], out)?;
    act(world, i, on(world, LowAction::ToggleOn, faucet), out)?;
    act(world, i, on(world, LowAction::ToggleOff, faucet), out)?;
    if let Some(h) = held {
        interact(world, i, LowAction::Pickup, h, out)?;
    }
    Ok(())
}

/// The shortest action sequence (MoveAhead, turns, looks) to a pose from which every object in
/// `needed` is visible; with `container`, visibility is judged as if it were open. With
/// `at_least_one`, the current pose does not count, so a navigation subgoal always owns an
/// action (ALFRED's rule for every subgoal but NoOp).
fn navigate(
    world: &mut World,
    needed: &[ObjectHandle],
    container: Option<ObjectHandle>,
    at_least_one: bool,
) -> Option<Vec<LowAction>> {
    let start = world.agent.pose;
    if let Some(c) = container {
        world.object_mut(c).state.open = true;
    }
    // The held object moves with the camera and may hide a target, so it is carried along; the
    // positions of it and what it holds are restored exactly afterwards.
    let mut carried = Vec::new();
    if let Some(h) = world.agent.held {
        let mut stack = vec![h];
        while let Some(x) = stack.pop() {
            carried.push((x, world.object(x).position));
            stack.extend(world.object(x).contents.iter().copied());
        }
    }
    // The cheap geometric test screens poses; the rendered one confirms.
    let sees = |world: &mut World, pose: Pose| {
        world.agent.pose = pose;
        if !needed.iter().all(|&h| in_sight(world, h)) {
            return false;
        }
        world.carry_held();
        needed.iter().all(|&h| is_visible(world, h))
    };
    let mut parent: HashMap<Pose, (Pose, LowAction)> = HashMap::new();
    let mut queue = VecDeque::from([start]);
    let mut found = None;
    let mut visited = std::collections::HashSet::from([start]);
    while let Some(pose) = queue.pop_front() {
        if (pose != start || !at_least_one) && sees(world, pose) {
            found = Some(pose);
            break;
        }
        for kind in LowAction::NAVIGATION {
            let next = pose.after(kind);
            let ok = match kind {
                LowAction::MoveAhead => world.grid.is_free(next.gx, next.gz),
                LowAction::LookUp | LowAction::LookDown => {
                    (HORIZON_RANGE.0..=HORIZON_RANGE.1).contains(&next.horizon)
                }
                _ => true,
            };
            if ok && visited.insert(next) {
                parent.insert(next, (pose, kind));
                queue.push_back(next);
            }
        }
    }
    world.agent.pose = start;
    for (x, at) in carried {
        world.object_mut(x).position = at;
    }
    if let Some(c) = container {
        world.object_mut(c).state.open = false;
    }
    let mut pose = found?;
    let mut path = Vec::new();
    while pose != start {
        let (prev, kind) = parent[&pose];
        path.push(kind);
        pose = prev;
    }
    path.reverse();
    Some(path)
}

/// One episode of a procedural series: the room and the task, before the expert runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralEpisode {
    /// The room type.
    pub room: RoomType,
    /// The seed the room was generated from.
    pub room_seed: u64,
    /// The starting state.
    pub world: World,
    /// The task.
    pub task: Task,
}

/// Room types that can host a task type, in order of preference.
fn hosts(task_type: TaskType) -> &'static [RoomType] {
    use RoomType::*;
    match task_type {
        TaskType::PickHeatThenPlace | TaskType::PickCoolThenPlace => &[Kitchen],
        TaskType::PickCleanThenPlace => &[Kitchen, Bathroom],
        TaskType::LookAtObjInLight => &[LivingRoom, Bedroom],
        _ => &[Kitchen, LivingRoom, Bedroom, Bathroom],
    }
}

/// The `index`-th episode of the series `seed`: task types take turns, each in a room type that
/// can host it; about a quarter of the kitchen tasks that allow it are sliced variants. Returns
/// `None` if 50 rooms in a row could not host the task (never seen in practice).
pub fn procedural_episode(seed: u64, index: usize) -> Option<ProceduralEpisode> {
    let task_type = TaskType::ALL[index % TaskType::ALL.len()];
    let mut rng = SeededRng::derive(seed, index as u64);
    let rooms = hosts(task_type);
    for _ in 0..50 {
        let room = rooms[rng.below(rooms.len())];
        let room_seed = rng.next_u64();
        let world = generate_room(room, room_seed).world;
        let sliced = room == RoomType::Kitchen
            && !matches!(
                task_type,
                TaskType::LookAtObjInLight | TaskType::PickTwoObjAndPlace
            )
            && rng.below(4) == 0;
        if let Some(task) = sample_task(&world, task_type, sliced, &mut rng) {
            return Some(ProceduralEpisode {
                room,
                room_seed,
                world,
                task,
            });
        }
    }
    None
}
