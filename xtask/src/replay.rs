//! `cargo xtask replay`: ALFRED's recorded experts replayed in replica worlds
//! (`hacr_episodes::expert::replay_split` does the work).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use hacr_episodes::expert::{replay_split, ReplayReport};

use crate::common::{load_replicas, resolve_data, watched, Output};

/// Arguments of `replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ALFRED root (`json_2.1.0/...`); default `ALFRED_ROOT`. Floor plans are rebuilt from every
    /// split found under it.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose trajectories are replayed.
    #[arg(long, default_value = "train")]
    split: String,
    /// Replay only the first N trajectories (sorted by key; not spread over the split as
    /// `eval --limit` is: hacr-episodes' `replay_split` takes the first N).
    #[arg(long)]
    limit: Option<usize>,
    /// Failures listed on screen (all of them go to the JSON file).
    #[arg(long, default_value_t = 15)]
    show: usize,
    #[command(flatten)]
    output: Output,
}

/// Runs `replay`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.output.threads()?;
    let started = Instant::now();
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let replicas = load_replicas(&data)?;
    let built_s = started.elapsed().as_secs_f64();
    let report = watched(|bars| {
        replay_split(&replicas, &args.split, args.limit, bars)
            .with_context(|| format!("replaying {}", data.source))
    })?;
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "replay of {} ({}, {} episodes, {} floor plans from {} split(s), {threads} threads)",
        args.split, data.source, report.total.episodes, report.floor_plans, report.splits
    );
    print!("{}", report.table());
    print_failures(&report, args.show);
    println!(
        "\n{} interactions, {} hit; floor plans built in {built_s:.1} s (reading included); wall {wall_s:.1} s",
        report.total.interactions, report.total.hits
    );
    args.output.write(&report.to_json())
}

/// The failed steps by reason, and the first `show` of them.
fn print_failures(report: &ReplayReport, show: usize) {
    if report.reasons.is_empty() {
        return;
    }
    println!("\nfailed steps by reason:\n{}", report.reason_table());
    println!("first {} failures:", show.min(report.failures.len()));
    for f in report.failures.iter().take(show) {
        println!("  {} step {} {}: {}", f.key, f.step, f.action, f.reason);
    }
}
