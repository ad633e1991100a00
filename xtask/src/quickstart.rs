//! `quickstart` and `gen-fixtures`: the whole agent without a download (hacr-experiments'
//! `quickstart` does the work), and the embedded synthetic set written as an ALFRED root.

use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::SyntheticConfig;
use hacr_experiments::quickstart;
use hacr_nn::curves::component_dirs;

use crate::common::{show, watched, AgentSizes};
use crate::plot::report as report_curves;

/// Arguments of `quickstart`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folder for every level's checkpoint and the evaluation (RUN/eval-procedural/).
    #[arg(long, default_value = "runs/quickstart")]
    out: PathBuf,
    /// The procedural series the levels learn from (the agent is scored on SERIES + 1000).
    #[arg(long, default_value_t = 1)]
    series: u64,
    /// Seeds every level's training and the agent's random streams.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Continue each level's training and the evaluation where an earlier quickstart into the
    /// same folder stopped.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    sizes: AgentSizes,
    /// Also write the levels' figures and the evaluation's report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `gen-fixtures`.
#[derive(Debug, clap::Args)]
pub struct GenArgs {
    /// Folder to write the ALFRED root into.
    #[arg(long)]
    out: PathBuf,
    /// Training trajectories.
    #[arg(long, default_value_t = 600)]
    train: usize,
    /// valid_seen trajectories.
    #[arg(long, default_value_t = 80)]
    valid: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 7)]
    seed: u64,
}

/// Runs `gen-fixtures`.
pub fn generate(args: GenArgs) -> anyhow::Result<()> {
    let config = SyntheticConfig::train_valid(args.train, args.valid, args.seed);
    let trajectories = hacr_alfred::generate_synthetic(&config);
    hacr_alfred::write_synthetic_root(&args.out, &trajectories)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let (n, out) = (trajectories.len(), args.out.display());
    println!("wrote {n} synthetic trajectories under {out}");
    Ok(())
}

/// Runs `quickstart`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = args.sizes.base()?;
    (config.series, config.seed, config.resume) = (args.series, args.seed, args.resume);
    println!("{}", config.describe());
    let (started, out) = (std::time::Instant::now(), args.out.display());
    let report = watched(|bars| {
        quickstart(&args.out, &config, bars).with_context(|| format!("quickstart into {out}"))
    })?;
    component_dirs(&args.out)?
        .iter()
        .for_each(|d| report_curves(d));
    let summary = report.summary(&args.out, started.elapsed().as_secs_f64());
    show(summary, args.json.as_deref(), &report.to_json())
}
