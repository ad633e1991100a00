//! Goal conditions of each task type on hand-built final states (alfred-facts.md §5).

use hacr_sim::{goal_progress, World};
use hacr_types::GoalProgress;
use hacr_types::{PddlParams, TaskType};

use crate::fixtures::{add, add_on, room};

fn params(object: &str, parent: &str) -> PddlParams {
    PddlParams {
        object_target: Some(object.to_string()),
        parent_target: (!parent.is_empty()).then(|| parent.to_string()),
        ..PddlParams::default()
    }
}

fn progress(world: &World, task: TaskType, p: &PddlParams) -> (usize, usize) {
    let GoalProgress { satisfied, total } = goal_progress(world, task, p);
    (satisfied, total)
}

#[test]
fn pick_and_place_simple_counts_the_object_in_the_parent() {
    let mut world = room();
    let table = add(&mut world, "DiningTable", [0.0, 0.4, 0.5], [0.4, 0.4, 0.3]);
    let shelf = add(&mut world, "Shelf", [1.0, 0.4, 0.5], [0.3, 0.4, 0.2]);
    let p = params("Pencil", "Shelf");
    let pencil = add_on(&mut world, "Pencil", table, 0.0);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (0, 1));
    world.place(pencil, shelf);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (1, 1));
    // The substring quirk: a Pencil satisfies a Pen target.
    assert_eq!(
        progress(
            &world,
            TaskType::PickAndPlaceSimple,
            &params("Pen", "Shelf")
        ),
        (1, 1)
    );
    // A Pen does not satisfy a Pencil target.
    world.place(pencil, table);
    add_on(&mut world, "Pen", shelf, 0.0);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (0, 1));
}

#[test]
fn pick_and_place_simple_sliced_adds_the_slice_bonus() {
    let mut world = room();
    let counter = add(&mut world, "CounterTop", [0.0, 0.45, 0.5], [0.4, 0.45, 0.2]);
    let fridge = add(&mut world, "Fridge", [1.0, 0.9, 0.5], [0.3, 0.9, 0.3]);
    let mut p = params("Apple", "Fridge");
    p.object_sliced = true;
    add_on(&mut world, "Apple", counter, 0.0);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (0, 2));
    let slice = world.add_object(
        "Apple|+00.00|+00.95|+00.50|AppleSliced_1",
        hacr_types::ObjectClass::from_name("AppleSliced").unwrap(),
        [0.0, 0.95, 0.5],
        [0.02, 0.05, 0.05],
    );
    world.place(slice, counter);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (1, 2));
    world.place(slice, fridge);
    assert_eq!(progress(&world, TaskType::PickAndPlaceSimple, &p), (2, 2));
}

#[test]
fn pick_two_needs_both_in_one_receptacle() {
    let mut world = room();
    let a = add(&mut world, "Drawer", [0.0, 0.4, 0.5], [0.2, 0.1, 0.2]);
    let b = add(&mut world, "Drawer", [0.6, 0.4, 0.5], [0.2, 0.1, 0.2]);
    let p = params("CellPhone", "Drawer");
    let one = add_on(&mut world, "CellPhone", a, -0.05);
    let two = add_on(&mut world, "CellPhone", b, 0.05);
    assert_eq!(progress(&world, TaskType::PickTwoObjAndPlace, &p), (1, 2));
    world.place(two, a);
    assert_eq!(progress(&world, TaskType::PickTwoObjAndPlace, &p), (2, 2));
    // A third one in the same drawer still counts 2.
    add_on(&mut world, "CellPhone", a, 0.1);
    assert_eq!(progress(&world, TaskType::PickTwoObjAndPlace, &p), (2, 2));
    world.take_out(one);
    assert_eq!(progress(&world, TaskType::PickTwoObjAndPlace, &p), (2, 2));
}

#[test]
fn look_at_needs_the_object_in_hand_and_a_lit_visible_lamp() {
    let mut world = room();
    let desk = add(&mut world, "Desk", [0.0, 0.4, 0.5], [0.4, 0.4, 0.2]);
    let lamp = add_on(&mut world, "DeskLamp", desk, 0.1);
    let clock = add_on(&mut world, "AlarmClock", desk, -0.1);
    let mut p = params("AlarmClock", "");
    p.toggle_target = Some("DeskLamp".into());
    assert_eq!(progress(&world, TaskType::LookAtObjInLight, &p), (0, 2));
    world.take_out(clock);
    world.agent.held = Some(clock);
    assert_eq!(progress(&world, TaskType::LookAtObjInLight, &p), (1, 2));
    world.objects[lamp.index()].state.on = true;
    assert_eq!(progress(&world, TaskType::LookAtObjInLight, &p), (2, 2));
    // Turned away, the lamp is not visible: the condition fails again.
    world.agent.pose.rotation = 180;
    assert_eq!(progress(&world, TaskType::LookAtObjInLight, &p), (1, 2));
}

/// Clean, heat and cool: the state change and the placement must hold for one object.
fn state_change_then_place(task: TaskType) {
    let mut world = room();
    let counter = add(&mut world, "CounterTop", [0.0, 0.45, 0.5], [0.4, 0.45, 0.2]);
    let table = add(&mut world, "DiningTable", [1.0, 0.4, 0.5], [0.4, 0.4, 0.3]);
    let p = params("Mug", "DiningTable");
    let changed = add_on(&mut world, "Mug", counter, -0.1);
    let other = add_on(&mut world, "Mug", counter, 0.1);
    assert_eq!(progress(&world, task, &p), (0, 3), "{task:?}");
    match task {
        TaskType::PickCleanThenPlace => world.cleaned.insert(changed),
        TaskType::PickHeatThenPlace => world.heated.insert(changed),
        _ => world.cooled.insert(changed),
    };
    assert_eq!(progress(&world, task, &p), (1, 3), "{task:?}");
    // The other mug on the table: placed and changed, but not the same mug.
    world.place(other, table);
    assert_eq!(progress(&world, task, &p), (2, 3), "{task:?}");
    world.place(changed, table);
    assert_eq!(progress(&world, task, &p), (3, 3), "{task:?}");
}

#[test]
fn clean_needs_a_cleaned_object_in_the_parent() {
    state_change_then_place(TaskType::PickCleanThenPlace);
}

#[test]
fn heat_needs_a_heated_object_in_the_parent() {
    state_change_then_place(TaskType::PickHeatThenPlace);
}

#[test]
fn cool_needs_a_cooled_object_in_the_parent() {
    state_change_then_place(TaskType::PickCoolThenPlace);
}

#[test]
fn heat_sliced_adds_the_slice_bonus_to_three_conditions() {
    let mut world = room();
    let counter = add(&mut world, "CounterTop", [0.0, 0.45, 0.5], [0.4, 0.45, 0.2]);
    let mut p = params("Potato", "CounterTop");
    p.object_sliced = true;
    // A whole potato counts for nothing: the target class is PotatoSliced.
    let potato = add_on(&mut world, "Potato", counter, 0.0);
    world.heated.insert(potato);
    assert_eq!(progress(&world, TaskType::PickHeatThenPlace, &p), (0, 4));
}

#[test]
fn movable_recep_needs_the_object_in_a_container_in_the_parent() {
    let mut world = room();
    let counter = add(&mut world, "CounterTop", [0.0, 0.45, 0.5], [0.4, 0.45, 0.2]);
    let table = add(&mut world, "DiningTable", [1.0, 0.4, 0.5], [0.4, 0.4, 0.3]);
    let mut p = params("Pencil", "DiningTable");
    p.mrecep_target = Some("Mug".into());
    let mug = add_on(&mut world, "Mug", counter, 0.0);
    let pencil = add_on(&mut world, "Pencil", counter, 0.2);
    let task = TaskType::PickAndPlaceWithMovableRecep;
    assert_eq!(progress(&world, task, &p), (0, 3));
    world.place(pencil, mug);
    assert_eq!(progress(&world, task, &p), (1, 3));
    world.place(mug, table);
    assert_eq!(progress(&world, task, &p), (3, 3));
    // The Pot quirk: a Potato is a "Pot" container.
    let mut pot = p.clone();
    pot.mrecep_target = Some("Pot".into());
    let potato = add_on(&mut world, "Potato", table, -0.2);
    assert_eq!(
        progress(&world, task, &pot),
        (1, 3),
        "the potato is on the table"
    );
    let _ = potato;
}
