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
    /// Write the results as JSON (`median_ms` is the first kernel's median).
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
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
        let Target::PccStep = args.target;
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
