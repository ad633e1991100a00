//! The world state: a 0.25 m grid of cells, the objects with their ALFRED ids and states, the
//! agent, and the three id sets ALFRED's goal checks read (cleaned, heated, cooled).

use std::collections::BTreeSet;

use hacr_types::{ObjectClass, Pose};

use crate::render::Palette;

/// Height of the camera above the agent's body position (alfred-facts.md §1).
pub const CAMERA_HEIGHT: f64 = 0.675;
/// Objects farther than this from the camera cannot be interacted with.
pub const VISIBILITY_DISTANCE: f64 = 1.5;
/// Horizontal and vertical field of view of the square camera, degrees.
pub const FIELD_OF_VIEW: f64 = 60.0;
/// Camera pitch limits, degrees (positive looks down).
pub const HORIZON_RANGE: (i32, i32) = (-30, 60);

/// An object's index in its world. Stable for the world's lifetime: sliced objects stay in the
/// list, marked as gone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjectHandle(pub(crate) u32);

impl ObjectHandle {
    /// The position in [`World::objects`].
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// The id this object has in rendered instance frames ([`crate::Frame::instance`]): never
    /// [`hacr_types::NO_INSTANCE`], and the same for the world's lifetime.
    pub fn instance_id(self) -> u32 {
        self.0 + 1
    }

    /// The object an instance id of a rendered frame shows; `None` for
    /// [`hacr_types::NO_INSTANCE`].
    pub fn from_instance_id(id: u32) -> Option<ObjectHandle> {
        id.checked_sub(1).map(ObjectHandle)
    }
}

/// The changeable state of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ObjectState {
    /// Open (openables only).
    pub open: bool,
    /// Switched on (toggleables only).
    pub on: bool,
    /// Dirty (cleanables; a faucet run over a sink basin clears it).
    pub dirty: bool,
}

/// One object of the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SimObject {
    /// ALFRED objectId, e.g. `Mug|+00.10|+00.90|-01.20` or `Apple|...|AppleSliced_3`.
    pub id: String,
    /// Its class.
    pub class: ObjectClass,
    /// Centre of its box, metres (x, y up, z).
    pub position: [f64; 3],
    /// Half the box size along x, y and z, metres.
    pub half_size: [f64; 3],
    /// Open, on, dirty.
    pub state: ObjectState,
    /// The receptacle it is directly in or on.
    pub parent: Option<ObjectHandle>,
    /// Objects directly in or on it (ALFRED's `receptacleObjectIds`).
    pub contents: Vec<ObjectHandle>,
    /// False once the object has been sliced: its slices replace it.
    pub exists: bool,
}

/// What a grid cell is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// The agent may stand here.
    Free,
    /// Walls and furniture: blocks movement, and the line of sight below `height` metres.
    Obstacle {
        /// Top of the obstacle above the floor.
        height: f64,
    },
}

/// The floor plan: cells on a rectangle of the 0.25 m grid; everything outside is a wall.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Grid coordinates of the first cell.
    pub min_gx: i32,
    /// Grid coordinates of the first cell.
    pub min_gz: i32,
    /// Cells along x.
    pub width: usize,
    /// Cells along z.
    pub depth: usize,
    /// Row-major along z then x: cell (gx, gz) at `(gz - min_gz) * width + (gx - min_gx)`.
    pub cells: Vec<Cell>,
}

/// Height of the walls around and outside the grid, metres.
pub const WALL_HEIGHT: f64 = 2.5;

impl Grid {
    /// A grid of `width` x `depth` obstacle-free cells starting at (`min_gx`, `min_gz`).
    pub fn open(min_gx: i32, min_gz: i32, width: usize, depth: usize) -> Grid {
        Grid {
            min_gx,
            min_gz,
            width,
            depth,
            cells: vec![Cell::Free; width * depth],
        }
    }

    fn index(&self, gx: i32, gz: i32) -> Option<usize> {
        let (x, z) = (gx - self.min_gx, gz - self.min_gz);
        (x >= 0 && z >= 0 && (x as usize) < self.width && (z as usize) < self.depth)
            .then(|| z as usize * self.width + x as usize)
    }

    /// The cell at (gx, gz); outside the grid is a wall.
    pub fn cell(&self, gx: i32, gz: i32) -> Cell {
        match self.index(gx, gz) {
            Some(i) => self.cells[i],
            None => Cell::Obstacle {
                height: WALL_HEIGHT,
            },
        }
    }

    /// Sets the cell at (gx, gz); cells outside the grid cannot be changed.
    pub fn set(&mut self, gx: i32, gz: i32, cell: Cell) -> bool {
        match self.index(gx, gz) {
            Some(i) => {
                self.cells[i] = cell;
                true
            }
            None => false,
        }
    }

    /// Whether the agent may stand at (gx, gz).
    pub fn is_free(&self, gx: i32, gz: i32) -> bool {
        self.cell(gx, gz) == Cell::Free
    }

    /// The grid cell containing the point (x, z).
    pub fn cell_of(x: f64, z: f64) -> (i32, i32) {
        (
            (x / Pose::GRID).round() as i32,
            (z / Pose::GRID).round() as i32,
        )
    }
}

/// The agent: pose on the grid, body height and the held object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agent {
    /// Grid cell, yaw and camera pitch.
    pub pose: Pose,
    /// Height of the body position above the floor (`init_action.y`, about 0.9 m).
    pub body_y: f64,
    /// The object in hand.
    pub held: Option<ObjectHandle>,
}

impl Agent {
    /// The camera position, metres.
    pub fn camera(&self) -> [f64; 3] {
        [
            f64::from(self.pose.gx) * Pose::GRID,
            self.body_y + CAMERA_HEIGHT,
            f64::from(self.pose.gz) * Pose::GRID,
        ]
    }
}

/// A whole scene in play.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The floor plan.
    pub grid: Grid,
    /// Every object, including sliced-away ones (`exists == false`).
    pub objects: Vec<SimObject>,
    /// The agent.
    pub agent: Agent,
    /// Objects a running faucet has cleaned (ALFRED's `cleaned_objects`).
    pub cleaned: BTreeSet<ObjectHandle>,
    /// Objects a running microwave has heated (`heated_objects`).
    pub heated: BTreeSet<ObjectHandle>,
    /// Objects a closing fridge has cooled (`cooled_objects`).
    pub cooled: BTreeSet<ObjectHandle>,
    /// Seed of the floor plan's look (wall, floor and light colours).
    pub scene_seed: u64,
}

impl World {
    /// An empty world on `grid` with the agent at `pose`.
    pub fn new(grid: Grid, pose: Pose, body_y: f64) -> World {
        World {
            grid,
            objects: Vec::new(),
            agent: Agent {
                pose,
                body_y,
                held: None,
            },
            cleaned: BTreeSet::new(),
            heated: BTreeSet::new(),
            cooled: BTreeSet::new(),
            scene_seed: 0,
        }
    }

    /// The floor plan's colours.
    pub fn palette(&self) -> Palette {
        Palette::for_scene(self.scene_seed)
    }

    /// Adds an object (not yet in any receptacle) and returns its handle.
    pub fn add_object(
        &mut self,
        id: impl Into<String>,
        class: ObjectClass,
        position: [f64; 3],
        half_size: [f64; 3],
    ) -> ObjectHandle {
        let handle = ObjectHandle(self.objects.len() as u32);
        self.objects.push(SimObject {
            id: id.into(),
            class,
            position,
            half_size,
            state: ObjectState::default(),
            parent: None,
            contents: Vec::new(),
            exists: true,
        });
        handle
    }

    /// The object behind a handle.
    pub fn object(&self, handle: ObjectHandle) -> &SimObject {
        &self.objects[handle.index()]
    }

    pub(crate) fn object_mut(&mut self, handle: ObjectHandle) -> &mut SimObject {
        &mut self.objects[handle.index()]
    }

    /// The existing object with this ALFRED id.
    pub fn find(&self, id: &str) -> Option<ObjectHandle> {
        self.objects
            .iter()
            .position(|o| o.exists && o.id == id)
            .map(|i| ObjectHandle(i as u32))
    }

    /// The object named `id`, existing or gone (a sliced object is gone; its slices exist):
    /// what a subgoal condition judged in another world of the same episode looks up.
    pub fn find_any(&self, id: &str) -> Option<ObjectHandle> {
        self.find(id).or_else(|| {
            self.objects
                .iter()
                .position(|o| o.id == id)
                .map(|i| ObjectHandle(i as u32))
        })
    }

    /// Handles of every existing object.
    pub fn handles(&self) -> impl Iterator<Item = ObjectHandle> + '_ {
        self.objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.exists)
            .map(|(i, _)| ObjectHandle(i as u32))
    }

    /// Puts `object` directly in or on `receptacle`, taking it out of wherever it was. No rule
    /// is checked: this is for building scenes; actions go through [`World::step`](crate::World::step).
    pub fn place(&mut self, object: ObjectHandle, receptacle: ObjectHandle) {
        self.detach(object);
        self.object_mut(object).parent = Some(receptacle);
        self.object_mut(receptacle).contents.push(object);
        self.settle(object, receptacle);
    }

    /// Takes `object` out of its receptacle (if any), leaving it where it is; for building
    /// scenes, like [`World::place`].
    pub fn take_out(&mut self, object: ObjectHandle) {
        self.detach(object);
    }

    /// Takes `object` out of its receptacle (if any).
    pub(crate) fn detach(&mut self, object: ObjectHandle) {
        if let Some(parent) = self.object_mut(object).parent.take() {
            self.object_mut(parent).contents.retain(|&c| c != object);
        }
    }

    /// Moves `object` (and what it holds) to rest on `receptacle` (see
    /// [`World::resting_position`]).
    pub(crate) fn settle(&mut self, object: ObjectHandle, receptacle: ObjectHandle) {
        let o = self.object(object);
        let target = self.resting_position(o.position, o.half_size, receptacle);
        self.move_tree(object, target);
    }

    /// Where a box of `half` extents near `position` comes to rest on `receptacle`: horizontally
    /// where it is, pulled inside the receptacle's footprint; its bottom on the top of a surface,
    /// or on the middle shelf (at the box centre) of an openable such as a fridge or cabinet.
    pub fn resting_position(
        &self,
        position: [f64; 3],
        half: [f64; 3],
        receptacle: ObjectHandle,
    ) -> [f64; 3] {
        let r = self.object(receptacle);
        let (r_pos, r_half, inside) = (r.position, r.half_size, r.class.props().openable);
        let base = if inside {
            r_pos[1]
        } else {
            r_pos[1] + r_half[1]
        };
        // A margin keeps contents off the walls and door of what holds them.
        let margin = if inside { 0.03 } else { 0.01 };
        let fit = |axis: usize| {
            let room = r_half[axis] - half[axis] - margin;
            if room <= 0.0 {
                r_pos[axis]
            } else {
                position[axis].clamp(r_pos[axis] - room, r_pos[axis] + room)
            }
        };
        [fit(0), base + half[1], fit(2)]
    }

    /// Puts `object` on `receptacle` at a free spot: where it would rest, or else the nearest
    /// point of a 7 x 7 grid over the receptacle's footprint (on two shelves of a tall openable)
    /// where it touches nothing (what it holds moves with it). With no free spot it rests where
    /// it would have.
    pub(crate) fn place_clear(&mut self, object: ObjectHandle, receptacle: ObjectHandle) {
        let o = self.object(object);
        let (pos, half) = (o.position, o.half_size);
        let first = self.resting_position(pos, half, receptacle);
        let (r_pos, r_half) = (
            self.object(receptacle).position,
            self.object(receptacle).half_size,
        );
        // Everything that moves with the object is not an obstacle to it.
        let mut moving = vec![object];
        let mut k = 0;
        while k < moving.len() {
            moving.extend(self.object(moving[k]).contents.iter().copied());
            k += 1;
        }
        let free = |at: [f64; 3]| {
            !self.handles().any(|h| {
                if h == receptacle || moving.contains(&h) {
                    return false;
                }
                let b = self.object(h);
                (0..3).all(|i| (at[i] - b.position[i]).abs() < half[i] + b.half_size[i] - 1e-3)
            })
        };
        let mut spot = first;
        if !free(first) {
            let mut candidates = Vec::new();
            // Tall openables (fridges, tall cabinets) have a lower shelf too.
            let tall = self.object(receptacle).class.props().openable && r_half[1] > 0.3;
            let lower = -r_half[1] / 2.0;
            for a in -3..=3 {
                for b in -3..=3 {
                    let near = [
                        r_pos[0] + f64::from(a) / 3.0 * r_half[0],
                        r_pos[1],
                        r_pos[2] + f64::from(b) / 3.0 * r_half[2],
                    ];
                    let rest = self.resting_position(near, half, receptacle);
                    candidates.push(rest);
                    if tall {
                        candidates.push([rest[0], rest[1] + lower, rest[2]]);
                    }
                }
            }
            let d = |p: &[f64; 3]| (p[0] - first[0]).powi(2) + (p[2] - first[2]).powi(2);
            candidates.sort_by(|x, y| d(x).total_cmp(&d(y)));
            if let Some(c) = candidates.into_iter().find(|&c| free(c)) {
                spot = c;
            }
        }
        self.detach(object);
        self.object_mut(object).parent = Some(receptacle);
        self.object_mut(receptacle).contents.push(object);
        self.move_tree(object, spot);
    }

    /// Whether a box at `centre` with `half` extents intersects an existing object other than
    /// `except` (touching faces do not count).
    pub fn box_collides(
        &self,
        centre: [f64; 3],
        half: [f64; 3],
        except: Option<ObjectHandle>,
    ) -> bool {
        self.handles().any(|h| {
            if Some(h) == except {
                return false;
            }
            let o = self.object(h);
            (0..3).all(|i| (centre[i] - o.position[i]).abs() < half[i] + o.half_size[i] - 1e-3)
        })
    }

    /// Moves an object to `target` and everything it holds by the same offset.
    pub(crate) fn move_tree(&mut self, object: ObjectHandle, target: [f64; 3]) {
        let from = self.object(object).position;
        let delta = [
            target[0] - from[0],
            target[1] - from[1],
            target[2] - from[2],
        ];
        let mut stack = vec![object];
        while let Some(h) = stack.pop() {
            let o = self.object_mut(h);
            for (p, d) in o.position.iter_mut().zip(delta) {
                *p += d;
            }
            stack.extend(o.contents.iter().copied());
        }
    }

    /// The object among `candidates` whose centre is nearest `at` (3-D distance).
    pub(crate) fn nearest(
        &self,
        at: [f64; 3],
        candidates: impl IntoIterator<Item = ObjectHandle>,
    ) -> Option<ObjectHandle> {
        let d = |h: ObjectHandle| {
            let p = self.object(h).position;
            (p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2) + (p[2] - at[2]).powi(2)
        };
        candidates
            .into_iter()
            .min_by(|&a, &b| d(a).total_cmp(&d(b)))
    }

    /// Every receptacle holding `object`, innermost first (ALFRED's `parentReceptacles`).
    pub fn ancestors(&self, object: ObjectHandle) -> Vec<ObjectHandle> {
        let mut out = Vec::new();
        let mut current = self.object(object).parent;
        while let Some(p) = current {
            out.push(p);
            current = self.object(p).parent;
        }
        out
    }

    /// Checks the structural invariants; returns the first broken one.
    ///
    /// Each existing object is in at most one receptacle and listed in exactly its parent's
    /// contents; gone objects are nowhere; the held object is inside no receptacle and exists;
    /// no object contains itself; the agent stands on a free cell within the horizon limits.
    pub fn check_invariants(&self) -> Result<(), String> {
        let pose = self.agent.pose;
        if !self.grid.is_free(pose.gx, pose.gz) {
            return Err(format!(
                "agent on a non-free cell ({}, {})",
                pose.gx, pose.gz
            ));
        }
        if pose.horizon < HORIZON_RANGE.0 || pose.horizon > HORIZON_RANGE.1 {
            return Err(format!("horizon {} out of range", pose.horizon));
        }
        if ![0, 90, 180, 270].contains(&pose.rotation) {
            return Err(format!("rotation {}", pose.rotation));
        }
        let mut listed = vec![0usize; self.objects.len()];
        for (i, o) in self.objects.iter().enumerate() {
            if !o.exists {
                if o.parent.is_some() || !o.contents.is_empty() {
                    return Err(format!("gone object {} still placed", o.id));
                }
                continue;
            }
            for &c in &o.contents {
                listed[c.index()] += 1;
                let child = self.object(c);
                if !child.exists {
                    return Err(format!("{} holds gone object {}", o.id, child.id));
                }
                if child.parent != Some(ObjectHandle(i as u32)) {
                    return Err(format!("{} lists {} whose parent differs", o.id, child.id));
                }
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            let expected = usize::from(o.exists && o.parent.is_some());
            if listed[i] != expected {
                return Err(format!("{} listed {} times in contents", o.id, listed[i]));
            }
            if o.exists {
                let handle = ObjectHandle(i as u32);
                let chain = self.ancestors_bounded(handle);
                if chain.is_none() {
                    return Err(format!("{} is inside itself", o.id));
                }
            }
        }
        if let Some(held) = self.agent.held {
            let o = self.object(held);
            if !o.exists || o.parent.is_some() {
                return Err(format!(
                    "held object {} is gone or inside a receptacle",
                    o.id
                ));
            }
        }
        Ok(())
    }

    /// The ancestor chain, or `None` on a cycle.
    fn ancestors_bounded(&self, object: ObjectHandle) -> Option<Vec<ObjectHandle>> {
        let mut out = Vec::new();
        let mut current = self.object(object).parent;
        while let Some(p) = current {
            if p == object || out.len() > self.objects.len() {
                return None;
            }
            out.push(p);
            current = self.object(p).parent;
        }
        Some(out)
    }
}
