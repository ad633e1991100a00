//! Simulator commands: `render` writes what the agent sees as a PNG.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hacr_sim::{generate_room, panorama, render, Frame, RoomType};

/// Room types on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RoomKind {
    /// A kitchen (ALFRED floor plans 1-30).
    Kitchen,
    /// A living room (201-230).
    LivingRoom,
    /// A bedroom (301-330).
    Bedroom,
    /// A bathroom (401-430).
    Bathroom,
}

impl RoomKind {
    fn room_type(self) -> RoomType {
        match self {
            RoomKind::Kitchen => RoomType::Kitchen,
            RoomKind::LivingRoom => RoomType::LivingRoom,
            RoomKind::Bedroom => RoomType::Bedroom,
            RoomKind::Bathroom => RoomType::Bathroom,
        }
    }
}

/// Arguments of `render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Room type of the procedural scene.
    #[arg(long, value_enum, default_value = "kitchen")]
    room: RoomKind,
    /// Seed of the procedural scene.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frame width and height in pixels (300 is ALFRED's).
    #[arg(long, default_value_t = 300)]
    size: usize,
    /// Also write the five panoramic views (ego, RotateLeft, RotateRight, LookUp, LookDown) side
    /// by side to `<out stem>-panorama.png`.
    #[arg(long)]
    panorama: bool,
    /// Also write the instance ids as false colours to `<out stem>-instances.png`.
    #[arg(long)]
    instances: bool,
    /// Render an ALFRED episode's replica scene instead of a procedural room: the ALFRED root
    /// (`json_2.1.0/...`) whose trajectories rebuild the floor plans. Needs `--task`.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// With `--alfred`: the episode, by task id (`trial_...`) or key (`<task folder>/<trial>`).
    #[arg(long, requires = "alfred")]
    task: Option<String>,
    /// With `--alfred`: show the pose before low action K (0 = the start) of the replayed
    /// expert; at an interaction the recorded point is marked with a red cross.
    #[arg(long, default_value_t = 0, requires = "task")]
    step: usize,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `render`.
pub fn render_command(args: RenderArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (8..=1024).contains(&args.size),
        "--size must be 8..=1024, got {}",
        args.size
    );
    if args.alfred.is_some() {
        return render_replica(&args);
    }
    let room = generate_room(args.room.room_type(), args.seed);
    let world = &room.world;
    let frame = render(world, world.agent.pose, args.size, &world.palette());
    write_frames_png(&args.out, &[&frame], |f, i| f.rgb[i])?;
    let pose = world.agent.pose;
    eprintln!(
        "{:?} seed {}: {} objects, agent at ({}, {}) facing {} looking {}; in view: {}",
        args.room,
        args.seed,
        world.handles().count(),
        pose.gx,
        pose.gz,
        pose.rotation,
        pose.horizon,
        in_view(world, &frame)
    );
    write_extras(&args, world, &frame)
}

/// The classes with a pixel in `frame`, in order, comma-separated.
fn in_view(world: &hacr_sim::World, frame: &Frame) -> String {
    let seen: std::collections::BTreeSet<&str> = frame
        .instance
        .iter()
        .filter(|&&id| id != hacr_sim::NO_INSTANCE)
        .map(|&id| world.objects[id as usize - 1].class.name())
        .collect();
    seen.into_iter().collect::<Vec<_>>().join(", ")
}

/// The instance and panorama PNGs that `--instances` and `--panorama` ask for.
fn write_extras(args: &RenderArgs, world: &hacr_sim::World, frame: &Frame) -> anyhow::Result<()> {
    if args.instances {
        let path = sibling(&args.out, "instances");
        write_frames_png(&path, &[frame], |f, i| false_colour(f.instance[i]))?;
    }
    if args.panorama {
        let views = panorama(world, args.size);
        let refs: Vec<&Frame> = views.iter().collect();
        write_frames_png(&sibling(&args.out, "panorama"), &refs, |f, i| f.rgb[i])?;
    }
    Ok(())
}

/// `render --alfred --task --step`: the replayed expert's view before step K.
fn render_replica(args: &RenderArgs) -> anyhow::Result<()> {
    let data = crate::common::resolve_data(args.alfred.as_deref(), false)?;
    let task = args.task.as_deref().context("--alfred needs --task")?;
    let replicas = crate::common::load_replicas(&data)?;
    let (_, t) = replicas.find(task).with_context(|| {
        format!(
            "no trajectory with task id or key {task} under {}",
            data.source
        )
    })?;
    anyhow::ensure!(
        args.step <= t.low_actions.len(),
        "--step {} is past the end: {} has {} low actions",
        args.step,
        t.key,
        t.low_actions.len()
    );
    let plan = replicas
        .plan(t.scene.scene_num)
        .expect("every loaded trajectory's floor plan is rebuilt");
    let (replay, world) = hacr_sim::replay_prefix(plan, t, args.step);
    let mut frame = render(&world, world.agent.pose, args.size, &world.palette());
    let next = t.low_actions.get(args.step);
    let scale = args.size as f64 / hacr_types::FRAME_SIZE as f64;
    if let Some(point) = next.and_then(|s| s.point) {
        let (x, y) = (
            (f64::from(point[0]) * scale) as i64,
            (f64::from(point[1]) * scale) as i64,
        );
        for d in -6i64..=6 {
            for (c, r) in [(x + d, y), (x, y + d)] {
                if (0..args.size as i64).contains(&c) && (0..args.size as i64).contains(&r) {
                    frame.rgb[r as usize * args.size + c as usize] = [255, 0, 0];
                }
            }
        }
    }
    write_frames_png(&args.out, &[&frame], |f, i| f.rgb[i])?;
    // What the recorded point shows: an object, or a wall, floor or furniture cell.
    if let Some(point) = next.and_then(|s| s.point) {
        let n = hacr_types::FRAME_SIZE;
        let (col, row) = (
            point[0].clamp(0, n as i32 - 1) as usize,
            point[1].clamp(0, n as i32 - 1) as usize,
        );
        let sight = hacr_sim::render_sight(&world, world.agent.pose, n);
        let depth = f64::from(sight.depth[row * n + col]);
        let what = sight
            .object_at(row, col)
            .map_or("no object".to_string(), |h| world.object(h).id.clone());
        if depth.is_finite() {
            let [forward, right, up] = hacr_sim::camera_axes(world.agent.pose);
            let focal = n as f64 / 2.0 / (30f64).to_radians().tan();
            let (cx, cy) = (
                col as f64 + 0.5 - n as f64 / 2.0,
                n as f64 / 2.0 - row as f64 - 0.5,
            );
            let camera = world.agent.camera();
            let p: [f64; 3] = std::array::from_fn(|i| {
                camera[i] + depth * (forward[i] + cx / focal * right[i] + cy / focal * up[i])
            });
            let cell = hacr_sim::Grid::cell_of(p[0], p[2]);
            eprintln!(
                "  the recorded point shows {what} at depth {depth:.2} m: ({:.2}, {:.2}, {:.2}), cell {cell:?} = {:?}",
                p[0], p[1], p[2], world.grid.cell(cell.0, cell.1)
            );
        }
    }
    // At an interaction: which object the replay would aim at, and whether it is visible.
    let aim = next.filter(|s| s.action.is_interaction()).and_then(|s| {
        let class = hacr_types::ObjectClass::from_object_id(s.target_id()?).ok()?;
        let point = s.point?;
        Some(
            match hacr_sim::object_at_point(&world, class, s.action, point) {
                None => format!("no {} in view", class.name()),
                Some(h) => match hacr_sim::why_hidden(&world, h) {
                    None => format!("aims at {} (visible)", world.object(h).id),
                    Some(why) => format!("aims at {}, not visible: {why}", world.object(h).id),
                },
            },
        )
    });
    // Every instance of the target's class: where it is, what holds it, whether it is visible.
    if let Some(class) = next
        .and_then(|s| s.target_id())
        .and_then(|id| hacr_types::ObjectClass::from_object_id(id).ok())
    {
        for h in world.handles().filter(|&h| world.object(h).class == class) {
            let o = world.object(h);
            let holder = o.parent.map_or("nothing".to_string(), |p| {
                let r = world.object(p);
                format!(
                    "{} (box ({:.2}, {:.2}, {:.2}) half ({:.2}, {:.2}, {:.2}))",
                    r.id,
                    r.position[0],
                    r.position[1],
                    r.position[2],
                    r.half_size[0],
                    r.half_size[1],
                    r.half_size[2]
                )
            });
            let mut why =
                hacr_sim::why_hidden(&world, h).map_or("visible".into(), |w| w.to_string());
            // What shows where its centre would be.
            let pose = world.agent.pose;
            if let Some((col, row)) =
                hacr_sim::project(world.agent.camera(), pose, o.position, args.size as f64)
            {
                let (col, row) = (col.round() as i64, row.round() as i64);
                let n = args.size as i64;
                if (0..n).contains(&col) && (0..n).contains(&row) {
                    let sight = hacr_sim::render_sight(&world, pose, args.size);
                    let at = sight.object_at(row as usize, col as usize);
                    let depth = sight.depth[row as usize * args.size + col as usize];
                    let what =
                        at.map_or("wall or floor".to_string(), |a| world.object(a).id.clone());
                    why.push_str(&format!(" (its centre shows {what} at depth {depth:.2} m)"));
                }
            }
            // A fixed object's box as the floor plan estimated it, before movables cut it.
            let estimate = plan.fixed.get(&o.id).map_or(String::new(), |b| {
                format!(
                    "; floor-plan box ({:.2}, {:.2}, {:.2}) half ({:.2}, {:.2}, {:.2}) from {} sightings",
                    b.centre[0], b.centre[1], b.centre[2], b.half[0], b.half[1], b.half[2],
                    b.sightings
                )
            });
            eprintln!(
                "  {} at ({:.2}, {:.2}, {:.2}), half ({:.2}, {:.2}, {:.2}), in {holder}: {why}{estimate}",
                o.id,
                o.position[0],
                o.position[1],
                o.position[2],
                o.half_size[0],
                o.half_size[1],
                o.half_size[2]
            );
        }
    }
    let pose = world.agent.pose;
    eprintln!(
        "{} step {}: agent at ({}, {}) facing {} looking {}; next: {}{}; failed so far: {}; in view: {}",
        t.key,
        args.step,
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
        in_view(&world, &frame)
    );
    write_extras(args, &world, &frame)
}

/// `dir/stem-suffix.png` beside `path`.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("frame");
    path.with_file_name(format!("{stem}-{suffix}.png"))
}

/// A distinct colour per instance id (black for none).
pub(crate) fn false_colour(id: u32) -> [u8; 3] {
    if id == hacr_sim::NO_INSTANCE {
        return [0, 0, 0];
    }
    let h = hacr_types::fnv1a_64(&id.to_le_bytes());
    [
        (h >> 8) as u8 | 0x40,
        (h >> 16) as u8 | 0x40,
        (h >> 24) as u8 | 0x40,
    ]
}

/// Writes frames side by side as one PNG, through a temporary file renamed into place.
fn write_frames_png(
    path: &Path,
    frames: &[&Frame],
    pixel: impl Fn(&Frame, usize) -> [u8; 3],
) -> anyhow::Result<()> {
    let size = frames[0].size;
    let width = size * frames.len();
    let mut image = image::RgbImage::new(width as u32, size as u32);
    for (k, f) in frames.iter().enumerate() {
        for row in 0..size {
            for col in 0..size {
                let p = pixel(f, row * size + col);
                image.put_pixel((k * size + col) as u32, row as u32, image::Rgb(p));
            }
        }
    }
    crate::common::write_png(path, &image)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Arguments of `expert`.
#[derive(Debug, clap::Args)]
pub struct ExpertArgs {
    /// Run the expert planner on procedural episodes (the recorded ALFRED experts replay with `replay`).
    #[arg(long)]
    procedural: bool,
    /// Episodes; task types take turns, so 700 gives 100 of each.
    #[arg(long, default_value_t = 700)]
    episodes: usize,
    /// Seed of the episode series.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `expert`: the planner's own trajectories, scored by the goal conditions.
pub fn expert_command(args: ExpertArgs) -> anyhow::Result<()> {
    use hacr_sim::{procedural_episode, run_expert, EpisodeResult, Metrics};
    use serde_json::json;
    anyhow::ensure!(args.procedural, "only --procedural episodes exist so far");
    let bar = crate::common::bar(args.episodes as u64, "expert");
    let start = std::time::Instant::now();
    let mut results = Vec::new();
    let mut failures = Vec::new();
    let mut actions = 0usize;
    for index in 0..args.episodes {
        bar.inc(1);
        let Some(episode) = procedural_episode(args.seed, index) else {
            let task_type = hacr_types::TaskType::ALL[index % 7];
            failures.push(json!({"episode": index, "task_type": task_type.alfred_name(), "reason": "no room could host the task"}));
            results.push(EpisodeResult {
                task_type,
                satisfied: 0,
                total: 1,
                expert_steps: 0,
                steps: 0,
            });
            continue;
        };
        let mut world = episode.world.clone();
        let task_type = episode.task.task_type;
        match run_expert(&mut world, &episode.task) {
            Ok(t) => {
                actions += t.actions.len();
                if !t.success {
                    failures.push(json!({"episode": index, "task_type": task_type.alfred_name(), "reason": format!("goal conditions {}/{} after the plan", t.satisfied, t.total)}));
                }
                results.push(EpisodeResult {
                    task_type,
                    satisfied: t.satisfied,
                    total: t.total,
                    expert_steps: t.actions.len(),
                    steps: t.actions.len(),
                });
            }
            Err(e) => {
                let total = hacr_sim::goal_progress(&world, task_type, &episode.task.params).total;
                failures.push(json!({"episode": index, "task_type": task_type.alfred_name(), "room": format!("{:?}", episode.room), "reason": e.to_string()}));
                results.push(EpisodeResult {
                    task_type,
                    satisfied: 0,
                    total,
                    expert_steps: 1,
                    steps: 1,
                });
            }
        }
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let overall = Metrics::of(&results);
    let per_type = Metrics::per_task_type(&results);
    let mut rows = Vec::new();
    let mut per_json = serde_json::Map::new();
    for (t, m) in &per_type {
        rows.push(vec![
            t.alfred_name().to_string(),
            m.episodes.to_string(),
            crate::common::pct(m.success_rate),
            crate::common::pct(m.goal_condition_rate),
        ]);
        per_json.insert(t.alfred_name().to_string(), json!({"episodes": m.episodes, "success_rate": m.success_rate, "goal_condition_rate": m.goal_condition_rate}));
    }
    rows.push(vec![
        "all".into(),
        overall.episodes.to_string(),
        crate::common::pct(overall.success_rate),
        crate::common::pct(overall.goal_condition_rate),
    ]);
    println!(
        "expert on {} procedural episodes (seed {}): {} actions, {:.1} s",
        args.episodes, args.seed, actions, wall
    );
    crate::common::print_table(&["task type", "episodes", "SR", "GC"], &rows);
    if !failures.is_empty() {
        println!("\nfailures ({}):", failures.len());
        for f in failures.iter().take(30) {
            println!(
                "  episode {} ({}): {}",
                f["episode"],
                f["task_type"].as_str().unwrap_or(""),
                f["reason"].as_str().unwrap_or("")
            );
        }
    }
    if let Some(path) = &args.json {
        crate::common::write_json(
            path,
            &json!({"episodes": overall.episodes, "success_rate": overall.success_rate, "goal_condition_rate": overall.goal_condition_rate, "per_task_type": per_json, "failures": failures, "actions": actions, "wall_s": wall}),
        )?;
    }
    Ok(())
}

/// Arguments of `gen-procedural`.
#[derive(Debug, clap::Args)]
pub struct GenProceduralArgs {
    /// Folder to write the ALFRED root to (`json_2.1.0/` and `splits/oct21.json`).
    #[arg(long)]
    out: PathBuf,
    /// Episodes (task types take turns; every tenth goes to valid_seen).
    #[arg(long, default_value_t = 700)]
    episodes: usize,
    /// Seed of the episode series.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Annotations (template language) per episode.
    #[arg(long, default_value_t = 3)]
    annotations: usize,
}

/// Runs `gen-procedural`: expert episodes in procedural rooms, written as traj_data.json files.
pub fn gen_procedural(args: GenProceduralArgs) -> anyhow::Result<()> {
    use hacr_sim::{export_episode, procedural_episode, run_expert, write_episodes};
    anyhow::ensure!(args.annotations > 0, "--annotations must be at least 1");
    let bar = crate::common::bar(args.episodes as u64, "gen-procedural");
    let mut exported = Vec::new();
    let mut skipped = Vec::new();
    for index in 0..args.episodes {
        bar.inc(1);
        let Some(episode) = procedural_episode(args.seed, index) else {
            skipped.push(format!("episode {index}: no room could host the task"));
            continue;
        };
        let mut world = episode.world.clone();
        match run_expert(&mut world, &episode.task) {
            Ok(t) if t.success => exported.push(export_episode(
                &episode,
                &t,
                args.seed,
                index,
                args.annotations,
            )),
            Ok(t) => skipped.push(format!(
                "episode {index}: goal conditions {}/{}",
                t.satisfied, t.total
            )),
            Err(e) => skipped.push(format!("episode {index}: {e}")),
        }
    }
    bar.finish_and_clear();
    write_episodes(&args.out, &exported)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let valid = exported.iter().filter(|e| e.split == "valid_seen").count();
    println!(
        "wrote {} episodes under {} ({} train, {} valid_seen); {} skipped",
        exported.len(),
        args.out.display(),
        exported.len() - valid,
        valid,
        skipped.len()
    );
    for s in &skipped {
        println!("  skipped {s}");
    }
    Ok(())
}

/// Arguments of `render-stats`.
#[derive(Debug, clap::Args)]
pub struct RenderStatsArgs {
    /// Rooms of each type to fit on, and as many other rooms to score on.
    #[arg(long, default_value_t = 5)]
    rooms: usize,
    /// Random views per room.
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Frame size in pixels.
    #[arg(long, default_value_t = 300)]
    size: usize,
    /// First seed of the fitting rooms (the scoring rooms start 1,000,000 later).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the result as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `render-stats`: how well a per-pixel colour -> class lookup fitted on some rooms does on
/// the object pixels of other rooms (lower is better: appearance should not give classes away).
pub fn render_stats(args: RenderStatsArgs) -> anyhow::Result<()> {
    use serde_json::json;
    let start = std::time::Instant::now();
    let test_seed = args.seed + 1_000_000;
    let score =
        hacr_sim::colour_lookup_score(args.rooms, args.frames, args.size, args.seed, test_seed);
    println!(
        "colour -> class lookup (4 bits per channel) fitted on {} rooms per type (seeds {}..), scored on {} others (seeds {}..): {} frames of {}x{}, {:.1} s",
        args.rooms,
        args.seed,
        args.rooms,
        test_seed,
        score.frames,
        args.size,
        args.size,
        start.elapsed().as_secs_f64()
    );
    crate::common::print_table(
        &["metric", "value"],
        &[
            vec!["object pixels scored".into(), score.pixels.to_string()],
            vec![
                "object-pixel accuracy".into(),
                crate::common::pct(score.accuracy),
            ],
        ],
    );
    if let Some(path) = &args.json {
        crate::common::write_json(
            path,
            &json!({"object_pixel_accuracy": score.accuracy, "pixels": score.pixels, "frames": score.frames, "size": args.size}),
        )?;
    }
    Ok(())
}

/// Arguments of `camera-check`.
#[derive(Debug, clap::Args)]
pub struct CameraCheckArgs {
    /// ALFRED root (`json_2.1.0/...`); default `ALFRED_ROOT`.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split to check.
    #[arg(long, default_value = "train")]
    split: String,
    /// Also write the result as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `camera-check`: projected pickup targets against the recorded points.
pub fn camera_check(args: CameraCheckArgs) -> anyhow::Result<()> {
    use serde_json::json;
    let data = crate::common::resolve_data(args.alfred.as_deref(), false)?;
    let loaded = crate::common::load_split(&data, &args.split, false)?;
    let check = hacr_sim::camera_check(&loaded.trajectories);
    println!(
        "camera check on {} ({}): pickups of unmoved objects projected with a 60-degree camera at body + {} m",
        args.split,
        data.source,
        hacr_sim::CAMERA_HEIGHT
    );
    crate::common::print_table(
        &["metric", "value"],
        &[
            vec!["pickups".into(), check.count.to_string()],
            vec!["median px".into(), format!("{:.2}", check.median_px)],
            vec!["90th percentile px".into(), format!("{:.2}", check.p90_px)],
        ],
    );
    if let Some(path) = &args.json {
        crate::common::write_json(
            path,
            &json!({"split": args.split, "median_px": check.median_px, "p90_px": check.p90_px, "count": check.count}),
        )?;
    }
    Ok(())
}
