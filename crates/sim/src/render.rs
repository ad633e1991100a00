//! The egocentric camera: a software rasteriser of boxes giving RGB, depth and instance ids.
//!
//! The scene is the floor, the walls around the grid, one box per obstacle cell and one box per
//! existing object (an open openable shows its far faces instead of its near ones, so its
//! contents show).
//! Faces are clipped at the near plane, projected with the pinhole model of alfred-facts.md §1
//! (60 degrees, square frame) and filled with a depth test; depth and the face's texture
//! coordinates are interpolated perspective-correctly.
//!
//! Appearance is meant not to give the class away pixel by pixel: classes share a small palette
//! of base hues, each instance shifts its colour, a per-class pattern (stripes, checks, dots or
//! plain) at a per-class scale modulates it, and walls, floor and light colour vary per floor plan.

use std::collections::BTreeMap;

use hacr_types::{
    fnv1a_64, InstanceFrame, Panorama, Picture, Pose, RgbFrame, SeededRng, NO_INSTANCE,
};

use crate::visibility::camera_axes;
use crate::world::{Cell, ObjectHandle, World, FIELD_OF_VIEW, WALL_HEIGHT};

/// One rendered view.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width and height in pixels.
    pub size: usize,
    /// Row-major RGB.
    pub rgb: Vec<[u8; 3]>,
    /// Distance along the camera axis, metres; infinite where nothing was drawn.
    pub depth: Vec<f32>,
    /// [`ObjectHandle::instance_id`] of the object seen, or [`NO_INSTANCE`].
    pub instance: Vec<u32>,
}

impl Frame {
    /// The RGB frame a policy sees.
    pub fn rgb_frame(&self) -> RgbFrame {
        RgbFrame {
            size: self.size,
            pixels: self.rgb.clone(),
        }
    }

    /// The RGB frame a policy sees, taking the pixels.
    pub fn into_rgb_frame(self) -> RgbFrame {
        RgbFrame {
            size: self.size,
            pixels: self.rgb,
        }
    }

    /// The ground-truth instances of the frame, with the class `world` gives each instance seen.
    pub fn instance_frame(&self, world: &World) -> InstanceFrame {
        let mut classes = BTreeMap::new();
        for &id in &self.instance {
            if let Some(h) = ObjectHandle::from_instance_id(id) {
                classes.entry(id).or_insert_with(|| world.object(h).class);
            }
        }
        InstanceFrame {
            size: self.size,
            ids: self.instance.clone(),
            classes,
        }
    }

    /// The object seen at a pixel.
    pub fn object_at(&self, row: usize, col: usize) -> Option<ObjectHandle> {
        ObjectHandle::from_instance_id(self.instance[row * self.size + col])
    }
}

/// Colours of one floor plan: walls, floor, obstacles and the light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Palette {
    wall: [f32; 3],
    floor: [f32; 3],
    obstacle: [f32; 3],
    light: [f32; 3],
}

impl Palette {
    /// The palette of a floor plan, drawn from its seed.
    pub fn for_scene(seed: u64) -> Palette {
        let mut rng = SeededRng::derive(seed, 0x7061_6c65);
        let mut colour = |lo: f64, hi: f64| {
            let mut c = [0f32; 3];
            for v in &mut c {
                *v = (lo + (hi - lo) * rng.unit_f64()) as f32;
            }
            c
        };
        let wall = colour(0.55, 0.9);
        let floor = colour(0.25, 0.6);
        let obstacle = colour(0.3, 0.7);
        let light = colour(0.8, 1.0);
        Palette {
            wall,
            floor,
            obstacle,
            light,
        }
    }
}

/// Base hues shared by many classes: the class is not in the colour alone.
const HUES: [[f32; 3]; 8] = [
    [0.80, 0.25, 0.20],
    [0.85, 0.65, 0.25],
    [0.35, 0.65, 0.30],
    [0.25, 0.45, 0.80],
    [0.60, 0.40, 0.70],
    [0.75, 0.75, 0.70],
    [0.45, 0.32, 0.22],
    [0.30, 0.30, 0.32],
];

/// What a face looks like.
#[derive(Clone, Copy)]
struct Material {
    colour: [f32; 3],
    /// 0 plain, 1 stripes, 2 checks, 3 dots.
    pattern: u8,
    /// Pattern periods per metre.
    scale: f32,
}

fn class_material(world: &World, handle: ObjectHandle) -> Material {
    let o = world.object(handle);
    let class_hash = fnv1a_64(o.class.name().as_bytes());
    let instance_hash = fnv1a_64(o.id.as_bytes());
    let hue = HUES[(class_hash % HUES.len() as u64) as usize];
    let mut rng = SeededRng::new(instance_hash);
    let mut colour = hue;
    for c in &mut colour {
        *c = (*c + (rng.unit_f64() as f32 - 0.5) * 0.3).clamp(0.05, 1.0);
    }
    Material {
        colour,
        pattern: ((class_hash >> 8) % 4) as u8,
        scale: 8.0 + ((class_hash >> 16) % 24) as f32,
    }
}

/// `x.floor()` as an integer without a libm call (`floorf` is not inlined on the baseline
/// x86-64 target, and it was a twentieth of a replica render).
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    if (t as f32) > x {
        t - 1
    } else {
        t
    }
}

fn shade(material: Material, u: f32, v: f32, normal_light: f32, light: [f32; 3]) -> [u8; 3] {
    let (pu, pv) = (u * material.scale, v * material.scale);
    let texture = match material.pattern {
        1 => {
            if floor_i64(pu) % 2 == 0 {
                1.0
            } else {
                0.75
            }
        }
        2 => {
            if (floor_i64(pu) + floor_i64(pv)) % 2 == 0 {
                1.0
            } else {
                0.7
            }
        }
        3 => {
            // `fract` without the libm `truncf`: the same value, x - trunc(x).
            let (fu, fv) = (pu - (pu as i64) as f32 - 0.5, pv - (pv as i64) as f32 - 0.5);
            if fu * fu + fv * fv < 0.08 {
                0.6
            } else {
                1.0
            }
        }
        _ => 1.0,
    };
    let k = texture * normal_light;
    let mut out = [0u8; 3];
    for i in 0..3 {
        out[i] = ((material.colour[i] * light[i] * k).clamp(0.0, 1.0) * 255.0) as u8;
    }
    out
}

/// A convex planar polygon to draw: world-space corners, texture coordinates, appearance.
struct Face {
    corners: [[f64; 3]; 4],
    uv: [[f32; 2]; 4],
    material: Material,
    /// Diffuse factor of the face's orientation.
    light: f32,
    instance: u32,
}

/// The six faces of an axis-aligned box, each with its outward normal axis and sign.
fn box_faces(centre: [f64; 3], half: [f64; 3]) -> Vec<(usize, f64, [[f64; 3]; 4])> {
    let mut faces = Vec::with_capacity(6);
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(sa, sb)| {
                let mut p = centre;
                p[axis] += sign * half[axis];
                p[a] += sa * half[a];
                p[b] += sb * half[b];
                p
            });
            faces.push((axis, sign, corners));
        }
    }
    faces
}

/// Diffuse factor of a face with this outward normal: top faces brightest.
fn face_light(axis: usize, sign: f64) -> f32 {
    match (axis, sign > 0.0) {
        (1, true) => 1.0,
        (1, false) => 0.45,
        (0, _) => 0.8,
        _ => 0.65,
    }
}

/// Texture coordinates of a face's corners: the two in-plane world axes, in metres.
fn face_uv(axis: usize, corners: &[[f64; 3]; 4]) -> [[f32; 2]; 4] {
    let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
    corners.map(|p| [p[a] as f32, p[b] as f32])
}

/// Every face the camera could see, for a world and a floor plan palette.
fn scene_faces(
    world: &World,
    palette: &Palette,
    camera: [f64; 3],
    skip: Option<ObjectHandle>,
) -> Vec<Face> {
    let mut faces = Vec::new();
    room_faces(world, palette, &mut faces);
    obstacle_faces(world, palette, &mut faces);
    object_faces(world, camera, skip, &mut faces);
    faces
}

/// Half the side of a grid cell, metres.
const HALF_CELL: f64 = 0.125;

/// The material of the floor and of obstacle cells: checks of `colour`.
fn checked(colour: [f32; 3]) -> Material {
    Material {
        colour,
        pattern: 2,
        scale: 4.0,
    }
}

/// Pushes the floor and the four walls around the grid.
fn room_faces(world: &World, palette: &Palette, faces: &mut Vec<Face>) {
    let g = &world.grid;
    let (x0, z0) = (
        f64::from(g.min_gx) * 0.25 - HALF_CELL,
        f64::from(g.min_gz) * 0.25 - HALF_CELL,
    );
    let (x1, z1) = (x0 + g.width as f64 * 0.25, z0 + g.depth as f64 * 0.25);
    let floor = [[x0, 0.0, z0], [x1, 0.0, z0], [x1, 0.0, z1], [x0, 0.0, z1]];
    faces.push(Face {
        uv: face_uv(1, &floor),
        corners: floor,
        material: checked(palette.floor),
        light: 1.0,
        instance: 0,
    });
    let h = WALL_HEIGHT;
    for (axis, corners) in [
        (2, [[x0, 0.0, z0], [x1, 0.0, z0], [x1, h, z0], [x0, h, z0]]),
        (2, [[x0, 0.0, z1], [x1, 0.0, z1], [x1, h, z1], [x0, h, z1]]),
        (0, [[x0, 0.0, z0], [x0, 0.0, z1], [x0, h, z1], [x0, h, z0]]),
        (0, [[x1, 0.0, z0], [x1, 0.0, z1], [x1, h, z1], [x1, h, z0]]),
    ] {
        faces.push(Face {
            uv: face_uv(axis, &corners),
            corners,
            material: Material {
                colour: palette.wall,
                pattern: 0,
                scale: 1.0,
            },
            light: face_light(axis, 1.0),
            instance: 0,
        });
    }
}

/// Pushes the faces of obstacle cells not taken by furniture (a receptacle or appliance box
/// over the cell's centre draws itself): only the faces towards a free cell or up.
fn obstacle_faces(world: &World, palette: &Palette, faces: &mut Vec<Face>) {
    let g = &world.grid;
    let furnished = furnished_cells(world);
    let furnished =
        |gx: i32, gz: i32| furnished[(gz - g.min_gz) as usize * g.width + (gx - g.min_gx) as usize];
    for gz in g.min_gz..g.min_gz + g.depth as i32 {
        for gx in g.min_gx..g.min_gx + g.width as i32 {
            let Cell::Obstacle { height } = g.cell(gx, gz) else {
                continue;
            };
            if furnished(gx, gz) {
                continue;
            }
            let centre = [f64::from(gx) * 0.25, height / 2.0, f64::from(gz) * 0.25];
            for (axis, sign, corners) in box_faces(centre, [HALF_CELL, height / 2.0, HALF_CELL]) {
                let neighbour = match (axis, sign > 0.0) {
                    (0, true) => Some((gx + 1, gz)),
                    (0, false) => Some((gx - 1, gz)),
                    (2, true) => Some((gx, gz + 1)),
                    (2, false) => Some((gx, gz - 1)),
                    (1, true) => None,
                    _ => continue,
                };
                if let Some((nx, nz)) = neighbour {
                    if !g.is_free(nx, nz) {
                        continue;
                    }
                }
                faces.push(Face {
                    uv: face_uv(axis, &corners),
                    corners,
                    material: checked(palette.obstacle),
                    light: face_light(axis, sign),
                    instance: 0,
                });
            }
        }
    }
}

/// Pushes the faces of every existing object but `skip` that the camera can see.
fn object_faces(
    world: &World,
    camera: [f64; 3],
    skip: Option<ObjectHandle>,
    faces: &mut Vec<Face>,
) {
    for handle in world.handles() {
        if Some(handle) == skip {
            continue;
        }
        let o = world.object(handle);
        let open_front = o.class.props().openable && o.state.open;
        let material = class_material(world, handle);
        for (axis, sign, corners) in box_faces(o.position, o.half_size) {
            // Skip faces turned away from the camera (back faces); an open openable instead
            // drops the faces turned towards it (its door, and its top or bottom when seen from
            // above or below), so what it holds shows.
            let facing = (camera[axis] - o.position[axis]) * sign > o.half_size[axis];
            if facing == open_front {
                continue;
            }
            // Bins have no lid: their contents show from above.
            if axis == 1 && sign > 0.0 && open_top(o.class) {
                continue;
            }
            faces.push(Face {
                uv: face_uv(axis, &corners),
                corners,
                material,
                light: face_light(axis, sign),
                instance: handle.instance_id(),
            });
        }
    }
}

/// For each cell of the grid (row-major as `Grid::cells`), whether a receptacle or appliance
/// box lies over its centre. Each object marks the cells its box can reach, each tested with
/// the same comparison a cell-by-object search would make.
fn furnished_cells(world: &World) -> Vec<bool> {
    let g = &world.grid;
    let mut out = vec![false; g.width * g.depth];
    for h in world.handles() {
        let o = world.object(h);
        if o.class.props().pickupable {
            continue;
        }
        let range = |centre: f64, half: f64, min: i32, len: usize| {
            let lo = (((centre - half) / 0.25).floor() as i32 - 1).max(min);
            let hi = (((centre + half) / 0.25).ceil() as i32 + 1).min(min + len as i32 - 1);
            lo..=hi
        };
        for gz in range(o.position[2], o.half_size[2], g.min_gz, g.depth) {
            for gx in range(o.position[0], o.half_size[0], g.min_gx, g.width) {
                let (x, z) = (f64::from(gx) * 0.25, f64::from(gz) * 0.25);
                if (x - o.position[0]).abs() <= o.half_size[0]
                    && (z - o.position[2]).abs() <= o.half_size[2]
                {
                    out[(gz - g.min_gz) as usize * g.width + (gx - g.min_gx) as usize] = true;
                }
            }
        }
    }
    out
}

/// Containers drawn without a top face, so what they hold shows from above. (Basins keep theirs:
/// a replica basin sits in its counter's box, whose top would show through.)
pub(crate) fn open_top(class: hacr_types::ObjectClass) -> bool {
    matches!(class.name(), "GarbageCan" | "LaundryHamper")
}

/// Renders the view from `pose` (the agent's body height and the world's objects) at `size`
/// pixels square, with the floor plan's `palette`.
pub fn render(world: &World, pose: Pose, size: usize, palette: &Palette) -> Frame {
    let faces = scene_faces(world, palette, camera_of(world, pose), None);
    let mut frame = Frame::blank(size);
    rasterize(&faces, world, pose, palette, &mut frame, Target::All);
    frame
}

/// The RGB of [`render`]'s frame alone: what an encoder reads, without the instance ids.
pub fn render_rgb(world: &World, pose: Pose, size: usize, palette: &Palette) -> RgbFrame {
    let faces = scene_faces(world, palette, camera_of(world, pose), None);
    let mut frame = Frame::blank(size);
    rasterize(&faces, world, pose, palette, &mut frame, Target::Rgb);
    frame.into_rgb_frame()
}

/// Like [`render`] but only depth and instance ids (the RGB stays black): what the mask rule and
/// the visibility check need, at a fraction of the cost.
pub fn render_instances(world: &World, pose: Pose, size: usize) -> Frame {
    let palette = Palette::for_scene(0);
    let faces = scene_faces(world, &palette, camera_of(world, pose), None);
    let mut frame = Frame::blank(size);
    rasterize(&faces, world, pose, &palette, &mut frame, Target::Instances);
    frame
}

/// Like [`render_instances`] but without the held object: what visibility sees. AI2-THOR's
/// visibility rays pass through the object in hand, so it hides nothing it covers on screen.
pub fn render_sight(world: &World, pose: Pose, size: usize) -> Frame {
    let palette = Palette::for_scene(0);
    let faces = scene_faces(world, &palette, camera_of(world, pose), world.agent.held);
    let mut frame = Frame::blank(size);
    rasterize(&faces, world, pose, &palette, &mut frame, Target::Instances);
    frame
}

/// What a rasterisation writes besides depth.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    /// RGB and instance ids.
    All,
    /// Instance ids only.
    Instances,
    /// RGB only (the instance buffer is left as it is).
    Rgb,
}

/// The camera's position when the agent stands at `pose`.
fn camera_of(world: &World, pose: Pose) -> [f64; 3] {
    let mut agent = world.agent;
    agent.pose = pose;
    agent.camera()
}

impl Frame {
    /// A frame with nothing drawn: black, infinitely far, no instance.
    fn blank(size: usize) -> Frame {
        Frame {
            size,
            rgb: vec![[0, 0, 0]; size * size],
            depth: vec![f32::INFINITY; size * size],
            instance: vec![NO_INSTANCE; size * size],
        }
    }
}

/// Draws `faces` seen from `pose` into `frame` (depth-tested against what it holds).
fn rasterize(
    faces: &[Face],
    world: &World,
    pose: Pose,
    palette: &Palette,
    frame: &mut Frame,
    target: Target,
) {
    let size = frame.size;
    let camera = camera_of(world, pose);
    let [forward, right, up] = camera_axes(pose);
    let focal = size as f64 / 2.0 / (FIELD_OF_VIEW.to_radians() / 2.0).tan();
    let near = 0.02;
    // Objects were listed last: drawing them first lets the depth test skip the walls and
    // floor behind them before any shading.
    for face in faces.iter().rev() {
        // Camera space (right, up, forward) with texture coordinates, clipped at the near plane.
        let verts: [([f64; 3], [f32; 2]); 4] = std::array::from_fn(|i| {
            let p = face.corners[i];
            let d = [p[0] - camera[0], p[1] - camera[1], p[2] - camera[2]];
            let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
            ([dot(right), dot(up), dot(forward)], face.uv[i])
        });
        let verts = &verts[..];
        // A face wholly behind the camera or outside one side of the view draws nothing.
        if verts.iter().all(|(c, _)| c[2] < near) || outside_frustum(verts, focal, size) {
            continue;
        }
        let clipped = clip_near(verts, near);
        if clipped.len() < 3 {
            continue;
        }
        let screen: Vec<[f64; 5]> = clipped
            .iter()
            .map(|(c, uv)| {
                let w = 1.0 / c[2];
                [
                    size as f64 / 2.0 + focal * c[0] * w,
                    size as f64 / 2.0 - focal * c[1] * w,
                    w,
                    f64::from(uv[0]) * w,
                    f64::from(uv[1]) * w,
                ]
            })
            .collect();
        for i in 1..screen.len() - 1 {
            fill_triangle(
                frame,
                [screen[0], screen[i], screen[i + 1]],
                face,
                palette.light,
                target,
            );
        }
    }
}

/// Whether every corner of a face (camera space) lies beyond one of the four side planes of
/// the view frustum, so that no pixel of it can show. The test is in camera space, so corners
/// behind the camera count correctly; it is conservative (a face it keeps may still draw
/// nothing).
fn outside_frustum(verts: &[([f64; 3], [f32; 2])], focal: f64, size: usize) -> bool {
    // A point shows in column x when |x_cam| <= z * (size / 2) / focal; the same for rows.
    let slope = size as f64 / 2.0 / focal;
    let beyond = |f: &dyn Fn(&[f64; 3]) -> bool| verts.iter().all(|(c, _)| f(c));
    beyond(&|c| c[0] > c[2] * slope)
        || beyond(&|c| c[0] < -c[2] * slope)
        || beyond(&|c| c[1] > c[2] * slope)
        || beyond(&|c| c[1] < -c[2] * slope)
}

/// Sutherland-Hodgman clipping of a polygon to `z >= near` in camera space.
fn clip_near(verts: &[([f64; 3], [f32; 2])], near: f64) -> Vec<([f64; 3], [f32; 2])> {
    let mut out = Vec::with_capacity(verts.len() + 2);
    for i in 0..verts.len() {
        let (a, b) = (verts[i], verts[(i + 1) % verts.len()]);
        let (ina, inb) = (a.0[2] >= near, b.0[2] >= near);
        if ina {
            out.push(a);
        }
        if ina != inb {
            let t = (near - a.0[2]) / (b.0[2] - a.0[2]);
            let lerp = |x: f64, y: f64| x + t * (y - x);
            let p = [lerp(a.0[0], b.0[0]), lerp(a.0[1], b.0[1]), near];
            let uv = [
                lerp(f64::from(a.1[0]), f64::from(b.1[0])) as f32,
                lerp(f64::from(a.1[1]), f64::from(b.1[1])) as f32,
            ];
            out.push((p, uv));
        }
    }
    out
}

/// An affine function of the pixel position, `a x + b y + c`, as its three coefficients.
type Affine = (f64, f64, f64);

/// Fills one screen-space triangle of (x, y, 1/z, u/z, v/z) vertices with a depth test.
///
/// The barycentric weights are affine in the pixel position, so each row solves for the span
/// where all three are non-negative and walks only that span.
fn fill_triangle(
    frame: &mut Frame,
    v: [[f64; 5]; 3],
    face: &Face,
    light: [f32; 3],
    target: Target,
) {
    let size = frame.size as f64;
    let area =
        (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1]);
    if area.abs() < 1e-12 {
        return;
    }
    let Some((min_y, max_y)) = triangle_rows(&v, size) else {
        return;
    };
    let w = [
        vertex_weight(&v, area, 1, 2),
        vertex_weight(&v, area, 2, 0),
        vertex_weight(&v, area, 0, 1),
    ];
    let (za, zb, zc) = interpolated(&w, &v, 2);
    let (ua, ub, uc) = interpolated(&w, &v, 3);
    let (ta, tb, tc) = interpolated(&w, &v, 4);
    let n = frame.size;
    for py in min_y..max_y {
        let y = py as f64 + 0.5;
        let Some((start, end)) = row_span(&w, y, size) else {
            continue;
        };
        let row = py * n;
        for px in start..end {
            let x = px as f64 + 0.5;
            let inv_z = za * x + zb * y + zc;
            if inv_z <= 0.0 {
                continue;
            }
            let depth = (1.0 / inv_z) as f32;
            let i = row + px;
            if depth >= frame.depth[i] {
                continue;
            }
            frame.depth[i] = depth;
            if target != Target::Rgb {
                frame.instance[i] = face.instance;
            }
            if target != Target::Instances {
                let u = ((ua * x + ub * y + uc) / inv_z) as f32;
                let t = ((ta * x + tb * y + tc) / inv_z) as f32;
                frame.rgb[i] = shade(face.material, u, t, face.light, light);
            }
        }
    }
}

/// The rows a triangle covers in a frame `size` pixels high, as a half-open range of row
/// indices; `None` when it covers none.
#[inline]
fn triangle_rows(v: &[[f64; 5]; 3], size: f64) -> Option<(usize, usize)> {
    let min_y = v
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0);
    let max_y = v
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .min(size);
    if min_y >= max_y {
        return None;
    }
    Some((min_y as usize, max_y as usize))
}

/// The barycentric weight of the vertex opposite the edge from vertex `j` to vertex `k`, as an
/// affine function of the pixel position: w(x, y) = a x + b y + c.
#[inline]
fn vertex_weight(v: &[[f64; 5]; 3], area: f64, j: usize, k: usize) -> Affine {
    let (xj, yj, xk, yk) = (v[j][0], v[j][1], v[k][0], v[k][1]);
    let a = (yj - yk) / area;
    let b = (xk - xj) / area;
    let c = (xj * yk - xk * yj) / area;
    (a, b, c)
}

/// Attribute `k` of the vertices interpolated with the weights `w`: affine too,
/// q = qa x + qb y + qc.
#[inline]
fn interpolated(w: &[Affine; 3], v: &[[f64; 5]; 3], k: usize) -> Affine {
    let (mut qa, mut qb, mut qc) = (0.0, 0.0, 0.0);
    for (i, &(a, b, c)) in w.iter().enumerate() {
        qa += a * v[i][k];
        qb += b * v[i][k];
        qc += c * v[i][k];
    }
    (qa, qb, qc)
}

/// The pixel columns of row centre `y` where every weight of `w` is non-negative, as a
/// half-open range clipped to a frame `size` pixels wide; `None` when there are none.
#[inline]
fn row_span(w: &[Affine; 3], y: f64, size: f64) -> Option<(usize, usize)> {
    let (mut lo, mut hi) = (0.0f64, size);
    for &(a, b, c) in w {
        let rest = b * y + c;
        if a.abs() < 1e-15 {
            if rest < 0.0 {
                lo = hi;
            }
        } else if a > 0.0 {
            lo = lo.max(-rest / a);
        } else {
            hi = hi.min(-rest / a);
        }
    }
    if lo >= hi {
        return None;
    }
    let start = (lo - 0.5).ceil().max(0.0) as usize;
    let end = ((hi - 0.5).floor() + 1.0).min(size) as usize;
    Some((start, end))
}

/// The poses of HACR's panoramic input: the agent's own view, then RotateLeft, RotateRight,
/// LookUp and LookDown of it. Pitches past the action limits are rendered all the same.
/// The five panoramic views from the agent's pose, rendered without moving it.
pub fn panorama(world: &World, size: usize) -> Panorama<Frame> {
    let palette = world.palette();
    // The five views share the camera's position, so they share the faces it can see.
    let faces = scene_faces(world, &palette, world.agent.camera(), None);
    Panorama::from_fn(|view| {
        let mut frame = Frame::blank(size);
        rasterize(
            &faces,
            world,
            view.pose(world.agent.pose),
            &palette,
            &mut frame,
            Target::All,
        );
        frame
    })
}

/// The RGB of the five panoramic views at `size` pixels square: what an encoder reads, the
/// same pixels as [`panorama`]'s frames without their instance ids.
pub fn panorama_rgb(world: &World, size: usize) -> Panorama<RgbFrame> {
    let palette = world.palette();
    let faces = scene_faces(world, &palette, world.agent.camera(), None);
    let mut frame = Frame::blank(size);
    Panorama::from_fn(|view| {
        frame.rgb.fill([0, 0, 0]);
        frame.depth.fill(f32::INFINITY);
        rasterize(
            &faces,
            world,
            view.pose(world.agent.pose),
            &palette,
            &mut frame,
            Target::Rgb,
        );
        frame.rgb_frame()
    })
}

/// Frames of one size side by side, left to right, as one picture; `pixel` gives the colour of
/// a frame's pixel by its row-major index (its RGB, or its instance in false colour, say).
pub fn side_by_side(frames: &[&Frame], pixel: impl Fn(&Frame, usize) -> [u8; 3]) -> Picture {
    let size = frames.first().map_or(0, |f| f.size);
    let width = size * frames.len();
    let pixels = (0..width * size)
        .map(|i| {
            let (row, x) = (i / width, i % width);
            pixel(frames[x / size], row * size + x % size)
        })
        .collect();
    Picture {
        width,
        height: size,
        pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_side_by_side_keep_their_rows() {
        let frame = |colour: u8| Frame {
            size: 2,
            rgb: (0..4).map(|i| [colour, i, 0]).collect(),
            depth: vec![1.0; 4],
            instance: vec![NO_INSTANCE; 4],
        };
        let (left, right) = (frame(1), frame(2));
        let picture = side_by_side(&[&left, &right], |f, i| f.rgb[i]);
        assert_eq!((picture.width, picture.height), (4, 2));
        let row = |r: usize| picture.pixels[r * 4..(r + 1) * 4].to_vec();
        assert_eq!(row(0), [[1, 0, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0]]);
        assert_eq!(row(1), [[1, 2, 0], [1, 3, 0], [2, 2, 0], [2, 3, 0]]);
    }
}
