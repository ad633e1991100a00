//! Small hand-built scenes.

use hacr_sim::{Cell, Grid, ObjectHandle, World};
use hacr_types::{ObjectClass, Pose};

/// An ALFRED-style objectId for a class at a position.
pub fn id(class: &str, p: [f64; 3]) -> String {
    format!("{class}|{:+06.2}|{:+06.2}|{:+06.2}", p[0], p[1], p[2])
}

/// Adds an object of `class` centred at `p` with half extents `half`, returning its handle.
pub fn add(world: &mut World, class: &str, p: [f64; 3], half: [f64; 3]) -> ObjectHandle {
    let c = ObjectClass::from_name(class).unwrap();
    world.add_object(id(class, p), c, p, half)
}

/// A small object (an apple-sized box) on top of `receptacle`.
pub fn add_on(world: &mut World, class: &str, receptacle: ObjectHandle, dx: f64) -> ObjectHandle {
    let r = world.object(receptacle).clone();
    let p = [
        r.position[0] + dx,
        r.position[1] + r.half_size[1] + 0.05,
        r.position[2],
    ];
    let h = add(world, class, p, [0.05, 0.05, 0.05]);
    world.place(h, receptacle);
    h
}

/// The agent at the origin facing +z, looking 30 degrees down, on a 9 x 9 grid.
pub fn room() -> World {
    let pose = Pose {
        gx: 0,
        gz: 0,
        rotation: 0,
        horizon: 30,
    };
    World::new(Grid::open(-4, -4, 9, 9), pose, 0.9)
}

/// Named objects of [`kitchen`].
pub struct Kitchen {
    pub counter: ObjectHandle,
    pub apple: ObjectHandle,
    pub knife: ObjectHandle,
    pub mug: ObjectHandle,
    pub microwave: ObjectHandle,
    pub fridge: ObjectHandle,
    pub basin: ObjectHandle,
    pub faucet: ObjectHandle,
}

/// A kitchen around the origin: a counter in front (+z) with an apple, a knife, a mug and a
/// microwave on it; a fridge to the left (-x), a sink basin with its faucet to the right (+x) and
/// a cabinet behind (-z). The furniture stands on obstacle cells.
pub fn kitchen() -> (World, Kitchen) {
    let mut world = room();
    for gx in -1..=1 {
        world.grid.set(gx, 2, Cell::Obstacle { height: 0.9 });
    }
    world.grid.set(-2, 0, Cell::Obstacle { height: 1.8 });
    world.grid.set(2, 0, Cell::Obstacle { height: 0.85 });
    world.grid.set(0, -2, Cell::Obstacle { height: 0.7 });
    let counter = add(
        &mut world,
        "CounterTop",
        [0.0, 0.45, 0.5],
        [0.37, 0.45, 0.12],
    );
    let apple = add_on(&mut world, "Apple", counter, 0.0);
    let knife = add_on(&mut world, "Knife", counter, 0.12);
    let mug = add_on(&mut world, "Mug", counter, -0.12);
    let microwave = add(
        &mut world,
        "Microwave",
        [-0.25, 1.05, 0.5],
        [0.12, 0.15, 0.1],
    );
    world.place(microwave, counter);
    let fridge = add(&mut world, "Fridge", [-0.5, 0.9, 0.0], [0.12, 0.9, 0.12]);
    let basin = add(&mut world, "SinkBasin", [0.5, 0.8, 0.0], [0.12, 0.05, 0.12]);
    let faucet = add(&mut world, "Faucet", [0.6, 0.95, 0.0], [0.02, 0.1, 0.02]);
    add(&mut world, "Cabinet", [0.0, 0.35, -0.5], [0.12, 0.35, 0.12]);
    (
        world,
        Kitchen {
            counter,
            apple,
            knife,
            mug,
            microwave,
            fridge,
            basin,
            faucet,
        },
    )
}

/// Turns the agent to `rotation` degrees in place.
pub fn face(world: &mut World, rotation: i32) {
    world.agent.pose.rotation = rotation;
}
