//! The renderer's geometry and the mask rule on rendered instances.

use hacr_sim::{project, render, resolve_mask, Frame, World};
use hacr_types::{Action, InteractionTarget, LowAction, Mask};
use hacr_types::{View, NO_INSTANCE};

use crate::fixtures::{add, add_on, face, kitchen, room};

fn frame(world: &World) -> Frame {
    render(world, world.agent.pose, 300, &world.palette())
}

/// Pixel (row, col) where an object's centre projects.
fn centre_pixel(world: &World, h: hacr_sim::ObjectHandle) -> (usize, usize) {
    let (c, r) = project(
        world.agent.camera(),
        world.agent.pose,
        world.object(h).position,
        300.0,
    )
    .unwrap();
    (r as usize, c as usize)
}

/// The mask of every pixel showing `h`.
fn mask_of(frame: &Frame, h: hacr_sim::ObjectHandle) -> Mask {
    let mut mask = Mask::empty(frame.size);
    for (i, &id) in frame.instance.iter().enumerate() {
        if id == h.instance_id() {
            mask.set(i / frame.size, i % frame.size, true);
        }
    }
    mask
}

#[test]
fn an_object_in_front_shows_at_its_projected_centre_at_its_depth() {
    let mut world = room();
    let table = add(&mut world, "SideTable", [0.0, 0.4, 0.75], [0.2, 0.4, 0.2]);
    let apple = add_on(&mut world, "Apple", table, 0.0);
    let f = frame(&world);
    let (r, c) = centre_pixel(&world, apple);
    assert_eq!(f.object_at(r, c), Some(apple));
    let camera = world.agent.camera();
    let [forward, _, _] = hacr_sim::camera_axes(world.agent.pose);
    let p = world.object(apple).position;
    let along = (0..3).map(|i| (p[i] - camera[i]) * forward[i]).sum::<f64>();
    let depth = f64::from(f.depth[r * 300 + c]);
    // The surface seen lies in front of the centre, by at most the apple's size.
    assert!(
        depth < along && depth > along - 0.15,
        "depth {depth} vs {along}"
    );
    // The table is under it, the floor and walls carry no instance.
    assert!(f.instance.iter().any(|&i| i == table.instance_id()));
    assert!(f.instance.contains(&NO_INSTANCE));
    assert_eq!(f, frame(&world), "rendering is deterministic");
}

#[test]
fn nearer_objects_occlude_farther_ones() {
    let mut world = room();
    let table = add(&mut world, "SideTable", [0.0, 0.4, 1.0], [0.2, 0.4, 0.2]);
    let apple = add_on(&mut world, "Apple", table, 0.0);
    let (r, c) = centre_pixel(&world, apple);
    assert_eq!(frame(&world).object_at(r, c), Some(apple));
    // A box on a stand between the camera and the apple.
    let stand = add(&mut world, "Shelf", [0.0, 0.4, 0.5], [0.05, 0.4, 0.05]);
    let _ = stand;
    let cardboard = add(&mut world, "Box", [0.0, 1.1, 0.45], [0.15, 0.15, 0.05]);
    let f = frame(&world);
    assert_eq!(f.object_at(r, c), Some(cardboard));
}

#[test]
fn a_closed_fridge_hides_its_contents_and_an_open_one_shows_them() {
    let (mut world, k) = kitchen();
    face(&mut world, 270);
    world.objects[k.fridge.index()].state.open = true;
    world.place(k.apple, k.fridge);
    let shows = |w: &World| frame(w).instance.contains(&k.apple.instance_id());
    assert!(shows(&world));
    world.objects[k.fridge.index()].state.open = false;
    assert!(!shows(&world));
}

#[test]
fn an_open_cabinet_above_the_camera_shows_its_contents_from_below() {
    let mut world = room();
    world.agent.pose.horizon = -30;
    // A wall cabinet just over the camera, holding a cup on its floor: every line of sight to
    // the cup enters through the cabinet's bottom, none through its door.
    let cabinet = add(&mut world, "Cabinet", [0.0, 1.8, 0.35], [0.25, 0.15, 0.3]);
    let cup = add(&mut world, "Cup", [0.0, 1.72, 0.35], [0.04, 0.05, 0.04]);
    world.objects[cup.index()].parent = Some(cabinet);
    world.objects[cabinet.index()].contents.push(cup);
    let shows = |w: &World| frame(w).instance.contains(&cup.instance_id());
    // Closed, its bottom face hides the cup; open, the near faces (door and bottom) go.
    assert!(!shows(&world));
    world.objects[cabinet.index()].state.open = true;
    assert!(shows(&world));
    assert!(frame(&world).instance.contains(&cabinet.instance_id()));
}

#[test]
fn the_mask_rule_picks_the_highest_iou_and_skips_the_held_object() {
    let (mut world, k) = kitchen();
    let f = frame(&world);
    let apple_mask = mask_of(&f, k.apple);
    assert!(
        apple_mask.area() > 20,
        "the apple covers {} pixels",
        apple_mask.area()
    );
    assert_eq!(resolve_mask(&world, &apple_mask, &f), Some(k.apple));
    // A mask over the apple and a sliver of the counter still picks the apple.
    let mut wider = apple_mask.clone();
    let counter_pixel = f
        .instance
        .iter()
        .position(|&i| i == k.counter.instance_id())
        .unwrap();
    wider.set(counter_pixel / 300, counter_pixel % 300, true);
    assert_eq!(resolve_mask(&world, &wider, &f), Some(k.apple));
    // One shared pixel is enough.
    let mut one = Mask::empty(300);
    one.set(counter_pixel / 300, counter_pixel % 300, true);
    assert_eq!(resolve_mask(&world, &one, &f), Some(k.counter));
    assert_eq!(resolve_mask(&world, &Mask::empty(300), &f), None);
    // Through World::step: pick the apple up by its mask; the held apple is then skipped.
    let pickup = Action {
        kind: LowAction::Pickup,
        target: Some(InteractionTarget::Mask(apple_mask)),
    };
    world.step(&pickup).unwrap();
    assert_eq!(world.agent.held, Some(k.apple));
    let f = frame(&world);
    let held_mask = mask_of(&f, k.apple);
    if held_mask.area() > 0 {
        assert_ne!(resolve_mask(&world, &held_mask, &f), Some(k.apple));
    }
    let wrong_size = Action {
        kind: LowAction::Open,
        target: Some(InteractionTarget::Mask(Mask::empty(100))),
    };
    assert_eq!(
        world.step(&wrong_size),
        Err(hacr_types::ActionFailure::MaskSize(100))
    );
}

#[test]
fn panoramic_views_turn_and_tilt_without_moving_the_agent() {
    let (world, _) = kitchen();
    let before = world.clone();
    let views = hacr_sim::panorama(&world, 64);
    assert_eq!(world, before);
    let pose = |view: View| view.pose(world.agent.pose);
    assert_eq!(
        (pose(View::Left).rotation, pose(View::Right).rotation),
        (270, 90)
    );
    assert_eq!((pose(View::Up).horizon, pose(View::Down).horizon), (15, 45));
    assert_eq!(pose(View::Ego), world.agent.pose);
    // Each view is the render from its pose, in the one stored order.
    for (view, frame) in View::ALL.into_iter().zip(views.as_array()) {
        assert_eq!(
            frame,
            &render(&world, pose(view), 64, &world.palette()),
            "{view:?}"
        );
    }
    assert_ne!(views.left, views.right);
    assert_ne!(views.up, views.down);
}

#[test]
fn the_bench_scene_renders_every_step() {
    let mut bench = hacr_sim::SimBench::new(hacr_sim::RoomType::Kitchen, 3, 32);
    for _ in 0..50 {
        assert_eq!(bench.step().size, 32);
    }
    // The panorama's ego view is the frame the last step rendered.
    let last = bench.step();
    assert_eq!(bench.panorama().ego, last);
}

#[test]
fn colour_alone_does_not_give_the_class_away() {
    let score = hacr_sim::colour_lookup_score(1, 4, 64, 1, 1_000_001);
    assert!(score.pixels > 1000, "{} object pixels", score.pixels);
    assert!(
        score.accuracy < 0.5,
        "a colour lookup is right on {:.1}% of object pixels",
        100.0 * score.accuracy
    );
    assert!(score.accuracy > 0.0);
}
