//! Whether the agent can interact with an object: ALFRED's `visible` flag.
//!
//! Two tests, the cheap one first. [`in_sight`]: the object exists, is not hidden inside a closed
//! openable receptacle, the nearest point of its box is within 1.5 m of the agent's body (the
//! vertical from the floor to the camera, as AI2-THOR's capsule test measures it), and its box
//! reaches into the 60-degree square view frustum (no frustum plane has all eight corners
//! beyond it). [`is_visible`]: in sight,
//! and at least one pixel of the object shows in the 300 x 300 instance frame drawn without the
//! object in hand, so walls, furniture and other objects occlude it exactly as they do on screen
//! (AI2-THOR's visibility rays pass through the held object).

use hacr_types::{Pose, FRAME_SIZE};

use crate::render::render_sight;

use crate::world::{ObjectHandle, World, FIELD_OF_VIEW, VISIBILITY_DISTANCE};

/// Camera axes for a yaw and pitch (alfred-facts.md §1): forward, right and up.
pub fn camera_axes(pose: Pose) -> [[f64; 3]; 3] {
    let (yaw, pitch) = (
        f64::from(pose.rotation).to_radians(),
        f64::from(pose.horizon).to_radians(),
    );
    let forward = [
        yaw.sin() * pitch.cos(),
        -pitch.sin(),
        yaw.cos() * pitch.cos(),
    ];
    let right = [yaw.cos(), 0.0, -yaw.sin()];
    let up = [
        yaw.sin() * pitch.sin(),
        pitch.cos(),
        yaw.cos() * pitch.sin(),
    ];
    [forward, right, up]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Where a world point lands in a square frame of `size` pixels: (column, row), or `None`
/// behind the camera.
pub fn project(camera: [f64; 3], pose: Pose, point: [f64; 3], size: f64) -> Option<(f64, f64)> {
    let [forward, right, up] = camera_axes(pose);
    let d = [
        point[0] - camera[0],
        point[1] - camera[1],
        point[2] - camera[2],
    ];
    let depth = dot(d, forward);
    if depth <= 1e-6 {
        return None;
    }
    let focal = size / 2.0 / (FIELD_OF_VIEW.to_radians() / 2.0).tan();
    Some((
        size / 2.0 + focal * dot(d, right) / depth,
        size / 2.0 - focal * dot(d, up) / depth,
    ))
}

/// Distance from the agent's vertical axis, from the floor up to the camera, to the nearest
/// point of the box at `centre` with `half` extents: AI2-THOR finds interactable objects with a
/// capsule of radius 1.5 m around the agent's body, so an object below the camera counts by its
/// horizontal distance.
fn reach_distance(camera: [f64; 3], centre: [f64; 3], half: [f64; 3]) -> f64 {
    let gap = |i: usize| ((camera[i] - centre[i]).abs() - half[i]).max(0.0);
    let above = (centre[1] - half[1] - camera[1]).max(0.0);
    (gap(0).powi(2) + gap(2).powi(2) + above.powi(2)).sqrt()
}

/// ALFRED's `visible` for one object: in sight and on screen (see the module documentation).
pub fn is_visible(world: &World, handle: ObjectHandle) -> bool {
    why_hidden(world, handle).is_none()
}

/// Why an object is not visible, or `None` when it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hidden {
    /// It no longer exists (sliced, say).
    Gone,
    /// A closed openable receptacle holds it.
    InsideClosed,
    /// The nearest point of its box is this many metres from the agent (more than 1.5).
    TooFar(f64),
    /// Its box lies wholly outside the view frustum.
    OutOfSight,
    /// In sight, but other objects cover every pixel of it.
    Covered,
}

impl std::fmt::Display for Hidden {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Hidden::Gone => write!(f, "it no longer exists"),
            Hidden::InsideClosed => write!(f, "it is inside a closed receptacle"),
            Hidden::TooFar(d) => write!(f, "it is {d:.2} m away"),
            Hidden::OutOfSight => write!(f, "it is out of the frame"),
            Hidden::Covered => write!(f, "other objects cover it"),
        }
    }
}

/// The reason `handle` is not visible (see [`is_visible`]), `None` when it is.
pub fn why_hidden(world: &World, handle: ObjectHandle) -> Option<Hidden> {
    if let Some(h) = sight_problem(world, handle) {
        return Some(h);
    }
    let frame = render_sight(world, world.agent.pose, FRAME_SIZE);
    let want = handle.instance_id();
    (!frame.instance.contains(&want)).then_some(Hidden::Covered)
}

/// The geometric part of visibility, without rendering (see the module documentation).
pub fn in_sight(world: &World, handle: ObjectHandle) -> bool {
    sight_problem(world, handle).is_none()
}

fn sight_problem(world: &World, handle: ObjectHandle) -> Option<Hidden> {
    let o = world.object(handle);
    if !o.exists {
        return Some(Hidden::Gone);
    }
    let hidden = world.ancestors(handle).into_iter().any(|a| {
        let a = world.object(a);
        a.class.props().openable && !a.state.open
    });
    if hidden {
        return Some(Hidden::InsideClosed);
    }
    let camera = world.agent.camera();
    let distance = reach_distance(camera, o.position, o.half_size);
    if distance > VISIBILITY_DISTANCE {
        return Some(Hidden::TooFar(distance));
    }
    // The box is out of the frame when all eight corners lie beyond one plane of the view
    // frustum (behind the camera, or past the left, right, top or bottom edge).
    let [forward, right, up] = camera_axes(world.agent.pose);
    let tan = (FIELD_OF_VIEW.to_radians() / 2.0).tan();
    let corners: Vec<[f64; 3]> = (0..8)
        .map(|k| {
            std::array::from_fn(|i| {
                let sign = if k >> i & 1 == 1 { 1.0 } else { -1.0 };
                o.position[i] + sign * o.half_size[i] - camera[i]
            })
        })
        .collect();
    let beyond = |outside: &dyn Fn([f64; 3]) -> bool| corners.iter().all(|&c| outside(c));
    let depth = |c: [f64; 3]| dot(c, forward);
    let seen = !beyond(&|c| depth(c) <= 1e-3)
        && !beyond(&|c| dot(c, right) > tan * depth(c))
        && !beyond(&|c| dot(c, right) < -tan * depth(c))
        && !beyond(&|c| dot(c, up) > tan * depth(c))
        && !beyond(&|c| dot(c, up) < -tan * depth(c));
    (!seen).then_some(Hidden::OutOfSight)
}
