//! `ablations`: the paper's ablations, each variant built from the full agent per seed and
//! scored closed-loop (hacr-experiments' `run_ablations` does the work).

use std::path::PathBuf;

use hacr_experiments::{choose_variants, run_ablations, AblationJob};

use crate::common::{show, watched, AgentSizes};

/// Arguments of `ablations`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ALFRED root. Not supported yet: the variants are trained and scored on procedural
    /// episodes (the quickstart's sizes); with a root the command stops and says so.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Run folder: RUN/seed-<s>/full holds each seed's full agent, RUN/seed-<s>/<variant> each
    /// retrained level and each variant's episodes; a rerun reuses what is finished.
    #[arg(long, default_value = "runs/ablations")]
    run: PathBuf,
    /// Training seeds: 1, 2, ... up to this many.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Variants to run beside the full agent, comma-separated (default: all built ones):
    /// no-oem, flat, shared-policy, unified-stream, no-augmentation, ego-only, no-vision,
    /// no-language, goal-only, single-nav-instruction, strict-pair, no-lem, lem-w4, lem-w6,
    /// lem-w8, lem-w12, lem-w14, mcr-parity (underscores for hyphens too: mcr_parity).
    #[arg(long, value_delimiter = ',')]
    variants: Vec<String>,
    #[command(flatten)]
    sizes: AgentSizes,
    /// Write the rows (per seed, mean, std, the paper's figure, agreement) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `ablations`.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.alfred.is_none(),
        "ablations on ALFRED are not built yet: each seed needs every level retrained on the \
         replicas (hours per seed on 2 cores); run without --alfred for the procedural ablations"
    );
    anyhow::ensure!(args.seeds >= 1, "--seeds must be at least 1");
    let base = args.sizes.base()?;
    let job = AblationJob {
        run: args.run.clone(),
        base,
        seeds: (1..=args.seeds).collect(),
        variants: choose_variants(&args.variants)?,
    };
    eprintln!("{}", job.describe());
    let report = watched(|bars| run_ablations(&job, bars))?;
    show(report.summary(), args.json.as_deref(), &report.to_json())
}
