//! ALFRED's own episodes in the simulator (issue 4, first part): floor plans rebuilt from the
//! trajectory files, episode worlds in them, and the camera model checked against the recorded
//! interaction points. Expert replay in these worlds is not built yet.
//!
//! `floor_plans` gathers, per floor plan, every cell an expert stood on and every fixed object a
//! plan acts on; `replica_world` builds one episode's world from that and its own object poses.
//!
//! `camera_check` replays each trajectory's start pose (`init_action`) and navigation actions,
//! and for every pickup of an object that has not moved yet projects the object's position
//! (its `scene.object_poses` entry, matched to the objectId by class and position) with the
//! simulator's camera, comparing the result with the recorded `point`.

use std::collections::{BTreeMap, BTreeSet};

use hacr_alfred::{InitPose, Trajectory};
use hacr_types::{LowAction, ObjectClass, Pose};

use crate::procedural::movable_half_size;
use crate::visibility::project;
use crate::world::{Cell, Grid, ObjectHandle, World, CAMERA_HEIGHT, WALL_HEIGHT};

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
                    let camera = [
                        f64::from(pose.gx) * Pose::GRID,
                        body_y + CAMERA_HEIGHT,
                        f64::from(pose.gz) * Pose::GRID,
                    ];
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
    let class = id.split('|').next()?;
    let near = t
        .scene
        .object_poses
        .iter()
        .filter(|p| p.object_name.split('_').next() == Some(class))
        .map(|p| {
            let d = (0..3)
                .map(|i| (p.position[i] - at[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            (d, p.position)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0));
    Some(match near {
        Some((d, p)) if d < 0.05 => p,
        _ => at,
    })
}

/// What the trajectories under a root tell about one floor plan.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FloorPlan {
    /// `scene_num`.
    pub scene_num: i64,
    /// Every grid cell some expert stood on.
    pub free: BTreeSet<(i32, i32)>,
    /// Fixed objects (receptacles, appliances, lamps, faucets): every objectId of the floor plan
    /// some plan acts on whose class is not movable, at the position the id encodes.
    pub fixed: BTreeMap<String, [f64; 3]>,
}

/// The floor plans of `trajectories` (any splits), from their recorded experts only.
pub fn floor_plans<'a>(
    trajectories: impl IntoIterator<Item = &'a Trajectory>,
) -> BTreeMap<i64, FloorPlan> {
    let mut plans: BTreeMap<i64, FloorPlan> = BTreeMap::new();
    for t in trajectories {
        let plan = plans.entry(t.scene.scene_num).or_insert_with(|| FloorPlan {
            scene_num: t.scene.scene_num,
            ..FloorPlan::default()
        });
        let (mut pose, _) = start_pose(&t.scene.init);
        plan.free.insert((pose.gx, pose.gz));
        for step in &t.low_actions {
            if step.action.is_navigation() {
                pose = pose.after(step.action);
                plan.free.insert((pose.gx, pose.gz));
            }
            for id in [&step.object_id, &step.receptacle_id].into_iter().flatten() {
                let Ok(class) = ObjectClass::from_object_id(id) else {
                    continue;
                };
                // Slices and movables come from each episode's own object poses.
                if class.props().pickupable
                    || id.split('|').count() > 4 && !class.props().receptacle
                {
                    continue;
                }
                if let Some(at) = id_position(id) {
                    plan.fixed.insert(id.clone(), at);
                }
            }
        }
    }
    plans
}

/// Half extents of a fixed object's box by class, metres: estimates of ALFRED's furniture.
pub fn fixed_half_size(class: &str) -> [f64; 3] {
    match class {
        "CounterTop" | "DiningTable" | "Desk" | "Dresser" => [0.3, 0.05, 0.3],
        "SideTable" | "CoffeeTable" | "Ottoman" | "Shelf" => [0.25, 0.05, 0.25],
        "Bed" | "Sofa" => [0.5, 0.1, 0.4],
        "ArmChair" | "Toilet" => [0.25, 0.1, 0.25],
        "Fridge" => [0.3, 0.5, 0.3],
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
    let (min_x, max_x) = plan
        .free
        .iter()
        .fold((i32::MAX, i32::MIN), |(a, b), &(x, _)| (a.min(x), b.max(x)));
    let (min_z, max_z) = plan
        .free
        .iter()
        .fold((i32::MAX, i32::MIN), |(a, b), &(_, z)| (a.min(z), b.max(z)));
    let (min_x, min_z) = (min_x - 1, min_z - 1);
    let (width, depth) = ((max_x - min_x + 2) as usize, (max_z - min_z + 2) as usize);
    let mut grid = Grid::open(min_x, min_z, width, depth);
    for z in min_z..min_z + depth as i32 {
        for x in min_x..min_x + width as i32 {
            if !plan.free.contains(&(x, z)) {
                grid.set(
                    x,
                    z,
                    Cell::Obstacle {
                        height: WALL_HEIGHT,
                    },
                );
            }
        }
    }
    let (pose, body_y) = start_pose(&t.scene.init);
    let mut world = World::new(grid, pose, body_y);
    world.scene_seed = t.scene.scene_num as u64;
    for (id, &at) in &plan.fixed {
        let Ok(class) = ObjectClass::from_object_id(id) else {
            continue;
        };
        let half = fixed_half_size(class.name());
        // Fixed furniture stands on its cells: they block walking but not the view above.
        let (gx, gz) = Grid::cell_of(at[0], at[2]);
        if !plan.free.contains(&(gx, gz)) {
            world.grid.set(
                gx,
                gz,
                Cell::Obstacle {
                    height: (at[1] - half[1]).max(0.0),
                },
            );
        }
        world.add_object(id.clone(), class, at, half);
    }
    for (class, on) in &t.scene.object_toggles {
        for h in world.handles().collect::<Vec<_>>() {
            if world.object(h).class.name() == class {
                world.object_mut(h).state.on = *on;
            }
        }
    }
    let receptacles: Vec<ObjectHandle> = world
        .handles()
        .filter(|&h| world.object(h).class.props().receptacle)
        .collect();
    for pose in &t.scene.object_poses {
        let class_name = pose.object_name.split('_').next().unwrap_or("");
        let Ok(class) = ObjectClass::from_name(class_name) else {
            continue;
        };
        let p = pose.position;
        let id = format!("{class_name}|{:+06.2}|{:+06.2}|{:+06.2}", p[0], p[1], p[2]);
        let h = world.add_object(id, class, p, movable_half_size(class_name));
        // The receptacle below: the one accepting the class whose centre is nearest, under it.
        let below = receptacles
            .iter()
            .copied()
            .filter(|&r| {
                world.object(r).class.accepts(class) && world.object(r).position[1] <= p[1] + 0.05
            })
            .min_by(|&a, &b| {
                let d = |r: ObjectHandle| {
                    let q = world.object(r).position;
                    (q[0] - p[0]).powi(2) + (q[2] - p[2]).powi(2) + 0.25 * (q[1] - p[1]).powi(2)
                };
                d(a).total_cmp(&d(b))
            });
        if let Some(r) = below {
            world.object_mut(r).contents.push(h);
            world.object_mut(h).parent = Some(r);
        }
        if t.scene.dirty_and_empty && class.props().cleanable {
            world.object_mut(h).state.dirty = true;
        }
    }
    world
}
