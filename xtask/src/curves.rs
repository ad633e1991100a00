//! `curves`: subgoal SR of the seven policies against their epoch (the paper's Fig. 6) and the
//! whole agent's task SR against the master's epoch (Fig. 4a), on procedural episodes
//! (hacr-experiments' `epoch_curves` does the work).

use std::path::PathBuf;

use hacr_experiments::{epoch_curves, CurveJob};

use crate::common::{show, watched, AgentSizes};

/// Arguments of `curves`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folder: RUN/full the full agent, RUN/master-epochs and RUN/policy-epochs each kept
    /// epoch, RUN/task-curve and RUN/subgoal-curve the curves (epochs.json and curves.svg,
    /// which `cargo xtask plot --run RUN/task-curve` redraws); a rerun reuses every score.
    #[arg(long, default_value = "runs/curves")]
    run: PathBuf,
    /// Seeds the full agent's training and its random streams.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The master's epochs: the task curve's length (default: the quickstart's 8, or its tiny
    /// setting's).
    #[arg(long)]
    master_epochs: Option<usize>,
    /// The policies' epochs: the subgoal curve's length (default: the quickstart's 3).
    #[arg(long)]
    policy_epochs: Option<usize>,
    #[command(flatten)]
    sizes: AgentSizes,
    /// Write both curves (per epoch, plateau epochs, chart paths) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `curves`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut base = args.sizes.base()?;
    base.seed = args.seed;
    base.master_epochs = args.master_epochs.unwrap_or(base.master_epochs);
    base.policy_epochs = args.policy_epochs.unwrap_or(base.policy_epochs);
    let job = CurveJob {
        run: args.run.clone(),
        base,
    };
    let report = watched(|bars| epoch_curves(&job, bars))?;
    show(report.summary(), args.json.as_deref(), &report)
}
