//! Procedural rooms of ALFRED's four room types, seeded.
//!
//! A room is a rectangle of the 0.25 m grid. Furniture stands along the walls (and a table or a
//! bed may stand in the middle), each piece on obstacle cells; appliances, sinks and lamps stand
//! on counters, desks and side tables; cabinets and drawers sit under counters. Movable objects
//! are drawn from the classes ALFRED puts in that room type and placed in or on furniture whose
//! receptacle table accepts them. Every free cell is reachable from the agent's start.
//!
//! Class lists per room type are those of ALFRED's train trajectories (`scene.object_poses` for
//! movables, interaction targets for furniture), grouped by floor plan number (1-30 kitchens,
//! 201-230 living rooms, 301-330 bedrooms, 401-430 bathrooms). Box sizes are estimates of
//! real objects in metres, chosen so classes differ in shape as well as size.

use std::collections::VecDeque;

use hacr_types::{ObjectClass, Pose, SeededRng};

use crate::visibility::{in_sight, is_visible};
use crate::world::{Cell, Grid, ObjectHandle, World, HORIZON_RANGE};

/// ALFRED's four room types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RoomType {
    /// Floor plans 1-30.
    Kitchen,
    /// Floor plans 201-230.
    LivingRoom,
    /// Floor plans 301-330.
    Bedroom,
    /// Floor plans 401-430.
    Bathroom,
}

impl RoomType {
    /// All four.
    pub const ALL: [RoomType; 4] = [
        RoomType::Kitchen,
        RoomType::LivingRoom,
        RoomType::Bedroom,
        RoomType::Bathroom,
    ];

    /// Movable classes ALFRED places in this room type.
    pub fn movables(self) -> &'static [&'static str] {
        match self {
            RoomType::Kitchen => KITCHEN_MOVABLES,
            RoomType::LivingRoom => LIVING_ROOM_MOVABLES,
            RoomType::Bedroom => BEDROOM_MOVABLES,
            RoomType::Bathroom => BATHROOM_MOVABLES,
        }
    }

    /// Furniture of this room type: (class, where it stands).
    fn furniture(self) -> &'static [(&'static str, Stand)] {
        use Stand::*;
        match self {
            RoomType::Kitchen => &[
                ("CounterTop", Wall(4)),
                ("CounterTop", Wall(3)),
                ("Fridge", Wall(2)),
                ("DiningTable", Middle),
                ("GarbageCan", Wall(1)),
                ("Shelf", Wall(1)),
                ("Microwave", OnCounter),
                ("StoveBurner", OnCounter),
                ("SinkBasin", OnCounter),
                ("CoffeeMachine", OnCounter),
                ("Cabinet", UnderCounter),
                ("Cabinet", UnderCounter),
                ("Drawer", UnderCounter),
            ],
            RoomType::LivingRoom => &[
                ("Sofa", Wall(3)),
                ("ArmChair", Wall(1)),
                ("CoffeeTable", Middle),
                ("SideTable", Wall(1)),
                ("Dresser", Wall(2)),
                ("Shelf", Wall(1)),
                ("FloorLamp", Wall(1)),
                ("Safe", Wall(1)),
                ("GarbageCan", Wall(1)),
                ("DeskLamp", OnTable),
            ],
            RoomType::Bedroom => &[
                ("Bed", Wall(3)),
                ("Desk", Wall(2)),
                ("Dresser", Wall(2)),
                ("SideTable", Wall(1)),
                ("Shelf", Wall(1)),
                ("GarbageCan", Wall(1)),
                ("Safe", Wall(1)),
                ("DeskLamp", OnTable),
            ],
            RoomType::Bathroom => &[
                ("CounterTop", Wall(3)),
                ("Toilet", Wall(1)),
                ("BathtubBasin", Wall(3)),
                ("ToiletPaperHanger", Wall(1)),
                ("TowelHolder", Wall(1)),
                ("GarbageCan", Wall(1)),
                ("Shelf", Wall(1)),
                ("SinkBasin", OnCounter),
                ("Cabinet", UnderCounter),
                ("Drawer", UnderCounter),
            ],
        }
    }
}

/// Movable classes of ALFRED's kitchens.
const KITCHEN_MOVABLES: &[&str] = &[
    "Apple",
    "Book",
    "Bowl",
    "Bread",
    "ButterKnife",
    "CellPhone",
    "CreditCard",
    "Cup",
    "DishSponge",
    "Egg",
    "Fork",
    "Kettle",
    "Knife",
    "Ladle",
    "Lettuce",
    "Mug",
    "Pan",
    "PaperTowelRoll",
    "Pen",
    "Pencil",
    "PepperShaker",
    "Plate",
    "Pot",
    "Potato",
    "SaltShaker",
    "SoapBottle",
    "Spatula",
    "Spoon",
    "SprayBottle",
    "Statue",
    "Tomato",
    "Vase",
    "WineBottle",
];

/// Movable classes of ALFRED's living rooms.
const LIVING_ROOM_MOVABLES: &[&str] = &[
    "Book",
    "Bowl",
    "Box",
    "Candle",
    "CellPhone",
    "CreditCard",
    "KeyChain",
    "Laptop",
    "Newspaper",
    "Pen",
    "Pencil",
    "Pillow",
    "Plate",
    "RemoteControl",
    "Statue",
    "TissueBox",
    "Vase",
    "Watch",
    "WateringCan",
];

/// Movable classes of ALFRED's bedrooms.
const BEDROOM_MOVABLES: &[&str] = &[
    "AlarmClock",
    "BaseballBat",
    "BasketBall",
    "Book",
    "Bowl",
    "Box",
    "CD",
    "CellPhone",
    "Cloth",
    "CreditCard",
    "KeyChain",
    "Laptop",
    "Mug",
    "Pen",
    "Pencil",
    "Pillow",
    "RemoteControl",
    "Statue",
    "TennisRacket",
    "TissueBox",
    "Vase",
    "Watch",
];

/// Movable classes of ALFRED's bathrooms.
const BATHROOM_MOVABLES: &[&str] = &[
    "Candle",
    "Cloth",
    "DishSponge",
    "HandTowel",
    "Plunger",
    "ScrubBrush",
    "SoapBar",
    "SoapBottle",
    "SprayBottle",
    "TissueBox",
    "ToiletPaper",
    "Towel",
];

/// Where a piece of furniture stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stand {
    /// Against a wall, this many cells long.
    Wall(usize),
    /// A 2 x 2 block away from the walls.
    Middle,
    /// On a counter top.
    OnCounter,
    /// In the space under a counter top.
    UnderCounter,
    /// On a desk, side table or dresser.
    OnTable,
}

/// Top height (metres) of furniture standing on the floor.
fn furniture_height(class: &str) -> f64 {
    match class {
        "CounterTop" | "Dresser" | "Cart" => 0.9,
        "DiningTable" | "Desk" => 0.75,
        "SideTable" => 0.6,
        "CoffeeTable" | "Sofa" | "ArmChair" | "Ottoman" | "Toilet" => 0.45,
        "Bed" => 0.55,
        "Shelf" => 1.2,
        "Fridge" => 1.8,
        "FloorLamp" => 1.6,
        "BathtubBasin" => 0.5,
        "GarbageCan" => 0.4,
        "Safe" => 0.5,
        "ToiletPaperHanger" | "TowelHolder" => 0.8,
        _ => 0.8,
    }
}

/// Half extents (x, y, z) of a movable object of `class` lying flat, metres.
pub fn movable_half_size(class: &str) -> [f64; 3] {
    match class {
        "Apple" | "Tomato" | "Potato" | "Egg" => [0.04, 0.04, 0.04],
        "Lettuce" => [0.08, 0.07, 0.08],
        "Bread" => [0.12, 0.06, 0.06],
        "Knife" | "ButterKnife" | "Fork" | "Spoon" | "Spatula" | "Ladle" => [0.12, 0.01, 0.02],
        "Pen" | "Pencil" => [0.07, 0.006, 0.006],
        "Mug" | "Cup" => [0.045, 0.05, 0.045],
        "Bowl" => [0.08, 0.035, 0.08],
        "Plate" => [0.11, 0.012, 0.11],
        "Pan" => [0.14, 0.03, 0.14],
        "Pot" => [0.12, 0.08, 0.12],
        "Kettle" => [0.1, 0.1, 0.08],
        "WineBottle" | "SoapBottle" | "SprayBottle" => [0.04, 0.13, 0.04],
        "PepperShaker" | "SaltShaker" => [0.02, 0.05, 0.02],
        "Book" => [0.1, 0.02, 0.14],
        "CellPhone" | "RemoteControl" => [0.04, 0.01, 0.08],
        "CreditCard" | "KeyChain" | "CD" => [0.04, 0.005, 0.03],
        "Laptop" => [0.17, 0.015, 0.12],
        "Newspaper" => [0.15, 0.01, 0.2],
        "Pillow" => [0.25, 0.06, 0.18],
        "Box" => [0.15, 0.12, 0.12],
        "TissueBox" => [0.11, 0.06, 0.06],
        "Vase" | "Statue" | "Candle" => [0.05, 0.12, 0.05],
        "Watch" | "AlarmClock" => [0.05, 0.04, 0.03],
        "BaseballBat" | "TennisRacket" => [0.4, 0.03, 0.05],
        "BasketBall" => [0.12, 0.12, 0.12],
        "Cloth" | "HandTowel" | "Towel" => [0.15, 0.01, 0.1],
        "DishSponge" | "SoapBar" | "ScrubBrush" => [0.05, 0.02, 0.03],
        "ToiletPaper" | "PaperTowelRoll" => [0.05, 0.06, 0.05],
        "Plunger" => [0.07, 0.25, 0.07],
        "WateringCan" => [0.12, 0.12, 0.08],
        _ => [0.06, 0.06, 0.06],
    }
}

/// An ALFRED-style objectId: `Class|+x.xx|+y.yy|+z.zz`.
pub fn object_id(class: &str, p: [f64; 3]) -> String {
    format!("{class}|{:+06.2}|{:+06.2}|{:+06.2}", p[0], p[1], p[2])
}

/// A generated room: the world and its type.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralRoom {
    /// The room type.
    pub room: RoomType,
    /// The scene, agent at its start pose.
    pub world: World,
}

/// A wall-side run of cells and the direction into the room.
struct Run {
    cells: Vec<(i32, i32)>,
    /// Unit step from the wall into the room.
    inward: (i32, i32),
}

/// Generates a room of type `room` from `seed`.
pub fn generate_room(room: RoomType, seed: u64) -> ProceduralRoom {
    let mut rng = SeededRng::derive(seed, room as u64 + 1);
    // Rooms of 2.5-4.25 m per side (10-17 cells).
    let (width, depth) = (10 + rng.below(8), 10 + rng.below(8));
    let grid = Grid::open(0, 0, width, depth);
    let start = Pose {
        gx: (width / 2) as i32,
        gz: (depth / 2) as i32,
        rotation: 90 * rng.below(4) as i32,
        horizon: 30,
    };
    let mut world = World::new(grid, start, 0.9);
    world.scene_seed = seed ^ (room as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    furnish(&mut world, room, start, &mut rng);
    add_movables(&mut world, room, start, &mut rng);
    ProceduralRoom { room, world }
}

/// Stands the furniture of `room` in `world`, in the order of its furniture list: floor pieces
/// where they fit without cutting the room, appliances and lamps on counters and tables,
/// cabinets and drawers under counters.
fn furnish(world: &mut World, room: RoomType, start: Pose, rng: &mut SeededRng) {
    let mut layout = Layout::new(world.grid.width, world.grid.depth, start);
    let mut counters = Vec::new();
    let mut tables = Vec::new();
    for &(class, stand) in room.furniture() {
        match stand {
            Stand::Wall(_) | Stand::Middle => {
                let Some(handle) = layout.stand_on_floor(world, class, stand, rng) else {
                    continue;
                };
                match class {
                    "CounterTop" => counters.push(handle),
                    "Desk" | "SideTable" | "Dresser" | "DiningTable" | "CoffeeTable" => {
                        tables.push(handle)
                    }
                    _ => {}
                }
            }
            Stand::OnCounter => add_on_one_of(world, class, &counters, rng),
            Stand::OnTable => add_on_one_of(world, class, &tables, rng),
            Stand::UnderCounter => {
                if let Some(&counter) = counters.get(rng.below(counters.len().max(1))) {
                    add_under(world, class, counter, rng);
                }
            }
        }
    }
}

/// Puts an appliance or lamp on one of `surfaces`, tried in a random order until one has room.
fn add_on_one_of(world: &mut World, class: &str, surfaces: &[ObjectHandle], rng: &mut SeededRng) {
    let mut order = surfaces.to_vec();
    rng.shuffle(&mut order);
    for surface in order {
        if add_on_top(world, class, surface, rng) {
            break;
        }
    }
}

/// The floor of a room being furnished, row-major: cells with furniture, and cells that must
/// stay walkable (the start, its neighbours and the cell in front of each wall piece).
struct Layout {
    width: usize,
    depth: usize,
    start: Pose,
    furniture: Vec<bool>,
    keep_free: Vec<bool>,
}

impl Layout {
    /// A bare floor of `width` x `depth` cells with the agent's start at `start`.
    fn new(width: usize, depth: usize, start: Pose) -> Layout {
        let mut layout = Layout {
            width,
            depth,
            start,
            furniture: vec![false; width * depth],
            keep_free: vec![false; width * depth],
        };
        for (dx, dz) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
            let i = layout.idx(start.gx + dx, start.gz + dz);
            layout.keep_free[i] = true;
        }
        layout
    }

    /// The index of cell (`gx`, `gz`).
    fn idx(&self, gx: i32, gz: i32) -> usize {
        gz as usize * self.width + gx as usize
    }

    /// Stands a piece of furniture of `class` against a wall or in the middle, on obstacle
    /// cells; `None` when no place was found or the piece would cut the room.
    fn stand_on_floor(
        &mut self,
        world: &mut World,
        class: &str,
        stand: Stand,
        rng: &mut SeededRng,
    ) -> Option<ObjectHandle> {
        let blocked: Vec<bool> = self
            .furniture
            .iter()
            .zip(&self.keep_free)
            .map(|(a, b)| *a || *b)
            .collect();
        let run = match stand {
            Stand::Wall(len) => wall_run(&world.grid, &blocked, len, rng),
            _ => middle_block(&world.grid, &blocked, rng),
        }?;
        // Keep every free cell reachable: skip the piece if it cuts the room.
        let mut trial = self.furniture.clone();
        for &(x, z) in &run.cells {
            trial[self.idx(x, z)] = true;
        }
        let (width, depth) = (self.width, self.depth);
        let front: Vec<(i32, i32)> = run
            .cells
            .iter()
            .map(|&(x, z)| (x + run.inward.0, z + run.inward.1))
            .filter(|&(x, z)| x >= 0 && z >= 0 && (x as usize) < width && (z as usize) < depth)
            .collect();
        if front.iter().any(|&(x, z)| trial[self.idx(x, z)])
            || !connected(width, depth, &trial, self.start)
        {
            return None;
        }
        self.furniture = trial;
        if stand != Stand::Middle {
            for &(x, z) in &front {
                let i = self.idx(x, z);
                self.keep_free[i] = true;
            }
        }
        let height = furniture_height(class);
        for &(x, z) in &run.cells {
            world.grid.set(x, z, Cell::Obstacle { height });
        }
        Some(add_furniture(world, class, &run.cells, height))
    }
}

/// Movables: 8-15 objects of the room's classes, each on or in furniture that accepts it, and
/// each seen from some reachable pose (else taken away again).
fn add_movables(world: &mut World, room: RoomType, start: Pose, rng: &mut SeededRng) {
    let receptacles: Vec<ObjectHandle> = world
        .handles()
        .filter(|&h| {
            let c = world.object(h).class;
            c.props().receptacle && !c.props().pickupable
        })
        .collect();
    let count = 8 + rng.below(8);
    let movables = room.movables();
    let reachable = reachable_cells(&world.grid, start);
    for _ in 0..count {
        let class_name = movables[rng.below(movables.len())];
        let class = ObjectClass::from_name(class_name).expect("room classes are in the vocabulary");
        let fits: Vec<ObjectHandle> = receptacles
            .iter()
            .copied()
            .filter(|&r| world.object(r).class.accepts(class))
            .collect();
        if fits.is_empty() {
            continue;
        }
        let r = fits[rng.below(fits.len())];
        let half = movable_half_size(class_name);
        let Some(p) = free_spot_on(world, r, half, rng) else {
            continue;
        };
        let id = unique_id(world, class_name, p);
        let h = world.add_object(id, class, p, half);
        world.place(h, r);
        // An object no reachable pose shows (behind others, under a counter top) is taken away.
        if !seen_from_somewhere(world, &reachable, h) {
            world.take_out(h);
            world.object_mut(h).exists = false;
            continue;
        }
        if class.props().cleanable && rng.below(4) == 0 {
            world.object_mut(h).state.dirty = true;
        }
    }
}

/// A free spot on receptacle `r` for a box of half extents `half`, or none after 12 tries:
/// objects never interpenetrate.
fn free_spot_on(
    world: &World,
    r: ObjectHandle,
    half: [f64; 3],
    rng: &mut SeededRng,
) -> Option<[f64; 3]> {
    let (rp, rh) = (world.object(r).position, world.object(r).half_size);
    (0..12).find_map(|_| {
        let near = [
            rp[0] + (rng.unit_f64() * 2.0 - 1.0) * rh[0],
            rp[1],
            rp[2] + (rng.unit_f64() * 2.0 - 1.0) * rh[2],
        ];
        let at = world.resting_position(near, half, r);
        (!world.box_collides(at, half, Some(r))).then_some(at)
    })
}

/// Every free cell reachable from the start.
fn reachable_cells(grid: &Grid, start: Pose) -> Vec<(i32, i32)> {
    let mut seen = std::collections::HashSet::from([(start.gx, start.gz)]);
    let mut queue = VecDeque::from([(start.gx, start.gz)]);
    let mut out = Vec::new();
    while let Some((x, z)) = queue.pop_front() {
        out.push((x, z));
        for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let n = (x + dx, z + dz);
            if grid.is_free(n.0, n.1) && seen.insert(n) {
                queue.push_back(n);
            }
        }
    }
    out
}

/// Whether some pose on `cells` shows `h` on screen, with whatever closed receptacle holds it
/// opened for the test.
fn seen_from_somewhere(world: &mut World, cells: &[(i32, i32)], h: ObjectHandle) -> bool {
    let closed: Vec<ObjectHandle> = world
        .ancestors(h)
        .into_iter()
        .filter(|&a| world.object(a).class.props().openable && !world.object(a).state.open)
        .collect();
    for &c in &closed {
        world.object_mut(c).state.open = true;
    }
    let saved = world.agent.pose;
    let mut found = false;
    'search: for &(gx, gz) in cells {
        for rotation in [0, 90, 180, 270] {
            for horizon in (HORIZON_RANGE.0..=HORIZON_RANGE.1).step_by(15) {
                world.agent.pose = Pose {
                    gx,
                    gz,
                    rotation,
                    horizon,
                };
                if in_sight(world, h) && is_visible(world, h) {
                    found = true;
                    break 'search;
                }
            }
        }
    }
    world.agent.pose = saved;
    for &c in &closed {
        world.object_mut(c).state.open = false;
    }
    found
}

/// An id not yet in the world (positions are rounded to centimetres, so nudge on a clash).
fn unique_id(world: &World, class: &str, mut p: [f64; 3]) -> String {
    loop {
        let id = object_id(class, p);
        if world.find(&id).is_none() {
            return id;
        }
        p[0] += 0.01;
    }
}

fn add_furniture(
    world: &mut World,
    class: &str,
    cells: &[(i32, i32)],
    height: f64,
) -> ObjectHandle {
    let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, z) in cells {
        let (cx, cz) = (f64::from(x) * 0.25, f64::from(z) * 0.25);
        x0 = x0.min(cx);
        x1 = x1.max(cx);
        z0 = z0.min(cz);
        z1 = z1.max(cz);
    }
    let class_id = ObjectClass::from_name(class).expect("furniture classes are in the vocabulary");
    // Counter tops are slabs, so what sits under them shows; other furniture is a solid box.
    let (y, half_y) = if class == "CounterTop" {
        (height - 0.025, 0.025)
    } else {
        (height / 2.0, height / 2.0)
    };
    let p = [(x0 + x1) / 2.0, y, (z0 + z1) / 2.0];
    let half = [(x1 - x0) / 2.0 + 0.12, half_y, (z1 - z0) / 2.0 + 0.12];
    let id = unique_id(world, class, p);
    world.add_object(id, class_id, p, half)
}

/// An appliance or lamp standing on a surface, on one of its cells.
/// Returns whether the surface had room.
fn add_on_top(world: &mut World, class: &str, surface: ObjectHandle, rng: &mut SeededRng) -> bool {
    let s = world.object(surface).clone();
    let half = match class {
        "Microwave" => [0.11, 0.15, 0.11],
        "CoffeeMachine" => [0.08, 0.15, 0.08],
        "StoveBurner" => [0.1, 0.01, 0.1],
        "SinkBasin" => [0.11, 0.04, 0.11],
        "DeskLamp" => [0.06, 0.2, 0.06],
        _ => [0.1, 0.1, 0.1],
    };
    let span = [
        (s.half_size[0] - half[0]).max(0.0),
        (s.half_size[2] - half[2]).max(0.0),
    ];
    // A free spot on the surface (a sink's faucet needs room above the basin), or none.
    let clear = [half[0], half[1] + 0.12, half[2]];
    let spot = (0..12).find_map(|_| {
        let p = [
            s.position[0] + (rng.unit_f64() * 2.0 - 1.0) * span[0],
            s.position[1] + s.half_size[1] + half[1],
            s.position[2] + (rng.unit_f64() * 2.0 - 1.0) * span[1],
        ];
        let probe = [p[0], p[1] + 0.12, p[2]];
        (!world.box_collides(probe, clear, Some(surface))).then_some(p)
    });
    let Some(p) = spot else { return false };
    let c = ObjectClass::from_name(class).expect("appliance classes are in the vocabulary");
    let id = if class == "SinkBasin" {
        // ALFRED names the basin through its sink: `Sink|x|y|z|SinkBasin`.
        format!("{}|SinkBasin", object_id("Sink", p))
    } else {
        unique_id(world, class, p)
    };
    // Appliances, basins and lamps stand on the surface but are not its contents: ALFRED's
    // receptacle table has no entry for them.
    world.add_object(id, c, p, half);
    if class == "SinkBasin" {
        // A tall spout, so what lies in the basin does not hide it.
        let faucet_at = [p[0], p[1] + half[1] + 0.2, p[2]];
        let faucet = ObjectClass::from_name("Faucet").expect("Faucet is in the vocabulary");
        let id = unique_id(world, "Faucet", faucet_at);
        world.add_object(id, faucet, faucet_at, [0.02, 0.2, 0.02]);
    }
    true
}

/// A cabinet or drawer in the space under a counter top, on one of its cells.
fn add_under(world: &mut World, class: &str, counter: ObjectHandle, rng: &mut SeededRng) {
    let s = world.object(counter).clone();
    let half = if class == "Drawer" {
        [0.11, 0.08, 0.11]
    } else {
        [0.11, 0.3, 0.11]
    };
    let span = (s.half_size[0] - half[0])
        .max(0.0)
        .max((s.half_size[2] - half[2]).max(0.0));
    let along_x = s.half_size[0] >= s.half_size[2];
    let offset = (rng.unit_f64() * 2.0 - 1.0) * span;
    let top = s.position[1] - s.half_size[1];
    let y = if class == "Drawer" {
        top - 0.1
    } else {
        top - 0.35
    };
    let p = [
        s.position[0] + if along_x { offset } else { 0.0 },
        y,
        s.position[2] + if along_x { 0.0 } else { offset },
    ];
    let c = ObjectClass::from_name(class).expect("cabinet classes are in the vocabulary");
    let id = unique_id(world, class, p);
    world.add_object(id, c, p, half);
}

/// A free run of `len` cells along one wall, not in a corner.
fn wall_run(grid: &Grid, blocked: &[bool], len: usize, rng: &mut SeededRng) -> Option<Run> {
    let (w, d) = (grid.width as i32, grid.depth as i32);
    for _ in 0..200 {
        let side = rng.below(4);
        let (cells, inward): (Vec<(i32, i32)>, (i32, i32)) = match side {
            0 | 1 => {
                let z = if side == 0 { 0 } else { d - 1 };
                let x0 = 1 + rng.below((w - 1 - len as i32).max(1) as usize) as i32;
                (
                    (x0..x0 + len as i32).map(|x| (x, z)).collect(),
                    (0, if side == 0 { 1 } else { -1 }),
                )
            }
            _ => {
                let x = if side == 2 { 0 } else { w - 1 };
                let z0 = 1 + rng.below((d - 1 - len as i32).max(1) as usize) as i32;
                (
                    (z0..z0 + len as i32).map(|z| (x, z)).collect(),
                    (if side == 2 { 1 } else { -1 }, 0),
                )
            }
        };
        let fits = cells.iter().all(|&(x, z)| {
            x >= 0 && z >= 0 && x < w && z < d && !blocked[z as usize * grid.width + x as usize]
        });
        if fits {
            return Some(Run { cells, inward });
        }
    }
    None
}

/// A free 2 x 2 block at least two cells from every wall.
fn middle_block(grid: &Grid, blocked: &[bool], rng: &mut SeededRng) -> Option<Run> {
    let (w, d) = (grid.width as i32, grid.depth as i32);
    for _ in 0..200 {
        let x = 2 + rng.below((w - 5).max(1) as usize) as i32;
        let z = 2 + rng.below((d - 5).max(1) as usize) as i32;
        let cells = vec![(x, z), (x + 1, z), (x, z + 1), (x + 1, z + 1)];
        if cells
            .iter()
            .all(|&(cx, cz)| !blocked[cz as usize * grid.width + cx as usize])
        {
            return Some(Run {
                cells,
                inward: (0, 0),
            });
        }
    }
    None
}

/// Whether every cell without furniture is reachable from `start`.
fn connected(width: usize, depth: usize, furniture: &[bool], start: Pose) -> bool {
    let mut seen = vec![false; width * depth];
    let mut queue = VecDeque::from([(start.gx, start.gz)]);
    seen[start.gz as usize * width + start.gx as usize] = true;
    while let Some((x, z)) = queue.pop_front() {
        for (dx, dz) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (nx, nz) = (x + dx, z + dz);
            if nx < 0 || nz < 0 || nx >= width as i32 || nz >= depth as i32 {
                continue;
            }
            let i = nz as usize * width + nx as usize;
            if !furniture[i] && !seen[i] {
                seen[i] = true;
                queue.push_back((nx, nz));
            }
        }
    }
    (0..width * depth).all(|i| furniture[i] || seen[i])
}
