//! `cargo xtask replay`: ALFRED's recorded experts replayed in replica worlds
//! (`hacr_episodes::expert::replay_split` does the work).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use hacr_episodes::expert::replay_split;

use crate::common::{resolve_data, watched, Output};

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
    /// Replay only N trajectories, spread evenly over the split (sorted by key), as every
    /// `--limit` but `features`'.
    #[arg(long)]
    limit: Option<usize>,
    /// Free cells only where some expert stood, not also ALFRED's reachable positions
    /// (`<alfred>/layouts/FloorPlanN-layout.npy`, read by default where the folder exists).
    #[arg(long)]
    no_layouts: bool,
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
    let mut data = resolve_data(args.alfred.as_deref(), false)?;
    if args.no_layouts {
        data.layouts = None;
    }
    let replicas = watched(|bars| data.load_replicas(bars))?;
    let built_s = started.elapsed().as_secs_f64();
    let report = watched(|bars| {
        replay_split(&replicas, &args.split, args.limit, bars)
            .with_context(|| format!("replaying {}", data.source))
    })?;
    print!("{}", report.summary(args.show));
    let wall_s = started.elapsed().as_secs_f64();
    println!("{}, {threads} threads; floor plans built in {built_s:.1} s (reading included); wall {wall_s:.1} s", data.source);
    args.output.write(&report.to_json())
}
