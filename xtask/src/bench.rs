//! `cargo xtask bench`: timings of training steps, as a table and JSON.

use std::path::PathBuf;

use hacr_interaction_policies::{bench_policies, Preset, Sizes};
use hacr_language::LstmKernel;
use hacr_master_policy::{CellKernel, MasterStepBench, MasterStepShape, NavSizes};
use hacr_pcc::StepBench;
use serde_json::json;

use hacr_episodes::frames::{bench_frames, FramesBenchConfig};

use crate::common::{episodes, print_table, set_threads, write_json, Bars};
use crate::language::Kernel;

/// What to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// One training step of the paper-sized PCC (embedding 100, BiLSTM 512 per direction,
    /// attention pooling, MLP head, Adam).
    PccStep,
    /// Simulator steps, each a random action and a rendered ego view, on one thread; and the
    /// five-view panorama.
    Sim,
    /// Resident memory with 1..7 interaction policies loaded (paper sizes and preset unless
    /// --small), and the time of one policy step (the ego frame encoded, one network step).
    Policies,
    /// One training step of the paper-sized master (batch 16, 40 navigation steps, two
    /// subtasks of 20 tokens, five views of 64 x 49 features, Adam), both cell kernels unless
    /// --kernel says.
    MasterStep,
    /// The frames path: the five views of replayed expert states (procedural ones without
    /// --alfred) rendered and encoded by today's path (RGB at the encoder's input side, point
    /// sampling) and by the first one (300x300 with depth and ids, box average), in one run.
    Frames,
}

/// Arguments of `bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to time.
    #[arg(value_enum, default_value = "pcc-step")]
    target: Target,
    /// Texts per step.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Tokens per text.
    #[arg(long, default_value_t = 16)]
    seq_len: usize,
    /// Timed steps (after the warm-up).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Kernels to time (default: both, fused first).
    #[arg(long, value_enum, value_delimiter = ',')]
    kernel: Vec<Kernel>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Simulator steps to time (`sim`).
    #[arg(long, default_value_t = 2000)]
    sim_steps: usize,
    /// `policies`, `master-step`: the small default sizes instead of the paper's.
    #[arg(long)]
    small: bool,
    /// Frame size of the simulator benchmark (`sim`).
    #[arg(long, default_value_t = 300)]
    size: usize,
    /// `frames`: an ALFRED root whose valid_seen experts give the states (else `ALFRED_ROOT`,
    /// else procedural episodes of series 1).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// `frames`: states timed (five views each), every third state of the episodes.
    #[arg(long, default_value_t = 400)]
    states: usize,
    /// Write the results as JSON (`pcc-step`: `median_ms` is the first kernel's median; `sim`:
    /// `steps_per_s` and `panorama_ms`).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.target {
        Target::Sim => return run_sim(&args),
        Target::Policies => return run_policies(&args),
        Target::MasterStep => return run_master(&args),
        Target::Frames => return run_frames(&args),
        Target::PccStep => {}
    }
    let threads = set_threads(args.threads)?;
    let kernels = if args.kernel.is_empty() {
        vec![Kernel::Fused, Kernel::Composed]
    } else {
        args.kernel.clone()
    };
    let mut results = Vec::new();
    let mut rows = Vec::new();
    for kernel in kernels {
        let lstm_kernel = match kernel {
            Kernel::Fused => LstmKernel::Fused,
            Kernel::Composed => LstmKernel::Composed,
        };
        let mut bench = StepBench::paper(args.batch, args.seq_len, lstm_kernel)?;
        let times = bench.time(args.warmup, args.steps)?;
        let (median, min, max) = (times[times.len() / 2], times[0], times[times.len() - 1]);
        let name = format!("{kernel:?}").to_lowercase();
        let rate = args.batch as f64 / (median / 1000.0);
        let ms = [median, min, max].map(|t| format!("{t:.1}"));
        rows.push(
            [
                vec![format!("pcc-step ({name})")],
                ms.to_vec(),
                vec![format!("{rate:.0}")],
            ]
            .concat(),
        );
        results.push(json!({"kernel": name, "median_ms": median, "min_ms": min, "max_ms": max, "times_ms": times}));
    }
    println!(
        "batch {}, {} tokens, {threads} threads, {} timed steps after {} warm-up",
        args.batch, args.seq_len, args.steps, args.warmup
    );
    print_table(
        &["benchmark", "median ms", "min ms", "max ms", "texts/s"],
        &rows,
    );
    if let Some(path) = &args.json {
        let median = results[0]["median_ms"].clone();
        write_json(
            path,
            &json!({"bench": "pcc-step", "median_ms": median, "batch": args.batch, "seq_len": args.seq_len, "threads": threads, "runs": results}),
        )?;
    }
    Ok(())
}

/// `bench sim`: steps per second with a render each step, per room type, and the panorama time.
fn run_sim(args: &Args) -> anyhow::Result<()> {
    let timings = hacr_sim::time_rooms(args.sim_steps, args.warmup.max(1) * 10, args.size);
    let mut rows: Vec<Vec<String>> = timings
        .iter()
        .map(|t| {
            vec![
                format!("{:?}", t.room),
                format!("{:.0}", t.steps_per_s),
                format!("{:.2}", t.panorama_ms),
            ]
        })
        .collect();
    let rate = timings.iter().map(|t| t.steps).sum::<usize>() as f64
        / timings.iter().map(|t| t.seconds).sum::<f64>();
    let mut panoramas: Vec<f64> = timings.iter().map(|t| t.panorama_ms).collect();
    panoramas.sort_by(f64::total_cmp);
    let pano = panoramas[panoramas.len() / 2];
    println!(
        "{} steps per room type, {}x{} RGB + depth + instance render each step, 1 thread",
        args.sim_steps, args.size, args.size
    );
    rows.push(vec![
        "all".into(),
        format!("{rate:.0}"),
        format!("{pano:.2}"),
    ]);
    print_table(&["room", "steps/s", "panorama ms (median)"], &rows);
    if let Some(path) = &args.json {
        let per_room: serde_json::Map<String, serde_json::Value> = timings
            .iter()
            .map(|t| {
                (
                    format!("{:?}", t.room),
                    json!({"steps_per_s": t.steps_per_s, "panorama_ms": t.panorama_ms}),
                )
            })
            .collect();
        write_json(
            path,
            &json!({"bench": "sim", "steps_per_s": rate, "panorama_ms": pano, "size": args.size, "per_room": per_room}),
        )?;
    }
    Ok(())
}

/// `bench frames`: render, encode and both, today's path against the first, in one run.
fn run_frames(args: &Args) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = episodes(args.alfred.as_deref(), "valid_seen", 1)?;
    let config = FramesBenchConfig {
        states: args.states,
        repeats: args.steps.clamp(1, 5),
        ..FramesBenchConfig::default()
    };
    let spread = source.spread(args.states.div_ceil(10).max(1))?;
    let bars = Bars::default();
    let bench = bench_frames(&source, &spread, config, &bars)?;
    bars.finish();
    println!(
        "{} states of {} ({} frames per pass, {} episodes skipped), {threads} threads, best of {} passes",
        bench.states,
        bench.source,
        bench.frames,
        bench.skipped,
        config.repeats
    );
    println!("{}", bench.table());
    println!(
        "today's path renders and encodes {:.0} frames/s, {:.2}x the first path's {:.0}",
        bench.path.frames_fps,
        bench.ratio(),
        bench.baseline.frames_fps
    );
    if let Some(path) = &args.json {
        write_json(path, &bench.to_json())?;
    }
    Ok(())
}

/// `bench policies`: resident memory with 1..7 policies and the policy step time.
fn run_policies(args: &Args) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let sizes = if args.small {
        Sizes::SMALL
    } else {
        Sizes::PAPER
    };
    let b = bench_policies(Preset::Paper, sizes, 2000, 7, args.steps.max(10))?;
    let gb = |bytes: f64| format!("{:.3}", bytes / 1e9);
    let rows: Vec<Vec<String>> = b
        .resident
        .iter()
        .enumerate()
        .map(|(n, &r)| {
            vec![
                n.to_string(),
                gb(r as f64),
                gb(r as f64 - b.resident[0] as f64),
            ]
        })
        .collect();
    println!(
        "{}: {} parameters per policy ({} GB of f32 weights), a 2,000-word vocabulary; {threads} threads",
        b.preset,
        b.parameters,
        gb(b.weight_bytes as f64)
    );
    print_table(&["policies loaded", "resident GB", "added GB"], &rows);
    println!(
        "{} GB more per policy; one policy step {:.2} ms (median of {})",
        gb(b.resident_per_policy()),
        b.median_step_ms(),
        b.step_ms.len()
    );
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({"bench": "policies", "preset": b.preset, "parameters": b.parameters, "resident_bytes": b.resident, "resident_per_policy_bytes": b.resident_per_policy(), "median_step_ms": b.median_step_ms(), "step_ms": b.step_ms, "threads": threads}),
        )?;
    }
    Ok(())
}

/// `bench master-step`: the master's training step, per cell kernel.
fn run_master(args: &Args) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let kernels = if args.kernel.is_empty() {
        vec![Kernel::Fused, Kernel::Composed]
    } else {
        args.kernel.clone()
    };
    let sizes = if args.small {
        NavSizes::SMALL
    } else {
        NavSizes::PAPER
    };
    let shape = MasterStepShape::default();
    let mut rows = Vec::new();
    let mut results = Vec::new();
    let mut parameters = 0;
    for kernel in kernels {
        let cell = match kernel {
            Kernel::Fused => CellKernel::Fused,
            Kernel::Composed => CellKernel::Composed,
        };
        let mut bench = MasterStepBench::new(sizes, cell, shape)?;
        parameters = bench.parameters();
        let times = bench.time(args.warmup, args.steps)?;
        let (median, min, max) = (times[times.len() / 2], times[0], times[times.len() - 1]);
        let name = format!("{kernel:?}").to_lowercase();
        rows.push(vec![
            format!("master-step ({name} cell)"),
            format!("{median:.1}"),
            format!("{min:.1}"),
            format!("{max:.1}"),
        ]);
        results.push(json!({"kernel": name, "median_ms": median, "min_ms": min, "max_ms": max, "times_ms": times}));
    }
    println!(
        "batch {}, {} navigation steps, {} tokens per subtask, 5 views of {} x 49, {} parameters, {threads} threads, {} timed steps after {} warm-up",
        shape.batch, shape.steps, shape.tokens, shape.channels, parameters, args.steps, args.warmup
    );
    print_table(&["benchmark", "median ms", "min ms", "max ms"], &rows);
    if let Some(path) = &args.json {
        let median = results[0]["median_ms"].clone();
        write_json(
            path,
            &json!({"bench": "master-step", "median_ms": median, "batch": shape.batch, "steps": shape.steps, "tokens": shape.tokens, "channels": shape.channels, "parameters": parameters, "threads": threads, "runs": results}),
        )?;
    }
    Ok(())
}
