//! Simulator commands: `render`, `expert`, `gen-procedural`, `render-stats`, `camera-check`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hacr_episodes::expert::{expert_series, write_procedural_root};
use hacr_sim::{generate_room, panorama, render, side_by_side, view_line};
use hacr_sim::{Frame, RoomType, World};
use hacr_types::false_colour;

use crate::common::{resolve_data, show, watched, write_png};

/// Room types on the command line, in the order of `RoomType::ALL`.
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
    /// Also write the five panoramic views side by side to `<out stem>-panorama.png`.
    #[arg(long)]
    panorama: bool,
    /// Also write the instance ids as false colours to `<out stem>-instances.png`.
    #[arg(long)]
    instances: bool,
    /// Render a replica instead: the ALFRED root whose trajectories rebuild the floor plans.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// With `--alfred`: the episode, by task id (`trial_...`) or key (`<task folder>/<trial>`).
    #[arg(long, requires = "alfred")]
    task: Option<String>,
    /// With `--alfred`: the pose before the expert's low action K (0: the start); a red cross
    /// marks an interaction's recorded point.
    #[arg(long, default_value_t = 0, requires = "task")]
    step: usize,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `render`.
pub fn render_command(args: RenderArgs) -> anyhow::Result<()> {
    let size = args.size;
    let fits = (8..=1024).contains(&size);
    anyhow::ensure!(fits, "--size must be 8..=1024, got {size}");
    if args.alfred.is_some() {
        return render_replica(&args);
    }
    let room = generate_room(RoomType::ALL[args.room as usize], args.seed);
    let world = &room.world;
    let frame = render(world, world.agent.pose, size, &world.palette());
    write_frames_png(&args.out, &[&frame], |f, i| f.rgb[i])?;
    let line = view_line(world, &frame);
    eprintln!("{:?} seed {}: {line}", args.room, args.seed);
    write_extras(&args, world, &frame)
}

/// The instance and panorama PNGs that `--instances` and `--panorama` ask for.
fn write_extras(args: &RenderArgs, world: &World, frame: &Frame) -> anyhow::Result<()> {
    if args.instances {
        let path = sibling(&args.out, "instances");
        write_frames_png(&path, &[frame], |f, i| false_colour(f.instance[i]))?;
    }
    if args.panorama {
        let (path, views) = (sibling(&args.out, "panorama"), panorama(world, args.size));
        write_frames_png(&path, &views.as_array(), |f, i| f.rgb[i])?;
    }
    Ok(())
}

/// `render --alfred --task --step`: the replayed expert's view before step K.
fn render_replica(args: &RenderArgs) -> anyhow::Result<()> {
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let task = args.task.as_deref().context("--alfred needs --task")?;
    let replicas = watched(|bars| data.load_replicas(bars))?;
    let view = (replicas.step_view(task, args.step, args.size))
        .with_context(|| format!("rendering under {}", data.source))?;
    write_frames_png(&args.out, &[&view.frame], |f, i| f.rgb[i])?;
    view.details.iter().for_each(|line| eprintln!("  {line}"));
    eprintln!("{}", view.summary);
    write_extras(args, &view.world, &view.frame)
}

/// `dir/stem-suffix.png` beside `path`.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("frame");
    path.with_file_name(format!("{stem}-{suffix}.png"))
}

/// Writes frames side by side as one PNG, through a temporary file renamed into place.
fn write_frames_png(
    path: &Path,
    frames: &[&Frame],
    pixel: impl Fn(&Frame, usize) -> [u8; 3],
) -> anyhow::Result<()> {
    write_png(path, &side_by_side(frames, pixel))?;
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
    anyhow::ensure!(args.procedural, "only --procedural episodes exist so far");
    let r = watched(|bars| expert_series(args.seed, args.episodes, bars));
    show(r.summary(args.seed), args.json.as_deref(), &r.to_json())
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
    let r = watched(|bars| {
        write_procedural_root(&args.out, args.seed, args.episodes, args.annotations, bars)
    })?;
    print!("{}", r.summary(&args.out));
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
    let start = std::time::Instant::now();
    let (rooms, seed, size, test_seed) = (args.rooms, args.seed, args.size, args.seed + 1_000_000);
    let score = hacr_sim::colour_lookup_score(rooms, args.frames, size, seed, test_seed);
    let wall_s = start.elapsed().as_secs_f64();
    let summary = score.summary(rooms, size, (seed, test_seed), wall_s);
    show(summary, args.json.as_deref(), &score.to_json(size))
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
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let loaded = watched(|bars| data.load_split(&args.split, false, bars))?;
    let check = hacr_sim::camera_check(&loaded.trajectories);
    let summary = check.summary(&args.split, &data.source);
    show(summary, args.json.as_deref(), &check.to_json(&args.split))
}
