//! ALFRED's action rules: what succeeds, what fails with which reason, and that a failure
//! changes nothing.

use hacr_sim::{is_visible, Cell, World};
use hacr_types::{Action, ActionFailure, LowAction, Mask};

use crate::fixtures::{add, add_on, face, kitchen, room};

fn act(world: &mut World, kind: LowAction, id: &str) -> Result<(), ActionFailure> {
    world.step(&Action::on_object(kind, id))
}

fn id(world: &World, h: hacr_sim::ObjectHandle) -> String {
    world.object(h).id.clone()
}

/// Runs an action that must fail and checks that the world did not change.
fn fails(world: &mut World, action: Action) -> ActionFailure {
    let before = world.clone();
    let failure = world.step(&action).expect_err("the action should fail");
    assert_eq!(
        *world, before,
        "a failed {:?} changed the world",
        action.kind
    );
    failure
}

#[test]
fn navigation_moves_turns_and_looks_within_limits() {
    let mut world = room();
    world.grid.set(0, 2, Cell::Obstacle { height: 1.0 });
    world.step(&Action::plain(LowAction::MoveAhead)).unwrap();
    assert_eq!((world.agent.pose.gx, world.agent.pose.gz), (0, 1));
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::MoveAhead)),
        ActionFailure::Blocked
    );
    world.step(&Action::plain(LowAction::RotateRight)).unwrap();
    assert_eq!(world.agent.pose.rotation, 90);
    world.step(&Action::plain(LowAction::RotateLeft)).unwrap();
    world.step(&Action::plain(LowAction::RotateLeft)).unwrap();
    assert_eq!(world.agent.pose.rotation, 270);
    // Horizon 30: two LookDown reach 60, a third fails; LookUp goes to -30 and no further.
    world.step(&Action::plain(LowAction::LookDown)).unwrap();
    world.step(&Action::plain(LowAction::LookDown)).unwrap();
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::LookDown)),
        ActionFailure::HorizonLimit
    );
    for _ in 0..6 {
        world.step(&Action::plain(LowAction::LookUp)).unwrap();
    }
    assert_eq!(world.agent.pose.horizon, -30);
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::LookUp)),
        ActionFailure::HorizonLimit
    );
    // The edge of the grid is a wall.
    world.agent.pose = hacr_types::Pose {
        gx: 4,
        gz: 0,
        rotation: 90,
        horizon: 0,
    };
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::MoveAhead)),
        ActionFailure::Blocked
    );
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::Stop)),
        ActionFailure::Stop
    );
}

#[test]
fn pickup_and_put_follow_the_receptacle_table() {
    let (mut world, k) = kitchen();
    let (apple, mug, counter) = (
        id(&world, k.apple),
        id(&world, k.mug),
        id(&world, k.counter),
    );
    act(&mut world, LowAction::Pickup, &apple).unwrap();
    assert_eq!(world.agent.held, Some(k.apple));
    assert!(!world.object(k.counter).contents.contains(&k.apple));
    assert_eq!(
        fails(&mut world, Action::on_object(LowAction::Pickup, &mug)),
        ActionFailure::HandFull
    );
    // ALFRED puts with forceAction, which skips AI2-THOR's placement table: an apple goes in a
    // mug although VAL_RECEPTACLE_OBJECTS does not list it.
    act(&mut world, LowAction::Put, &mug).unwrap();
    assert_eq!(world.object(k.apple).parent, Some(k.mug));
    act(&mut world, LowAction::Pickup, &apple).unwrap();
    act(&mut world, LowAction::Put, &counter).unwrap();
    assert_eq!(world.agent.held, None);
    assert_eq!(world.object(k.apple).parent, Some(k.counter));
    assert_eq!(
        fails(&mut world, Action::on_object(LowAction::Put, &counter)),
        ActionFailure::HandEmpty
    );
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Pickup, &counter)),
        ActionFailure::NotPickupable(_)
    ));
    assert!(matches!(
        fails(
            &mut world,
            Action::on_object(LowAction::Pickup, "Nothing|+0|+0|+0")
        ),
        ActionFailure::UnknownObject(_)
    ));
    world.check_invariants().unwrap();
}

#[test]
fn closed_openables_hide_their_contents_and_refuse_puts() {
    let (mut world, k) = kitchen();
    let (apple, fridge) = (id(&world, k.apple), id(&world, k.fridge));
    act(&mut world, LowAction::Pickup, &apple).unwrap();
    face(&mut world, 270);
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Put, &fridge)),
        ActionFailure::ReceptacleClosed(_)
    ));
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Close, &fridge)),
        ActionFailure::AlreadyClosed(_)
    ));
    act(&mut world, LowAction::Open, &fridge).unwrap();
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Open, &fridge)),
        ActionFailure::AlreadyOpen(_)
    ));
    act(&mut world, LowAction::Put, &fridge).unwrap();
    assert!(is_visible(&world, k.apple));
    act(&mut world, LowAction::Close, &fridge).unwrap();
    assert!(!is_visible(&world, k.apple), "inside a closed fridge");
    assert!(
        world.cooled.contains(&k.apple),
        "closing the fridge cools what is inside"
    );
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Pickup, &apple)),
        ActionFailure::NotVisible(_)
    ));
    let knife = id(&world, k.knife);
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Open, &knife)),
        ActionFailure::NotVisible(_) | ActionFailure::NotOpenable(_)
    ));
}

#[test]
fn the_microwave_heats_only_when_switched_on() {
    let (mut world, k) = kitchen();
    let (mug, microwave) = (id(&world, k.mug), id(&world, k.microwave));
    act(&mut world, LowAction::Pickup, &mug).unwrap();
    act(&mut world, LowAction::Open, &microwave).unwrap();
    act(&mut world, LowAction::Put, &microwave).unwrap();
    act(&mut world, LowAction::Close, &microwave).unwrap();
    assert!(world.heated.is_empty());
    act(&mut world, LowAction::ToggleOn, &microwave).unwrap();
    assert!(world.heated.contains(&k.mug));
    assert!(matches!(
        fails(
            &mut world,
            Action::on_object(LowAction::ToggleOn, &microwave)
        ),
        ActionFailure::AlreadyOn(_)
    ));
    act(&mut world, LowAction::ToggleOff, &microwave).unwrap();
    assert!(matches!(
        fails(
            &mut world,
            Action::on_object(LowAction::ToggleOff, &microwave)
        ),
        ActionFailure::AlreadyOff(_)
    ));
}

#[test]
fn the_faucet_cleans_what_lies_in_the_visible_basin() {
    let (mut world, k) = kitchen();
    let (mug, basin, faucet) = (id(&world, k.mug), id(&world, k.basin), id(&world, k.faucet));
    world.objects[k.mug.index()].state.dirty = true;
    act(&mut world, LowAction::Pickup, &mug).unwrap();
    face(&mut world, 90);
    act(&mut world, LowAction::Put, &basin).unwrap();
    act(&mut world, LowAction::ToggleOn, &faucet).unwrap();
    assert!(world.cleaned.contains(&k.mug));
    assert!(!world.object(k.mug).state.dirty);
    // With no sink basin in view the faucet refuses and stays off.
    let mut world = room();
    let faucet = add(&mut world, "Faucet", [0.0, 1.0, 0.5], [0.02, 0.1, 0.02]);
    assert!(is_visible(&world, faucet));
    let faucet_id = id(&world, faucet);
    let failure = fails(
        &mut world,
        Action::on_object(LowAction::ToggleOn, &faucet_id),
    );
    assert!(
        matches!(failure, ActionFailure::NoBasinInView(_)),
        "{failure:?}"
    );
}

#[test]
fn slicing_needs_a_knife_and_replaces_the_object_by_slices() {
    let (mut world, k) = kitchen();
    let (apple, knife, mug) = (id(&world, k.apple), id(&world, k.knife), id(&world, k.mug));
    assert_eq!(
        fails(&mut world, Action::on_object(LowAction::Slice, &apple)),
        ActionFailure::NeedsKnife
    );
    act(&mut world, LowAction::Pickup, &knife).unwrap();
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Slice, &mug)),
        ActionFailure::NotSliceable(_)
    ));
    act(&mut world, LowAction::Slice, &apple).unwrap();
    assert!(world.find(&apple).is_none(), "the whole apple is gone");
    let slices: Vec<_> = world
        .handles()
        .filter(|&h| {
            world
                .object(h)
                .id
                .starts_with(&format!("{apple}|AppleSliced_"))
        })
        .collect();
    assert_eq!(slices.len(), 2);
    for s in slices {
        assert_eq!(world.object(s).parent, Some(k.counter));
        assert_eq!(world.object(s).class.name(), "AppleSliced");
    }
    world.check_invariants().unwrap();
}

#[test]
fn interactions_need_visibility_within_reach() {
    let mut world = room();
    let table = add(&mut world, "DiningTable", [0.0, 0.4, 2.5], [0.4, 0.4, 0.3]);
    let far = add_on(&mut world, "Apple", table, 0.0);
    assert!(!is_visible(&world, far), "2.5 m away");
    let near_table = add(&mut world, "SideTable", [0.0, 0.4, 0.75], [0.2, 0.4, 0.2]);
    let near = add_on(&mut world, "Apple", near_table, 0.0);
    assert!(is_visible(&world, near));
    // A tall obstacle between the agent and the table hides it.
    world.grid.set(0, 1, Cell::Obstacle { height: 2.5 });
    assert!(!is_visible(&world, near));
    // Behind the agent.
    world.grid.set(0, 1, Cell::Free);
    face(&mut world, 180);
    assert!(!is_visible(&world, near));
    let near_id = world.object(near).id.clone();
    let failure = fails(&mut world, Action::on_object(LowAction::Pickup, near_id));
    assert!(matches!(failure, ActionFailure::NotVisible(_)));
}

#[test]
fn targets_are_checked_before_anything_happens() {
    let (mut world, k) = kitchen();
    let apple = id(&world, k.apple);
    assert_eq!(
        fails(&mut world, Action::plain(LowAction::Pickup)),
        ActionFailure::NoTarget(LowAction::Pickup)
    );
    let masked = Action {
        kind: LowAction::Pickup,
        target: Some(hacr_types::InteractionTarget::Mask(Mask::empty(300))),
    };
    assert_eq!(fails(&mut world, masked), ActionFailure::MaskSelectsNothing);
    act(&mut world, LowAction::Pickup, &apple).unwrap();
    assert!(matches!(
        fails(&mut world, Action::on_object(LowAction::Put, &apple)),
        ActionFailure::TargetHeld(_)
    ));
    let _ = add_on;
}
