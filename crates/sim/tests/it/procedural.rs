//! Procedural rooms: seeded, consistent, connected, and everything reachable by sight.

use std::collections::VecDeque;

use hacr_sim::{generate_room, is_visible, ObjectHandle, RoomType, World};
use hacr_types::Pose;

fn reachable_cells(world: &World) -> Vec<(i32, i32)> {
    let g = &world.grid;
    let start = (world.agent.pose.gx, world.agent.pose.gz);
    let mut seen = vec![start];
    let mut queue = VecDeque::from([start]);
    while let Some((x, z)) = queue.pop_front() {
        for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let n = (x + dx, z + dz);
            if g.is_free(n.0, n.1) && !seen.contains(&n) {
                seen.push(n);
                queue.push_back(n);
            }
        }
    }
    seen
}

fn visible_from_somewhere(world: &mut World, cells: &[(i32, i32)], h: ObjectHandle) -> bool {
    let saved = world.agent.pose;
    let mut found = false;
    'search: for &(gx, gz) in cells {
        for rotation in [0, 90, 180, 270] {
            for horizon in (-30..=60).step_by(15) {
                world.agent.pose = Pose {
                    gx,
                    gz,
                    rotation,
                    horizon,
                };
                if is_visible(world, h) {
                    found = true;
                    break 'search;
                }
            }
        }
    }
    world.agent.pose = saved;
    found
}

#[test]
fn rooms_are_seeded_consistent_and_connected() {
    for room in RoomType::ALL {
        for seed in 0..6 {
            let a = generate_room(room, seed);
            assert_eq!(a, generate_room(room, seed), "{room:?} seed {seed} replays");
            let world = &a.world;
            world.check_invariants().unwrap();
            let free = world
                .grid
                .cells
                .iter()
                .filter(|c| **c == hacr_sim::Cell::Free)
                .count();
            assert_eq!(
                reachable_cells(world).len(),
                free,
                "{room:?} seed {seed}: a free cell is cut off"
            );
            for h in world.handles() {
                let o = world.object(h);
                if let Some(p) = o.parent {
                    assert!(
                        world.object(p).class.accepts(o.class),
                        "{} in {}",
                        o.id,
                        world.object(p).id
                    );
                }
                if o.class.props().pickupable {
                    assert!(o.parent.is_some(), "{} lies nowhere", o.id);
                }
            }
        }
        assert_ne!(generate_room(room, 1), generate_room(room, 2));
    }
}

#[test]
fn every_object_can_be_seen_from_some_reachable_pose() {
    for room in RoomType::ALL {
        for seed in 0..4 {
            let mut world = generate_room(room, seed).world;
            let cells = reachable_cells(&world);
            // Open every openable so contents count as well.
            for i in 0..world.objects.len() {
                if world.objects[i].class.props().openable {
                    world.objects[i].state.open = true;
                }
            }
            let handles: Vec<ObjectHandle> = world.handles().collect();
            for h in handles {
                let id = world.object(h).id.clone();
                assert!(
                    visible_from_somewhere(&mut world, &cells, h),
                    "{room:?} seed {seed}: {id}"
                );
            }
        }
    }
}

#[test]
fn kitchens_usually_have_what_heat_cool_and_clean_tasks_need() {
    let mut complete = 0;
    for seed in 0..20 {
        let world = generate_room(RoomType::Kitchen, seed).world;
        let has = |class: &str| {
            world
                .handles()
                .any(|h| world.object(h).class.name() == class)
        };
        if ["Fridge", "Microwave", "SinkBasin", "Faucet", "CounterTop"]
            .iter()
            .all(|c| has(c))
        {
            complete += 1;
        }
    }
    assert!(complete >= 18, "{complete} of 20 kitchens complete");
}
