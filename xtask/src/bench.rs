//! `cargo xtask bench`: timings of training steps, the simulator, the policies and the frames
//! path, as a table and JSON (hacr-experiments' `bench` reports build them).

use std::path::PathBuf;

use hacr_episodes::frames::{bench_frames, FramesBenchConfig};
use hacr_experiments::{policies_json, policies_table, KernelTimes, SimTimings, StepTimings};
use hacr_interaction_policies::{bench_policies, Preset, Sizes};
use hacr_master_policy::{CellKernel, MasterStepBench, MasterStepShape, NavSizes};
use hacr_pcc::StepBench;
use serde_json::json;

use crate::common::{episodes, json_to, set_threads, watched};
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
    /// Texts per step (`pcc-step`).
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Tokens per text (`pcc-step`).
    #[arg(long, default_value_t = 16)]
    seq_len: usize,
    /// Timed steps (after the warm-up; `policies`: at least 10; `frames`: passes, at most 5).
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Kernels to time (`pcc-step`, `master-step`; default: both, fused first).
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
    /// Write the results as JSON (`pcc-step`, `master-step`: `median_ms` is the first
    /// kernel's median; `sim`: `steps_per_s` and `panorama_ms`).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.target {
        // The simulator is timed on the calling thread alone.
        Target::Sim => sim(&args),
        Target::PccStep | Target::MasterStep => step_bench(&args, set_threads(args.threads)?),
        Target::Policies => policies(&args, set_threads(args.threads)?),
        Target::Frames => frames(&args, set_threads(args.threads)?),
    }
}

/// `bench sim`: steps per second with a render each step, per room type, and the panorama time.
fn sim(args: &Args) -> anyhow::Result<()> {
    let (steps, size) = (args.sim_steps, args.size);
    let rooms = hacr_sim::time_rooms(steps, args.warmup.max(1) * 10, size);
    let timings = SimTimings { size, rooms };
    println!("{steps} steps per room type, {size}x{size} RGB + depth + instance render each step, 1 thread");
    print!("{}", timings.table());
    json_to(args.json.as_deref(), &timings.to_json())
}

/// `bench policies`: resident memory with 1..7 policies and the policy step time.
fn policies(args: &Args, threads: usize) -> anyhow::Result<()> {
    let sizes = if args.small {
        Sizes::SMALL
    } else {
        Sizes::PAPER
    };
    let b = bench_policies(Preset::Paper, sizes, 2000, 7, args.steps.max(10))?;
    let gb = |bytes: f64| format!("{:.3}", bytes / 1e9);
    let weights = gb(b.weight_bytes as f64);
    println!(
        "{}: {} parameters per policy ({weights} GB of f32 weights), a 2,000-word vocabulary; {threads} threads",
        b.preset, b.parameters
    );
    print!("{}", policies_table(&b));
    let (per, median, n) = (
        gb(b.resident_per_policy()),
        b.median_step_ms(),
        b.step_ms.len(),
    );
    println!("{per} GB more per policy; one policy step {median:.2} ms (median of {n})");
    json_to(args.json.as_deref(), &policies_json(&b, threads))
}

/// `bench pcc-step` and `bench master-step`: the step per kernel.
fn step_bench(args: &Args, threads: usize) -> anyhow::Result<()> {
    let shape = MasterStepShape::default();
    let mut settings = json!({"threads": threads});
    let mut runs = Vec::new();
    for kernel in Kernel::or_both(&args.kernel) {
        let times_ms = if args.target == Target::PccStep {
            StepBench::paper(args.batch, args.seq_len, kernel.lstm())?
                .time(args.warmup, args.steps)?
        } else {
            let cell = match kernel {
                Kernel::Fused => CellKernel::Fused,
                Kernel::Composed => CellKernel::Composed,
            };
            let sizes = if args.small {
                NavSizes::SMALL
            } else {
                NavSizes::PAPER
            };
            let mut bench = MasterStepBench::new(sizes, cell, shape)?;
            settings["parameters"] = json!(bench.parameters());
            bench.time(args.warmup, args.steps)?
        };
        runs.push(KernelTimes {
            kernel: format!("{kernel:?}").to_lowercase(),
            times_ms,
        });
    }
    let (timed, warmup) = (args.steps, args.warmup);
    let report = if args.target == Target::PccStep {
        let (batch, seq_len) = (args.batch, args.seq_len);
        println!("batch {batch}, {seq_len} tokens, {threads} threads, {timed} timed steps after {warmup} warm-up");
        settings["batch"] = json!(batch);
        settings["seq_len"] = json!(seq_len);
        StepTimings {
            bench: "pcc-step".into(),
            settings,
            texts: Some(batch),
            runs,
        }
    } else {
        let s = shape;
        println!(
            "batch {}, {} navigation steps, {} tokens per subtask, 5 views of {} x 49, {} parameters, {threads} threads, {timed} timed steps after {warmup} warm-up",
            s.batch, s.steps, s.tokens, s.channels, settings["parameters"]
        );
        settings["batch"] = json!(s.batch);
        settings["steps"] = json!(s.steps);
        settings["tokens"] = json!(s.tokens);
        settings["channels"] = json!(s.channels);
        StepTimings {
            bench: "master-step".into(),
            settings,
            texts: None,
            runs,
        }
    };
    print!("{}", report.table());
    json_to(args.json.as_deref(), &report.to_json())
}

/// `bench frames`: render, encode and both, today's path against the first, in one run.
fn frames(args: &Args, threads: usize) -> anyhow::Result<()> {
    let source = episodes(args.alfred.as_deref(), "valid_seen", 1)?;
    let config = FramesBenchConfig {
        states: args.states,
        repeats: args.steps.clamp(1, 5),
        ..FramesBenchConfig::default()
    };
    let spread = source.spread(args.states.div_ceil(10).max(1))?;
    let b = watched(|bars| bench_frames(&source, &spread, config, bars))?;
    println!(
        "{} states of {} ({} frames per pass, {} episodes skipped), {threads} threads, best of {} passes",
        b.states, b.source, b.frames, b.skipped, config.repeats
    );
    println!("{}", b.table());
    println!(
        "today's path renders and encodes {:.0} frames/s, {:.2}x the first path's {:.0}",
        b.path.frames_fps,
        b.ratio(),
        b.baseline.frames_fps
    );
    json_to(args.json.as_deref(), &b.to_json())
}
