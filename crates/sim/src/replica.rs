//! ALFRED's own episodes in the simulator: floor plans rebuilt from the trajectory files alone,
//! episode worlds in them, and the camera model checked against the recorded interaction points.
//!
//! `floor_plans` reads every trajectory of a root (all splits) once and gathers per floor plan:
//! - free cells: every cell an expert stood on (`init_action`, then the navigation actions);
//!   `floor_plans_with_layouts` adds the cells of ALFRED's reachable positions of the floor plan
//!   where the floor plan has a layout file (see [`crate::layouts`]), and says per plan which rule
//!   held ([`LayoutUse`]);
//! - fixed objects: every non-movable objectId a plan acts on, at the position its id encodes,
//!   with a box estimated from the recorded interaction `bbox`es back-projected at the id's depth
//!   (the union of what the sightings span, bounded by four times the class table
//!   [`fixed_half_size`]; the table alone where no bbox was recorded);
//! - lines of sight: for every recorded interaction, the line from the camera to the recorded
//!   `point` at the target's depth. Each line lowers the "ceiling" of the cells it crosses and
//!   cuts every other fixed box it passes through, so no estimated wall or box hides what an
//!   expert was seen to aim at.
//!
//! `replica_world` builds one episode: the grid spans every known cell; a non-free cell under an
//! object is furniture whose top is just below the lowest object over it (its ring of
//! neighbours too), under a ceiling where a line of sight crossed it, else a 2.5 m wall; the
//! fixed boxes; the episode's movables from `scene.object_poses` (several instances of a class
//! are several objects), each in the receptacle holding it (see `holder`); lamp states from
//! `object_toggles`; `dirty_and_empty`; laptops and boxes open. No fixed box may cut into a
//! movable (see `fit_fixed_to_movables`).
//!
//! `camera_check` replays each trajectory's start pose (`init_action`) and navigation actions,
//! and for every pickup of an object that has not moved yet projects the object's position
//! (its `scene.object_poses` entry, matched to the objectId by class and position) with the
//! simulator's camera, comparing the result with the recorded `point`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use hacr_alfred::{InitPose, LowStep, Trajectory};
use hacr_types::{LowAction, ObjectClass, Pose, FRAME_SIZE};

use crate::layouts::{layout_cells, layout_file, read_layout};
use crate::procedural::movable_half_size;
use crate::render::open_top;
use crate::visibility::{camera_axes, project};
use crate::world::{Cell, Grid, ObjectHandle, World, CAMERA_HEIGHT, FIELD_OF_VIEW, WALL_HEIGHT};

/// The start pose of an ALFRED trajectory on the 0.25 m grid, and the body height.
pub fn start_pose(init: &InitPose) -> (Pose, f64) {
    let pose = Pose {
        gx: (init.x / Pose::GRID).round() as i32,
        gz: (init.z / Pose::GRID).round() as i32,
        rotation: (init.rotation.round() as i32).rem_euclid(360),
        horizon: init.horizon.round() as i32,
    };
    (pose, init.y)
}

/// The position encoded in an objectId (`Class|x|y|z[|...]`).
pub fn id_position(object_id: &str) -> Option<[f64; 3]> {
    let mut fields = object_id.split('|').skip(1);
    let mut next = || fields.next()?.parse::<f64>().ok();
    Some([next()?, next()?, next()?])
}

/// The result of [`camera_check`].
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCheck {
    /// Pickups measured.
    pub count: usize,
    /// Median distance in pixels between projection and recorded point.
    pub median_px: f64,
    /// 90th percentile of the same.
    pub p90_px: f64,
}

impl CameraCheck {
    /// What `camera-check` prints for the trajectories of `split` under `root`: the camera,
    /// the pickups and the distances.
    pub fn summary(&self, split: &str, root: &str) -> String {
        let mut table = hacr_types::Table::new(&["metric", "value"]);
        table.row(["pickups".into(), self.count.to_string()]);
        table.row(["median px".into(), format!("{:.2}", self.median_px)]);
        table.row(["90th percentile px".into(), format!("{:.2}", self.p90_px)]);
        format!(
            "camera check on {split} ({root}): pickups of unmoved objects projected with a 60-degree camera at body + {} m\n{table}",
            crate::CAMERA_HEIGHT
        )
    }

    /// The check of `split` as JSON: `{"split", "median_px", "p90_px", "count"}`.
    pub fn to_json(&self, split: &str) -> serde_json::Value {
        serde_json::json!({"split": split, "median_px": self.median_px, "p90_px": self.p90_px, "count": self.count})
    }
}

/// Compares projected pickup targets with the recorded points over `trajectories`.
pub fn camera_check(trajectories: &[Trajectory]) -> CameraCheck {
    let mut errors = Vec::new();
    for t in trajectories {
        let (mut pose, body_y) = start_pose(&t.scene.init);
        let mut moved: Vec<&str> = Vec::new();
        for step in &t.low_actions {
            if step.action.is_navigation() {
                pose = pose.after(step.action);
                continue;
            }
            let Some(id) = step.object_id.as_deref() else {
                continue;
            };
            if step.action == LowAction::Pickup
                && !moved.contains(&id)
                && id.split('|').count() == 4
            {
                if let (Some(point), Some(at)) = (step.point, object_position(t, id)) {
                    let camera = camera_at(pose, body_y);
                    if let Some((col, row)) = project(camera, pose, at, 300.0) {
                        let d = ((col - f64::from(point[0])).powi(2)
                            + (row - f64::from(point[1])).powi(2))
                        .sqrt();
                        errors.push(d);
                    }
                }
            }
            if step.action == LowAction::Pickup {
                moved.push(id);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let at = |q: f64| {
        if errors.is_empty() {
            f64::NAN
        } else {
            errors[((errors.len() - 1) as f64 * q).round() as usize]
        }
    };
    CameraCheck {
        count: errors.len(),
        median_px: at(0.5),
        p90_px: at(0.9),
    }
}

/// Where an object starts: its `object_poses` entry of the same class nearest the id's
/// coordinates (within 5 cm), else the coordinates themselves.
fn object_position(t: &Trajectory, id: &str) -> Option<[f64; 3]> {
    let at = id_position(id)?;
    Some(object_pose(t, id).map_or(at, |p| p.position))
}

/// The `object_poses` entry of an id's class within 5 cm of the id's coordinates.
fn object_pose<'t>(t: &'t Trajectory, id: &str) -> Option<&'t hacr_alfred::ObjectPose> {
    let at = id_position(id)?;
    let class = id.split('|').next()?;
    t.scene
        .object_poses
        .iter()
        .filter(|p| p.object_name.split('_').next() == Some(class))
        .map(|p| {
            let d = (0..3)
                .map(|i| (p.position[i] - at[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            (d, p)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .filter(|(d, _)| *d < 0.05)
        .map(|(_, p)| p)
}

impl FloorPlan {
    /// Adds the cells of layout `positions` (x, z) to the free cells; returns what they added.
    fn add_layout(&mut self, positions: &[[f64; 2]]) -> LayoutUse {
        let cells = layout_cells(positions);
        let visited_outside = self.free.difference(&cells).count();
        let before = self.free.len();
        self.free.extend(&cells);
        LayoutUse::Read {
            positions: positions.len(),
            cells: cells.len(),
            added: self.free.len() - before,
            visited_outside,
        }
    }
}

/// One line on the free cells of `plans`: how many read a layout (the cells it added) and
/// which did not, and why.
pub fn free_cells_line<'p>(plans: impl IntoIterator<Item = &'p FloorPlan>) -> String {
    let (mut read, mut added, mut outside) = (0, 0, 0);
    let (mut not_asked, mut no_file, mut refused) = (Vec::new(), Vec::new(), Vec::new());
    for plan in plans {
        match &plan.layout {
            LayoutUse::Read {
                added: a,
                visited_outside: o,
                ..
            } => (read, added, outside) = (read + 1, added + a, outside + o),
            LayoutUse::NotAsked => not_asked.push(plan.scene_num),
            LayoutUse::NoFile => no_file.push(plan.scene_num),
            LayoutUse::Refused(e) => refused.push(e.clone()),
        }
    }
    let names = |scenes: &[i64]| {
        let mut shown: Vec<String> = scenes
            .iter()
            .take(8)
            .map(|s| format!("FloorPlan{s}"))
            .collect();
        if scenes.len() > 8 {
            shown.push(format!("{} more", scenes.len() - 8));
        }
        shown.join(", ")
    };
    let mut parts = Vec::new();
    if read > 0 {
        parts.push(format!(
            "{read} floor plan(s) visited + layout ({added} cells added, {outside} visited cells outside their layouts)"
        ));
    }
    if !not_asked.is_empty() {
        parts.push(format!(
            "{} visited only (no layouts asked for)",
            not_asked.len()
        ));
    }
    if !no_file.is_empty() {
        let n = no_file.len();
        parts.push(format!(
            "{n} visited only (no layout file: {})",
            names(&no_file)
        ));
    }
    if !refused.is_empty() {
        let n = refused.len();
        parts.push(format!(
            "{n} visited only (layout refused; first: {})",
            refused[0]
        ));
    }
    format!("free cells: {}", parts.join("; "))
}

/// What the trajectories under a root tell about one floor plan.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FloorPlan {
    /// `scene_num`.
    pub scene_num: i64,
    /// Every grid cell some expert stood on, and the layout's cells where one was read.
    pub free: BTreeSet<(i32, i32)>,
    /// Whether `free` holds a layout's cells too, and why not.
    pub layout: LayoutUse,
    /// Fixed objects (receptacles, appliances, lamps, faucets): every objectId of the floor plan
    /// some plan acts on whose class is not movable, with its box.
    pub fixed: BTreeMap<String, FixedBox>,
    /// For cells some recorded interaction looked across: the height the cell's obstacle must
    /// stay under for that line of sight to be clear. Other cells that are not free are walls.
    pub ceilings: BTreeMap<(i32, i32), f64>,
}

/// Which rule made a floor plan's free cells.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum LayoutUse {
    /// No layouts folder was given: the cells some expert stood on.
    #[default]
    NotAsked,
    /// The layouts folder has no file for the floor plan: the cells some expert stood on.
    NoFile,
    /// The layout file was refused (the error, in words): the cells some expert stood on.
    Refused(String),
    /// The union of the cells some expert stood on and the layout's cells.
    Read {
        /// Positions in the layout file.
        positions: usize,
        /// The layout's distinct cells.
        cells: usize,
        /// Cells no expert stood on (added to the visited ones).
        added: usize,
        /// Cells some expert stood on that the layout does not hold.
        visited_outside: usize,
    },
}

/// Where a fixed object stands and how large it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedBox {
    /// The position its objectId encodes.
    pub id_position: [f64; 3],
    /// Centre of the box.
    pub centre: [f64; 3],
    /// Half extents of the box.
    pub half: [f64; 3],
    /// Recorded interactions whose bbox the box was estimated from (0: the class table).
    pub sightings: usize,
}

/// One recorded interaction with a fixed object: the recorded bbox back-projected at the depth
/// of the id's position, as world extents along the frame's horizontal axis and the vertical.
#[derive(Debug, Clone, Copy)]
struct Sighting {
    /// The world axis the frame's horizontal runs along (0 for x, 2 for z).
    axis: usize,
    /// Lowest and highest world coordinate the bbox spans along `axis`.
    across: (f64, f64),
    /// Lowest and highest height the bbox spans.
    height: (f64, f64),
    /// Whether the bbox touches the frame's top or bottom edge (the object goes on beyond).
    clipped_top: bool,
    clipped_bottom: bool,
}

/// The plane through a point facing the camera at a pose, on which recorded pixels are read
/// back into the world.
struct ImagePlane {
    camera: [f64; 3],
    axes: [[f64; 3]; 3],
    /// Distance of the plane along the view direction.
    depth: f64,
    focal: f64,
}

impl ImagePlane {
    /// The plane through `at` for the camera of an agent at `pose` with body height `body_y`;
    /// `None` when `at` is less than 10 cm in front of the camera.
    fn new(pose: Pose, body_y: f64, at: [f64; 3]) -> Option<ImagePlane> {
        let camera = camera_at(pose, body_y);
        let axes = camera_axes(pose);
        let depth: f64 = (0..3).map(|i| (at[i] - camera[i]) * axes[0][i]).sum();
        let size = f64::from(FRAME_SIZE as u32);
        let focal = size / 2.0 / (FIELD_OF_VIEW.to_radians() / 2.0).tan();
        (depth >= 0.1).then_some(ImagePlane {
            camera,
            axes,
            depth,
            focal,
        })
    }

    /// The world point on the plane that pixel (`col`, `row`) of the 300x300 frame shows.
    fn point(&self, col: f64, row: f64) -> [f64; 3] {
        let size = f64::from(FRAME_SIZE as u32);
        let (cx, cy) = (col - size / 2.0, size / 2.0 - row);
        let [forward, right, up] = self.axes;
        let d = self.depth;
        std::array::from_fn(|i| {
            self.camera[i]
                + d * forward[i]
                + cx * d / self.focal * right[i]
                + cy * d / self.focal * up[i]
        })
    }
}

fn sighting(pose: Pose, body_y: f64, at: [f64; 3], bbox: [i32; 4]) -> Option<Sighting> {
    let axis = if pose.rotation % 180 == 0 { 0 } else { 2 };
    let plane = ImagePlane::new(pose, body_y, at)?;
    let size = f64::from(FRAME_SIZE as u32);
    let [x1, y1, x2, y2] = bbox.map(f64::from);
    let (a, b) = (plane.point(x1, y1), plane.point(x2 + 1.0, y2 + 1.0));
    Some(Sighting {
        axis,
        across: (a[axis].min(b[axis]), a[axis].max(b[axis])),
        height: (a[1].min(b[1]), a[1].max(b[1])),
        clipped_top: y1 <= 0.0,
        clipped_bottom: y2 >= size - 1.0,
    })
}

/// Lowers the ceilings of the cells between the camera at `pose` and the recorded `point`
/// back-projected to the depth of `at`, so that line of sight is clear.
fn clear_sight(
    ceilings: &mut BTreeMap<(i32, i32), f64>,
    pose: Pose,
    body_y: f64,
    at: [f64; 3],
    point: [i32; 2],
) -> Option<([f64; 3], [f64; 3])> {
    let plane = ImagePlane::new(pose, body_y, at)?;
    let camera = plane.camera;
    let target = plane.point(f64::from(point[0]), f64::from(point[1]));
    let start = Grid::cell_of(camera[0], camera[2]);
    let end = Grid::cell_of(target[0], target[2]);
    let length = ((target[0] - camera[0]).powi(2) + (target[2] - camera[2]).powi(2)).sqrt();
    // Centimetre steps, so each cell's ceiling is the line's lowest point over it.
    let steps = (length / 0.01).ceil().max(1.0) as usize;
    for k in 1..steps {
        let f = k as f64 / steps as f64;
        let p: [f64; 3] = std::array::from_fn(|i| camera[i] + f * (target[i] - camera[i]));
        let cell = Grid::cell_of(p[0], p[2]);
        if cell == start || cell == end {
            continue;
        }
        let e = ceilings.entry(cell).or_insert(WALL_HEIGHT);
        *e = e.min((p[1] - 0.03).max(0.0));
    }
    Some((camera, target))
}

/// Shrinks `b` so that the segment from `from` to `to` stays outside it: of the six cuts that
/// each move one face past the segment's part inside the box, the one keeping most volume.
fn clear_box(b: &mut FixedBox, from: [f64; 3], to: [f64; 3]) {
    let lo: [f64; 3] = std::array::from_fn(|i| b.centre[i] - b.half[i]);
    let hi: [f64; 3] = std::array::from_fn(|i| b.centre[i] + b.half[i]);
    // Slab clipping of the segment against the box.
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..3 {
        let d = to[i] - from[i];
        if d.abs() < 1e-12 {
            if from[i] <= lo[i] || from[i] >= hi[i] {
                return;
            }
            continue;
        }
        let (a, c) = ((lo[i] - from[i]) / d, (hi[i] - from[i]) / d);
        t0 = t0.max(a.min(c));
        t1 = t1.min(a.max(c));
    }
    if t0 >= t1 {
        return;
    }
    let (p, q): ([f64; 3], [f64; 3]) = (
        std::array::from_fn(|i| from[i] + t0 * (to[i] - from[i])),
        std::array::from_fn(|i| from[i] + t1 * (to[i] - from[i])),
    );
    let mut best: Option<([f64; 3], [f64; 3], f64)> = None;
    for i in 0..3 {
        let (low, high) = (p[i].min(q[i]), p[i].max(q[i]));
        for (new_lo, new_hi) in [(lo[i], low - 0.01), (high + 0.01, hi[i])] {
            if new_hi - new_lo < 0.02 {
                continue;
            }
            let mut l = lo;
            let mut h = hi;
            l[i] = new_lo;
            h[i] = new_hi;
            let volume = (0..3).map(|k| h[k] - l[k]).product::<f64>();
            if best.is_none_or(|(_, _, v)| volume > v) {
                best = Some((l, h, volume));
            }
        }
    }
    if let Some((l, h, _)) = best {
        b.centre = std::array::from_fn(|i| (l[i] + h[i]) / 2.0);
        b.half = std::array::from_fn(|i| (h[i] - l[i]) / 2.0);
    }
}

/// One recorded interaction with a fixed object.
#[derive(Debug, Clone, Copy)]
struct Record {
    pose: Pose,
    body_y: f64,
    point: Option<[i32; 2]>,
    bbox: Option<[i32; 4]>,
    /// Whether the object was closed (or does not open): an open door widens the bbox.
    closed: bool,
}

/// The camera of an agent at `pose` whose body is at height `body_y`.
fn camera_at(pose: Pose, body_y: f64) -> [f64; 3] {
    [
        f64::from(pose.gx) * Pose::GRID,
        body_y + CAMERA_HEIGHT,
        f64::from(pose.gz) * Pose::GRID,
    ]
}

/// Whether an objectId names a movable object where the episode starts (not a slice).
fn movable_id(id: &str) -> bool {
    id.split('|').count() == 4
        && ObjectClass::from_object_id(id).is_ok_and(|c| c.props().pickupable)
}

/// Whether an objectId names a fixed object of the floor plan (receptacles, appliances, lamps,
/// faucets, basins); slices and movables come from each episode's own object poses.
fn fixed_id(id: &str) -> bool {
    ObjectClass::from_object_id(id).is_ok_and(|c| {
        !c.props().pickupable && (id.split('|').count() == 4 || c.props().receptacle)
    })
}

/// A recorded line of sight: camera, target point, target id, and the openable or open-topped
/// receptacle the target was put into, which the line looks into.
type Line = ([f64; 3], [f64; 3], String, Option<String>);

/// The floor plans of `trajectories` (any splits), from their recorded experts only.
pub fn floor_plans<'a>(
    trajectories: impl IntoIterator<Item = &'a Trajectory>,
) -> BTreeMap<i64, FloorPlan> {
    let mut survey = Survey::default();
    for t in trajectories {
        survey.follow(t);
    }
    survey.estimate_fixed_boxes();
    survey.clear_lines_of_sight();
    survey.plans
}

/// The floor plans of `trajectories` like [`floor_plans`], each one's free cells also holding
/// the cells of its layout file in the folder `layouts` (`FloorPlanN-layout.npy`) where there
/// is one; a floor plan without a file, or whose file is refused, keeps the visited cells, and
/// its [`FloorPlan::layout`] says so.
pub fn floor_plans_with_layouts<'a>(
    trajectories: impl IntoIterator<Item = &'a Trajectory>,
    layouts: &Path,
) -> BTreeMap<i64, FloorPlan> {
    let mut plans = floor_plans(trajectories);
    for plan in plans.values_mut() {
        let path = layout_file(layouts, plan.scene_num);
        plan.layout = if !path.is_file() {
            LayoutUse::NoFile
        } else {
            match read_layout(&path) {
                Ok(positions) => plan.add_layout(&positions),
                Err(e) => LayoutUse::Refused(e.to_string()),
            }
        };
    }
    plans
}

/// What the recorded experts show of every floor plan, gathered trajectory by trajectory
/// before the fixed boxes are estimated.
#[derive(Default)]
struct Survey {
    plans: BTreeMap<i64, FloorPlan>,
    /// The recorded interactions with each fixed object, by floor plan and objectId.
    records: BTreeMap<(i64, String), Vec<Record>>,
    /// The position each fixed objectId acted on encodes, by floor plan and objectId.
    positions: BTreeMap<(i64, String), [f64; 3]>,
    /// The recorded lines of sight of each floor plan.
    lines: BTreeMap<i64, Vec<Line>>,
}

/// What a trajectory's expert has done so far to the objects it handles.
#[derive(Default)]
struct Handled<'t> {
    /// Objects picked up.
    moved: Vec<&'t str>,
    /// The receptacle each object was last put into.
    put_into: BTreeMap<&'t str, &'t str>,
    /// Openables open now.
    open: Vec<&'t str>,
}

impl<'t> Handled<'t> {
    /// The line of sight of `step`'s interaction with a movable object (lowering the ceilings
    /// it crosses), or `None` for another step. A moved object is where it was last put, as
    /// near as the files tell; the line may cut into that receptacle's estimated box, so that
    /// what it holds shows.
    fn movable_line(
        &self,
        t: &Trajectory,
        step: &LowStep,
        ceilings: &mut BTreeMap<(i32, i32), f64>,
        pose: Pose,
        body_y: f64,
    ) -> Option<Line> {
        let (Some(id), Some(point)) = (step.target_id(), step.point) else {
            return None;
        };
        let at = if self.moved.contains(&id) {
            self.put_into.get(id).and_then(|r| id_position(r))
        } else {
            object_position(t, id)
        };
        if !movable_id(id) {
            return None;
        }
        let (from, to) = clear_sight(ceilings, pose, body_y, at?, point)?;
        let within = self
            .put_into
            .get(id)
            .filter(|_| self.moved.contains(&id))
            .filter(|r| {
                ObjectClass::from_object_id(r).is_ok_and(|c| c.props().openable || open_top(c))
            })
            .map(|r| r.to_string());
        Some((from, to, id.to_string(), within))
    }

    /// Notes what `step` did: a pickup, a put, an open or a close.
    fn note(&mut self, step: &'t LowStep) {
        if let (LowAction::Pickup, Some(id)) = (step.action, step.object_id.as_deref()) {
            self.moved.push(id);
        }
        if let (LowAction::Put, Some(id), Some(r)) = (
            step.action,
            step.object_id.as_deref(),
            step.receptacle_id.as_deref(),
        ) {
            self.put_into.insert(id, r);
        }
        match (step.action, step.object_id.as_deref()) {
            (LowAction::Open, Some(id)) => self.open.push(id),
            (LowAction::Close, Some(id)) => self.open.retain(|&o| o != id),
            _ => {}
        }
    }
}

impl Survey {
    /// Follows the recorded expert of `t`: the cells it stands on, its lines of sight to
    /// movable objects, its interactions with fixed ones and the positions their ids encode.
    fn follow(&mut self, t: &Trajectory) {
        let scene = t.scene.scene_num;
        let plan = self.plans.entry(scene).or_insert_with(|| FloorPlan {
            scene_num: scene,
            ..FloorPlan::default()
        });
        let (mut pose, body_y) = start_pose(&t.scene.init);
        plan.free.insert((pose.gx, pose.gz));
        let mut handled = Handled::default();
        for step in &t.low_actions {
            if step.action.is_navigation() {
                pose = pose.after(step.action);
                plan.free.insert((pose.gx, pose.gz));
            }
            if let Some(line) = handled.movable_line(t, step, &mut plan.ceilings, pose, body_y) {
                self.lines.entry(scene).or_default().push(line);
            }
            if let Some(id) = step.target_id() {
                if fixed_id(id) {
                    self.records
                        .entry((scene, id.to_string()))
                        .or_default()
                        .push(Record {
                            pose,
                            body_y,
                            point: step.point,
                            bbox: step.bbox,
                            closed: !handled.open.contains(&id),
                        });
                }
            }
            handled.note(step);
            for id in [&step.object_id, &step.receptacle_id].into_iter().flatten() {
                if !fixed_id(id) {
                    continue;
                }
                if let Some(at) = id_position(id) {
                    self.positions.insert((scene, id.clone()), at);
                }
            }
        }
    }

    /// Each fixed object's box from its closed sightings, each recorded interaction with it
    /// also a line of sight (lowering the ceilings it crosses).
    fn estimate_fixed_boxes(&mut self) {
        for ((scene, id), at) in std::mem::take(&mut self.positions) {
            let class = id.split('|').next().unwrap_or("");
            let seen = self
                .records
                .get(&(scene, id.clone()))
                .map_or(&[][..], Vec::as_slice);
            let plan = self.plans.get_mut(&scene).expect("plan exists");
            let mut sightings = Vec::new();
            for r in seen {
                if let Some(point) = r.point {
                    if let Some((from, to)) =
                        clear_sight(&mut plan.ceilings, r.pose, r.body_y, at, point)
                    {
                        self.lines
                            .entry(scene)
                            .or_default()
                            .push((from, to, id.clone(), None));
                    }
                }
                if r.closed {
                    sightings.extend(r.bbox.and_then(|b| sighting(r.pose, r.body_y, at, b)));
                }
            }
            let fixed = estimate_box(class, at, &sightings);
            plan.fixed.insert(id, fixed);
        }
    }

    /// No estimated box may block a line of sight the recorded experts had (other than the
    /// openable or bin the line looks into); each line stops 10 cm short of its target, whose
    /// depth is only known to the id's position.
    fn clear_lines_of_sight(&mut self) {
        for (scene, lines) in &self.lines {
            let plan = self.plans.get_mut(scene).expect("plan exists");
            for (from, to, target, within) in lines {
                let length = (0..3)
                    .map(|i| (to[i] - from[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if length < 0.2 {
                    continue;
                }
                let f = (length - 0.1) / length;
                let end: [f64; 3] = std::array::from_fn(|i| from[i] + f * (to[i] - from[i]));
                for (id, b) in plan.fixed.iter_mut() {
                    if id != target && within.as_ref() != Some(id) {
                        clear_box(b, *from, end);
                    }
                }
            }
        }
    }
}

/// A fixed object's box from its sightings: along each axis some sighting measures, the union
/// of what the sightings span (a bbox clipped by the frame edge only gives a lower bound, so the
/// union is the best estimate), no larger than four times the class table's extent and not
/// below the floor; the class table (centred on the id's position) along the other axes.
fn estimate_box(class: &str, at: [f64; 3], seen: &[Sighting]) -> FixedBox {
    let table = fixed_half_size(class);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for s in seen {
        lo[s.axis] = lo[s.axis].min(s.across.0);
        hi[s.axis] = hi[s.axis].max(s.across.1);
        lo[1] = lo[1].min(s.height.0);
        hi[1] = hi[1].max(s.height.1);
    }
    // An object cut off by the frame's top or bottom edge is at least as tall as the table says.
    if lo[1] < hi[1] {
        if seen.iter().any(|s| s.clipped_top) {
            hi[1] = hi[1].max(lo[1] + 2.0 * table[1]);
        }
        if seen.iter().any(|s| s.clipped_bottom) {
            lo[1] = lo[1].min(hi[1] - 2.0 * table[1]);
        }
    }
    // An open-topped bin stands on the floor where its id says so (its id is its base), and its
    // top, seen from above, back-projects too low: it is at least as tall as the table says.
    if open_top_class(class) && at[1] < 0.05 && lo[1] < hi[1] {
        lo[1] = 0.0;
        hi[1] = hi[1].max(2.0 * table[1]);
    }
    let mut centre = at;
    let mut half = table;
    for i in 0..3 {
        if lo[i] < hi[i] {
            let (l, h) = if i == 1 {
                (lo[i].max(0.0), hi[i])
            } else {
                (lo[i], hi[i])
            };
            let limit = 4.0 * table[i];
            let (l, h) = if h - l > 2.0 * limit {
                // Too wide to trust: keep the part nearest the id's position.
                let c = at[i].clamp(l + limit, h - limit);
                (c - limit, c + limit)
            } else {
                (l, h)
            };
            centre[i] = (l + h) / 2.0;
            half[i] = ((h - l) / 2.0).max(0.01);
        }
    }
    FixedBox {
        id_position: at,
        centre,
        half,
        sightings: seen.len(),
    }
}

/// Whether a class name is a bin drawn without a top face (see `render::open_top`).
fn open_top_class(class: &str) -> bool {
    ObjectClass::from_name(class).is_ok_and(open_top)
}

/// Half extents of a fixed object's box by class, metres: estimates of ALFRED's furniture.
pub fn fixed_half_size(class: &str) -> [f64; 3] {
    match class {
        "CounterTop" | "DiningTable" | "Desk" | "Dresser" => [0.3, 0.05, 0.3],
        "SideTable" | "CoffeeTable" | "Ottoman" | "Shelf" => [0.25, 0.05, 0.25],
        "Bed" | "Sofa" => [0.5, 0.1, 0.4],
        "ArmChair" | "Toilet" => [0.25, 0.1, 0.25],
        "Fridge" => [0.3, 0.9, 0.3],
        "Cabinet" | "Drawer" | "Safe" => [0.2, 0.15, 0.2],
        "Microwave" | "CoffeeMachine" => [0.2, 0.15, 0.15],
        "SinkBasin" | "BathtubBasin" | "StoveBurner" => [0.2, 0.04, 0.2],
        "GarbageCan" => [0.15, 0.15, 0.15],
        "Faucet" => [0.03, 0.08, 0.03],
        "DeskLamp" => [0.08, 0.2, 0.08],
        "FloorLamp" => [0.15, 0.6, 0.15],
        _ => [0.15, 0.1, 0.15],
    }
}

/// The world of one ALFRED episode in its rebuilt floor plan: free cells, obstacles on the
/// cells bordering them, the fixed objects, the episode's movable objects each placed in the
/// receptacle below it, lamp states, and the agent at `init_action`.
pub fn replica_world(plan: &FloorPlan, t: &Trajectory) -> World {
    let grid = replica_grid(plan, &furniture_tops(plan, t));
    let (pose, body_y) = start_pose(&t.scene.init);
    let mut world = World::new(grid, pose, body_y);
    world.scene_seed = t.scene.scene_num as u64;
    for (id, b) in &plan.fixed {
        let Ok(class) = ObjectClass::from_object_id(id) else {
            continue;
        };
        world.add_object(id.clone(), class, b.centre, b.half);
    }
    for (class, on) in &t.scene.object_toggles {
        for h in world.handles().collect::<Vec<_>>() {
            if world.object(h).class.name() == class {
                world.object_mut(h).state.on = *on;
            }
        }
    }
    let movables = add_episode_movables(&mut world, t);
    place_in_holders(&mut world, t, movables);
    separate_movables(&mut world);
    fit_fixed_to_movables(&mut world);
    world
}

/// The tops of the non-free cells that are furniture: a cell under an object is furniture
/// whose top is just below the lowest object over it; a cell beside such a cell takes the
/// lowest neighbouring top (furniture is larger than the objects on it). The other non-free
/// cells are walls.
fn furniture_tops(plan: &FloorPlan, t: &Trajectory) -> BTreeMap<(i32, i32), f64> {
    let mut tops: BTreeMap<(i32, i32), f64> = BTreeMap::new();
    for b in plan.fixed.values() {
        note_box_top(&mut tops, &plan.free, b.centre, b.half);
    }
    for p in &t.scene.object_poses {
        let class = p.object_name.split('_').next().unwrap_or("");
        note_box_top(
            &mut tops,
            &plan.free,
            p.position,
            posed_half_size(class, p.rotation[1]),
        );
    }
    let mut grown = tops.clone();
    for (&(x, z), &top) in &tops {
        for dz in -1..=1 {
            for dx in -1..=1 {
                let cell = (x + dx, z + dz);
                if plan.free.contains(&cell) || tops.contains_key(&cell) {
                    continue;
                }
                let e = grown.entry(cell).or_insert(top);
                *e = e.min(top);
            }
        }
    }
    grown
}

/// Lowers to the bottom of the box at `at` with half extents `half` the top of every non-free
/// cell whose centre the box covers, and of the cell of the box's centre.
fn note_box_top(
    tops: &mut BTreeMap<(i32, i32), f64>,
    free: &BTreeSet<(i32, i32)>,
    at: [f64; 3],
    half: [f64; 3],
) {
    let top = (at[1] - half[1]).max(0.0);
    let (lo, hi) = (
        Grid::cell_of(at[0] - half[0], at[2] - half[2]),
        Grid::cell_of(at[0] + half[0], at[2] + half[2]),
    );
    let centre = Grid::cell_of(at[0], at[2]);
    let cells = (lo.0..=hi.0)
        .flat_map(|x| (lo.1..=hi.1).map(move |z| (x, z)))
        .filter(|&(x, z)| {
            (f64::from(x) * Pose::GRID - at[0]).abs() <= half[0]
                && (f64::from(z) * Pose::GRID - at[2]).abs() <= half[2]
        })
        .chain([centre]);
    for cell in cells {
        if !free.contains(&cell) {
            let e = tops.entry(cell).or_insert(top);
            *e = e.min(top);
        }
    }
}

/// The grid of a replica: it covers every cell the data says anything about, and a ring of wall
/// around; a non-free cell is an obstacle of its furniture top (`tops`) or a wall, under its
/// ceiling.
fn replica_grid(plan: &FloorPlan, tops: &BTreeMap<(i32, i32), f64>) -> Grid {
    let known = || {
        plan.free
            .iter()
            .chain(tops.keys())
            .chain(plan.ceilings.keys())
    };
    let min_x = known().map(|c| c.0).min().unwrap_or(0) - 1;
    let max_x = known().map(|c| c.0).max().unwrap_or(0) + 1;
    let min_z = known().map(|c| c.1).min().unwrap_or(0) - 1;
    let max_z = known().map(|c| c.1).max().unwrap_or(0) + 1;
    let (width, depth) = ((max_x - min_x + 1) as usize, (max_z - min_z + 1) as usize);
    let mut grid = Grid::open(min_x, min_z, width, depth);
    for z in min_z..min_z + depth as i32 {
        for x in min_x..min_x + width as i32 {
            if !plan.free.contains(&(x, z)) {
                let height = tops
                    .get(&(x, z))
                    .copied()
                    .unwrap_or(WALL_HEIGHT)
                    .min(plan.ceilings.get(&(x, z)).copied().unwrap_or(WALL_HEIGHT));
                grid.set(x, z, Cell::Obstacle { height });
            }
        }
    }
    grid
}

/// Adds the episode's movable objects from `scene.object_poses`; returns each one's handle
/// with its recorded position.
fn add_episode_movables(world: &mut World, t: &Trajectory) -> Vec<(ObjectHandle, [f64; 3])> {
    let mut movables = Vec::new();
    for pose in &t.scene.object_poses {
        let class_name = pose.object_name.split('_').next().unwrap_or("");
        let Ok(class) = ObjectClass::from_name(class_name) else {
            continue;
        };
        let p = pose.position;
        let id = format!("{class_name}|{:+06.2}|{:+06.2}|{:+06.2}", p[0], p[1], p[2]);
        let half = posed_half_size(class_name, pose.rotation[1]);
        // Some classes' recorded position is their base; none sinks into the floor.
        let at = [p[0], p[1].max(half[1]), p[2]];
        let h = world.add_object(id, class, at, half);
        // AI2-THOR's laptops and boxes start open: the experts only ever close them.
        if class_name == "Laptop" || class_name == "Box" {
            world.object_mut(h).state.open = true;
        }
        if t.scene.dirty_and_empty && class.props().cleanable {
            world.object_mut(h).state.dirty = true;
        }
        movables.push((h, p));
    }
    movables
}

/// Puts each of `movables` (handle and recorded position) in the receptacle holding it, once
/// every object stands: a fork may be in a cup as well as on a counter.
fn place_in_holders(world: &mut World, t: &Trajectory, movables: Vec<(ObjectHandle, [f64; 3])>) {
    let receptacles: Vec<ObjectHandle> = world
        .handles()
        .filter(|&h| world.object(h).class.props().receptacle)
        .collect();
    for (h, recorded) in movables {
        let (class, at) = (world.object(h).class, world.object(h).position);
        let candidates: Vec<ObjectHandle> = receptacles
            .iter()
            .copied()
            .filter(|&r| r != h && !world.ancestors(r).contains(&h))
            .collect();
        let mut held_by = holder(world, &candidates, class, at, true);
        // The expert picks it up without opening what seems to hold it: it is not inside.
        if let Some(r) = held_by.filter(|&r| world.object(r).class.props().openable) {
            let opened_before = |step: usize| {
                t.low_actions[..step].iter().any(|s| {
                    s.action == LowAction::Open
                        && s.object_id.as_deref() == Some(world.object(r).id.as_str())
                })
            };
            if first_pickup(t, class.name(), recorded).is_some_and(|k| !opened_before(k)) {
                held_by = holder(world, &candidates, class, at, false);
            }
        }
        if let Some(r) = held_by {
            world.object_mut(r).contents.push(h);
            world.object_mut(h).parent = Some(r);
        }
    }
}

/// Movable positions are recorded and their sizes come from a class table, so two movables
/// whose footprints overlap at about one height (neither holding the other) are smaller than
/// the table says: both shrink about their centres, in proportion, along the horizontal axis
/// where they overlap least, until they touch (keeping at least 5% of their size).
fn separate_movables(world: &mut World) {
    let movable: Vec<ObjectHandle> = world
        .handles()
        .filter(|&h| world.object(h).class.props().pickupable)
        .collect();
    for (k, &a) in movable.iter().enumerate() {
        for &b in &movable[k + 1..] {
            if world.ancestors(a).contains(&b) || world.ancestors(b).contains(&a) {
                continue;
            }
            let (oa, ob) = (world.object(a), world.object(b));
            let gap = |i: usize| (oa.position[i] - ob.position[i]).abs();
            let overlap = |i: usize| oa.half_size[i] + ob.half_size[i] - gap(i);
            // Side by side on one surface: footprints overlap and heights come within 5 cm.
            if overlap(0) <= 0.0 || overlap(2) <= 0.0 || overlap(1) <= -0.05 {
                continue;
            }
            let axis = if overlap(0) < overlap(2) { 0 } else { 2 };
            let total = oa.half_size[axis] + ob.half_size[axis];
            let scale = (gap(axis) / total).max(0.05);
            world.object_mut(a).half_size[axis] *= scale;
            world.object_mut(b).half_size[axis] *= scale;
        }
    }
}

/// A movable object's half extents when turned by `yaw` degrees about the vertical: the class
/// table's x and z swap for a quarter turn; other turns keep the table (a box turned by 45
/// degrees would be drawn as its much larger bounding box).
fn posed_half_size(class: &str, yaw: f64) -> [f64; 3] {
    let [hx, hy, hz] = movable_half_size(class);
    if (yaw.rem_euclid(180.0) - 90.0).abs() < 5.0 {
        [hz, hy, hx]
    } else {
        [hx, hy, hz]
    }
}

/// The step at which `t` first picks up the object of `class` that starts at `at` (its id's
/// coordinates within 5 cm of `at`).
fn first_pickup(t: &Trajectory, class: &str, at: [f64; 3]) -> Option<usize> {
    t.low_actions.iter().position(|s| {
        s.action == LowAction::Pickup
            && s.object_id.as_deref().is_some_and(|id| {
                id.split('|').count() == 4
                    && id.split('|').next() == Some(class)
                    && id_position(id).is_some_and(|q| {
                        (0..3).map(|i| (q[i] - at[i]).powi(2)).sum::<f64>() < 0.05 * 0.05
                    })
            })
    })
}

/// The receptacle holding a movable of `class` at `p`: with `may_be_inside`, an openable one
/// whose box contains it, else the highest open (not openable) one below it whose footprint
/// contains it, else the nearest open one below it within 0.3 m of its footprint; else none, as
/// when the furniture it rests on is never acted on and so is not rebuilt.
fn holder(
    world: &World,
    receptacles: &[ObjectHandle],
    class: ObjectClass,
    p: [f64; 3],
    may_be_inside: bool,
) -> Option<ObjectHandle> {
    let accepting = || {
        receptacles
            .iter()
            .copied()
            .filter(move |&r| world.object(r).class.accepts(class))
    };
    let within = |r: ObjectHandle, axes: &[usize], margin: f64| {
        let o = world.object(r);
        axes.iter()
            .all(|&i| (p[i] - o.position[i]).abs() <= o.half_size[i] + margin)
    };
    let bottom = |r: ObjectHandle| world.object(r).position[1] - world.object(r).half_size[1];
    let top = |r: ObjectHandle| world.object(r).position[1] + world.object(r).half_size[1];
    let inside = accepting()
        .filter(|&r| {
            may_be_inside && world.object(r).class.props().openable && within(r, &[0, 1, 2], 0.05)
        })
        .min_by(|&a, &b| {
            let volume = |r: ObjectHandle| world.object(r).half_size.iter().product::<f64>();
            volume(a).total_cmp(&volume(b))
        });
    if inside.is_some() {
        return inside;
    }
    let under = accepting()
        .filter(|&r| {
            // A cup or a plate holds only what stands within its own rim.
            let margin = if world.object(r).class.props().pickupable {
                0.0
            } else {
                0.1
            };
            !world.object(r).class.props().openable
                && within(r, &[0, 2], margin)
                && bottom(r) <= p[1]
                && top(r) <= p[1] + 0.1
        })
        .max_by(|&a, &b| top(a).total_cmp(&top(b)));
    if under.is_some() {
        return under;
    }
    accepting()
        .filter(|&r| {
            let props = world.object(r).class.props();
            !props.openable
                && !props.pickupable
                && world.object(r).position[1] <= p[1] + 0.05
                && within(r, &[0, 2], 0.3)
        })
        .min_by(|&a, &b| {
            let d = |r: ObjectHandle| {
                let q = world.object(r).position;
                (q[0] - p[0]).powi(2) + (q[2] - p[2]).powi(2) + 0.25 * (q[1] - p[1]).powi(2)
            };
            d(a).total_cmp(&d(b))
        })
}

/// Shrinks the box `lo..hi` out of the box `r_lo..r_hi` by moving the one face that keeps most
/// of its volume (and at least 2 cm along that axis); unchanged if no face can.
fn give_way(lo: &mut [f64; 3], hi: &mut [f64; 3], r_lo: [f64; 3], r_hi: [f64; 3]) {
    let mut best: Option<(usize, bool, f64)> = None;
    for i in 0..3 {
        for upper in [false, true] {
            let (l, h) = if upper {
                (lo[i], r_lo[i])
            } else {
                (r_hi[i], hi[i])
            };
            if h - l < 0.02 {
                continue;
            }
            let volume = (h - l)
                * (0..3)
                    .filter(|&k| k != i)
                    .map(|k| hi[k] - lo[k])
                    .product::<f64>();
            if best.is_none_or(|(_, _, v)| volume > v) {
                best = Some((i, upper, volume));
            }
        }
    }
    match best {
        Some((i, true, _)) => hi[i] = r_lo[i],
        Some((i, false, _)) => lo[i] = r_hi[i],
        None => {}
    }
}

/// Fixed boxes are estimates and movable positions are recorded, so no fixed box may cut into a
/// movable object (other than one an openable receptacle holds, as a closed fridge hides its
/// contents by the rules, not by geometry, or one an open-topped bin holds). A fixed box
/// cutting into what it holds, or into a movable whose centre is above its own, loses its part
/// above the movable's bottom; cutting into a movable
/// in a closed box below its centre (a plate in a cabinet under a counter), its part below the
/// movable's top; cutting into anything else, the one face moves that keeps most of the box. It
/// keeps at least 2 cm.
fn fit_fixed_to_movables(world: &mut World) {
    let handles: Vec<ObjectHandle> = world.handles().collect();
    let (fixed, movable): (Vec<_>, Vec<_>) = handles
        .into_iter()
        .partition(|&h| !world.object(h).class.props().pickupable);
    for f in fixed {
        let class = world.object(f).class;
        let keeps_contents = class.props().openable || open_top(class);
        for &m in &movable {
            if keeps_contents && world.ancestors(m).contains(&f) {
                continue;
            }
            let (fo, mo) = (world.object(f), world.object(m));
            let cuts = (0..3).all(|i| {
                (fo.position[i] - mo.position[i]).abs() < fo.half_size[i] + mo.half_size[i]
            });
            if !cuts {
                continue;
            }
            let mut lo: [f64; 3] = std::array::from_fn(|i| fo.position[i] - fo.half_size[i]);
            let mut hi: [f64; 3] = std::array::from_fn(|i| fo.position[i] + fo.half_size[i]);
            let m_lo: [f64; 3] = std::array::from_fn(|i| mo.position[i] - mo.half_size[i]);
            let m_hi: [f64; 3] = std::array::from_fn(|i| mo.position[i] + mo.half_size[i]);
            let rests_on = world.ancestors(m).contains(&f);
            // Something inside a closed box lies under the furniture above it.
            let boxed = world
                .ancestors(m)
                .iter()
                .any(|&a| a != f && world.object(a).class.props().openable);
            if rests_on || !boxed && mo.position[1] >= fo.position[1] {
                // What it holds rests on its top, which must not hide it from above.
                hi[1] = m_lo[1].max(lo[1] + 0.02);
                if hi[1] > m_lo[1] {
                    (lo[1], hi[1]) = (m_lo[1] - 0.02, m_lo[1]);
                }
            } else if boxed && mo.position[1] < fo.position[1] {
                lo[1] = m_hi[1].min(hi[1] - 0.02);
                if lo[1] < m_hi[1] {
                    (lo[1], hi[1]) = (m_hi[1], m_hi[1] + 0.02);
                }
            } else {
                // Anything else beside it: move the one face that keeps most of the box.
                give_way(&mut lo, &mut hi, m_lo, m_hi);
            }
            let o = world.object_mut(f);
            o.position = std::array::from_fn(|i| (lo[i] + hi[i]) / 2.0);
            o.half_size = std::array::from_fn(|i| (hi[i] - lo[i]) / 2.0);
        }
    }
}
