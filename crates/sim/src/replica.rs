//! ALFRED's own episodes in the simulator (issue 4, first part): the camera model checked
//! against the recorded interaction points.
//!
//! `camera_check` replays each trajectory's start pose (`init_action`) and navigation actions,
//! and for every pickup of an object that has not moved yet projects the object's position
//! (its `scene.object_poses` entry, matched to the objectId by class and position) with the
//! simulator's camera, comparing the result with the recorded `point`.

use hacr_alfred::{InitPose, Trajectory};
use hacr_types::{LowAction, Pose};

use crate::visibility::project;
use crate::world::CAMERA_HEIGHT;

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
