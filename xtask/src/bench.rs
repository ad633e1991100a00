//! `cargo xtask bench`: timings of training steps, the simulator, the policies and the frames
//! path, as a table and JSON (hacr-experiments' `bench` reports build them).

use std::path::PathBuf;

use hacr_episodes::frames::{bench_frames, FramesBenchConfig};
use hacr_experiments::{policies_json, policies_summary, time_steps, SimTimings, StepTarget};
use hacr_interaction_policies::{bench_policies, Preset, Sizes};
use hacr_language::LstmKernel;
use hacr_master_policy::NavSizes;

use crate::common::{episodes, set_threads, show, watched};
use crate::language::Kernel;

/// What to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// One training step of the paper-sized PCC (embedding 100, BiLSTM 512, attention, Adam).
    PccStep,
    /// Simulator steps (a random action and a render each) on one thread, and the panorama.
    Sim,
    /// Resident memory with 1..7 interaction policies loaded (paper sizes unless --small), and
    /// one policy step (the ego frame encoded, one network step).
    Policies,
    /// One training step of the paper-sized master (batch 16, 40 navigation steps, five views
    /// of 64 x 49 features, Adam).
    MasterStep,
    /// The five views of expert states rendered and encoded by today's path (RGB at the
    /// encoder's side, point sampling) and by the first path's settings (300x300 with depth
    /// and ids) on today's renderer.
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
    /// `frames`: the ALFRED root (or ALFRED_ROOT) whose valid_seen gives the states (else
    /// procedural episodes of series 1).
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
    // The simulator is timed on the calling thread alone.
    let threads = match args.target {
        Target::Sim => 1,
        _ => set_threads(args.threads)?,
    };
    let target = match args.target {
        Target::Sim => return sim(&args),
        Target::Policies => return policies(&args, threads),
        Target::Frames => return frames(&args),
        Target::PccStep => StepTarget::Pcc {
            batch: args.batch,
            seq_len: args.seq_len,
        },
        Target::MasterStep if args.small => StepTarget::Master(NavSizes::SMALL),
        Target::MasterStep => StepTarget::Master(NavSizes::PAPER),
    };
    let kernels: Vec<LstmKernel> = match args.kernel.is_empty() {
        true => vec![LstmKernel::Fused, LstmKernel::Composed],
        false => args.kernel.iter().map(|k| k.lstm()).collect(),
    };
    let report = time_steps(target, &kernels, (args.warmup, args.steps), threads)?;
    show(report.summary(), args.json.as_deref(), &report.to_json())
}

/// `bench sim`: steps per second with a render each step, per room type, and the panorama time.
fn sim(args: &Args) -> anyhow::Result<()> {
    let rooms = hacr_sim::time_rooms(args.sim_steps, args.warmup.max(1) * 10, args.size);
    let timings = SimTimings {
        size: args.size,
        rooms,
    };
    show(timings.summary(), args.json.as_deref(), &timings.to_json())
}

/// `bench policies`: resident memory with 1..7 policies and the policy step time.
fn policies(args: &Args, threads: usize) -> anyhow::Result<()> {
    let sizes = if args.small {
        Sizes::SMALL
    } else {
        Sizes::PAPER
    };
    let b = bench_policies(Preset::Paper, sizes, 2000, 7, args.steps.max(10))?;
    let (summary, json) = (policies_summary(&b, threads), policies_json(&b, threads));
    show(summary, args.json.as_deref(), &json)
}

/// `bench frames`: render, encode and both, today's path against the first, in one run.
fn frames(args: &Args) -> anyhow::Result<()> {
    let source = episodes(args.alfred.as_deref(), "valid_seen", 1)?;
    let config = FramesBenchConfig {
        states: args.states,
        repeats: args.steps.clamp(1, 5),
        ..FramesBenchConfig::default()
    };
    let spread = source.spread(args.states.div_ceil(10).max(1))?;
    let b = watched(|bars| bench_frames(&source, &spread, config, bars))?;
    let summary = b.summary(config.repeats);
    show(summary, args.json.as_deref(), &b.to_json())
}
