//! What a replayed expert saw before one of its steps, in words: where the recorded point
//! lands, which object the replay aims at and why it may not be visible, and where every
//! instance of the target's class stands. For `cargo xtask render --alfred --task --step`.

use hacr_alfred::Trajectory;
use hacr_types::{ObjectClass, FRAME_SIZE};

use crate::render::{render, render_sight, Frame};
use crate::replay::{object_at_point, replay_prefix};
use crate::replica::FloorPlan;
use crate::visibility::{camera_axes, project, why_hidden};
use crate::world::{Grid, World};

/// The view before step `step` of a replay, and what it shows.
#[derive(Debug, Clone)]
pub struct StepView {
    /// The world before the step.
    pub world: World,
    /// The rendered view (`size` pixels square), the recorded point marked with a red cross.
    pub frame: Frame,
    /// Lines describing the recorded point and the target's class's instances.
    pub details: Vec<String>,
    /// One line: the pose, the next action, the aim, the failures so far, the classes in view.
    pub summary: String,
}

/// The classes with a pixel in `frame`, in order, comma-separated.
pub fn classes_in_view(world: &World, frame: &Frame) -> String {
    let seen: std::collections::BTreeSet<&str> = (0..frame.size * frame.size)
        .filter_map(|i| frame.object_at(i / frame.size, i % frame.size))
        .map(|h| world.object(h).class.name())
        .collect();
    seen.into_iter().collect::<Vec<_>>().join(", ")
}

/// The objects of `world`, the agent's pose and the classes in `frame`, in one line.
pub fn view_line(world: &World, frame: &Frame) -> String {
    let (pose, objects) = (world.agent.pose, world.handles().count());
    format!(
        "{objects} objects, agent at ({}, {}) facing {} looking {}; in view: {}",
        pose.gx,
        pose.gz,
        pose.rotation,
        pose.horizon,
        classes_in_view(world, frame)
    )
}

/// Replays `t` in `plan` up to step `step` (`step` <= the number of low actions) and describes
/// the view, rendered at `size` pixels.
pub fn step_view(plan: &FloorPlan, t: &Trajectory, step: usize, size: usize) -> StepView {
    let (replay, world) = replay_prefix(plan, t, step);
    let mut frame = render(&world, world.agent.pose, size, &world.palette());
    let next = t.low_actions.get(step);
    let mut details = Vec::new();
    if let Some(point) = next.and_then(|s| s.point) {
        mark(&mut frame, point, size);
        details.extend(point_line(&world, point));
    }
    let class = next
        .and_then(|s| s.target_id())
        .and_then(|id| ObjectClass::from_object_id(id).ok());
    // At an interaction: which object the replay would aim at, and whether it is visible.
    let aim = next.filter(|s| s.action.is_interaction()).and_then(|s| {
        let point = s.point?;
        Some(match object_at_point(&world, class?, s.action, point) {
            None => format!("no {} in view", class?.name()),
            Some(h) => match why_hidden(&world, h) {
                None => format!("aims at {} (visible)", world.object(h).id),
                Some(why) => format!("aims at {}, not visible: {why}", world.object(h).id),
            },
        })
    });
    if let Some(class) = class {
        details.extend(instance_lines(&world, plan, class, size));
    }
    let pose = world.agent.pose;
    let summary = format!(
        "{} step {step}: agent at ({}, {}) facing {} looking {}; next: {}{}; failed so far: {}; in view: {}",
        t.key,
        pose.gx,
        pose.gz,
        pose.rotation,
        pose.horizon,
        next.map_or("end".to_string(), |s| format!(
            "{} {}",
            s.action.alfred_name(),
            s.target_id().unwrap_or("")
        )),
        aim.map_or(String::new(), |a| format!(" ({a})")),
        replay.failures.len(),
        classes_in_view(&world, &frame)
    );
    StepView {
        world,
        frame,
        details,
        summary,
    }
}

/// Marks the recorded `point` (in 300x300 pixels) with a red cross on a `size` frame.
fn mark(frame: &mut Frame, point: [i32; 2], size: usize) {
    let scale = size as f64 / FRAME_SIZE as f64;
    let (x, y) = (
        (f64::from(point[0]) * scale) as i64,
        (f64::from(point[1]) * scale) as i64,
    );
    for d in -6i64..=6 {
        for (c, r) in [(x + d, y), (x, y + d)] {
            if (0..size as i64).contains(&c) && (0..size as i64).contains(&r) {
                frame.rgb[r as usize * size + c as usize] = [255, 0, 0];
            }
        }
    }
}

/// What the recorded point shows: an object, or a wall, floor or furniture cell, and where.
fn point_line(world: &World, point: [i32; 2]) -> Option<String> {
    let n = FRAME_SIZE;
    let (col, row) = (
        point[0].clamp(0, n as i32 - 1) as usize,
        point[1].clamp(0, n as i32 - 1) as usize,
    );
    let sight = render_sight(world, world.agent.pose, n);
    let depth = f64::from(sight.depth[row * n + col]);
    if !depth.is_finite() {
        return None;
    }
    let what = sight
        .object_at(row, col)
        .map_or("no object".to_string(), |h| world.object(h).id.clone());
    let [forward, right, up] = camera_axes(world.agent.pose);
    let focal = n as f64 / 2.0 / (30f64).to_radians().tan();
    let (cx, cy) = (
        col as f64 + 0.5 - n as f64 / 2.0,
        n as f64 / 2.0 - row as f64 - 0.5,
    );
    let camera = world.agent.camera();
    let p: [f64; 3] = std::array::from_fn(|i| {
        camera[i] + depth * (forward[i] + cx / focal * right[i] + cy / focal * up[i])
    });
    let cell = Grid::cell_of(p[0], p[2]);
    Some(format!(
        "the recorded point shows {what} at depth {depth:.2} m: ({:.2}, {:.2}, {:.2}), cell {cell:?} = {:?}",
        p[0],
        p[1],
        p[2],
        world.grid.cell(cell.0, cell.1)
    ))
}

/// Every instance of `class`: where it is, what holds it, whether it is visible and what shows
/// where its centre would be, and a fixed object's box as the floor plan estimated it.
fn instance_lines(world: &World, plan: &FloorPlan, class: ObjectClass, size: usize) -> Vec<String> {
    let boxed = |id: &str, c: [f64; 3], h: [f64; 3]| {
        format!(
            "{id} (box ({:.2}, {:.2}, {:.2}) half ({:.2}, {:.2}, {:.2}))",
            c[0], c[1], c[2], h[0], h[1], h[2]
        )
    };
    let mut lines = Vec::new();
    for h in world.handles().filter(|&h| world.object(h).class == class) {
        let o = world.object(h);
        let holder = o.parent.map_or("nothing".to_string(), |p| {
            let r = world.object(p);
            boxed(&r.id, r.position, r.half_size)
        });
        let mut why = why_hidden(world, h).map_or("visible".into(), |w| w.to_string());
        let pose = world.agent.pose;
        if let Some((col, row)) = project(world.agent.camera(), pose, o.position, size as f64) {
            let (col, row) = (col.round() as i64, row.round() as i64);
            let n = size as i64;
            if (0..n).contains(&col) && (0..n).contains(&row) {
                let sight = render_sight(world, pose, size);
                let at = sight.object_at(row as usize, col as usize);
                let depth = sight.depth[row as usize * size + col as usize];
                let what = at.map_or("wall or floor".to_string(), |a| world.object(a).id.clone());
                why.push_str(&format!(" (its centre shows {what} at depth {depth:.2} m)"));
            }
        }
        // A fixed object's box as the floor plan estimated it, before movables cut it.
        let estimate = plan.fixed.get(&o.id).map_or(String::new(), |b| {
            format!(
                "; floor-plan box ({:.2}, {:.2}, {:.2}) half ({:.2}, {:.2}, {:.2}) from {} sightings",
                b.centre[0], b.centre[1], b.centre[2], b.half[0], b.half[1], b.half[2], b.sightings
            )
        });
        let p = o.position;
        let s = o.half_size;
        lines.push(format!(
            "{} at ({:.2}, {:.2}, {:.2}), half ({:.2}, {:.2}, {:.2}), in {holder}: {why}{estimate}",
            o.id, p[0], p[1], p[2], s[0], s[1], s[2]
        ));
    }
    lines
}
