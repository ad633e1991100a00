//! `cargo xtask bench`: timings of training steps, as a table and JSON.

use std::path::PathBuf;
use std::time::Instant;

use hacr_language::LstmKernel;
use hacr_pcc::StepBench;
use serde_json::json;

use crate::common::{print_table, set_threads, write_json};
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
    /// Frame size of the simulator benchmark (`sim`).
    #[arg(long, default_value_t = 300)]
    size: usize,
    /// Write the results as JSON (`pcc-step`: `median_ms` is the first kernel's median; `sim`:
    /// `steps_per_s` and `panorama_ms`).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.target == Target::Sim {
        return run_sim(&args);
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
        for _ in 0..args.warmup {
            bench.step()?;
        }
        let mut times = Vec::with_capacity(args.steps);
        for _ in 0..args.steps.max(1) {
            let start = Instant::now();
            bench.step()?;
            times.push(start.elapsed().as_secs_f64() * 1000.0);
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        let name = format!("{kernel:?}").to_lowercase();
        rows.push(vec![
            format!("pcc-step ({name})"),
            format!("{median:.1}"),
            format!("{:.1}", times[0]),
            format!("{:.1}", times[times.len() - 1]),
            format!("{:.0}", args.batch as f64 / (median / 1000.0)),
        ]);
        results.push(json!({"kernel": name, "median_ms": median, "min_ms": times[0], "max_ms": times[times.len() - 1], "times_ms": times}));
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
    use hacr_sim::{RoomType, SimBench};
    let mut rows = Vec::new();
    let mut per_room = serde_json::Map::new();
    let (mut total_steps, mut total_s, mut panorama_ms) = (0usize, 0f64, Vec::new());
    for room in RoomType::ALL {
        let mut bench = SimBench::new(room, 1, args.size);
        for _ in 0..args.warmup.max(1) * 10 {
            bench.step();
        }
        let start = Instant::now();
        for _ in 0..args.sim_steps.max(1) {
            std::hint::black_box(bench.step());
        }
        let seconds = start.elapsed().as_secs_f64();
        let mut views = Vec::new();
        for _ in 0..20 {
            let t = Instant::now();
            std::hint::black_box(bench.panorama());
            views.push(t.elapsed().as_secs_f64() * 1000.0);
        }
        views.sort_by(f64::total_cmp);
        let pano = views[views.len() / 2];
        let rate = args.sim_steps.max(1) as f64 / seconds;
        rows.push(vec![
            format!("{room:?}"),
            format!("{rate:.0}"),
            format!("{pano:.2}"),
        ]);
        per_room.insert(
            format!("{room:?}"),
            json!({"steps_per_s": rate, "panorama_ms": pano}),
        );
        total_steps += args.sim_steps.max(1);
        total_s += seconds;
        panorama_ms.push(pano);
    }
    panorama_ms.sort_by(f64::total_cmp);
    let rate = total_steps as f64 / total_s;
    let pano = panorama_ms[panorama_ms.len() / 2];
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
        write_json(
            path,
            &json!({"bench": "sim", "steps_per_s": rate, "panorama_ms": pano, "size": args.size, "per_room": per_room}),
        )?;
    }
    Ok(())
}
