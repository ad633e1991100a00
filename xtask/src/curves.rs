//! `curves`: subgoal SR of the seven policies against their epoch (the paper's Fig. 6) and the
//! whole agent's task SR against the master's epoch (Fig. 4a), on procedural episodes
//! (hacr-orchestrator's `epoch_curves` does the work).

use std::path::PathBuf;

use hacr_experiments::{epoch_curves, CurveJob};

use crate::common::{write_json, AgentSizes, Bars};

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
    if let Some(n) = args.master_epochs {
        base.master_epochs = n;
    }
    if let Some(n) = args.policy_epochs {
        base.policy_epochs = n;
    }
    let job = CurveJob {
        run: args.run.clone(),
        base,
    };
    let bars = Bars::default();
    let report = epoch_curves(&job, &bars)?;
    bars.finish();
    let (task, subgoal) = report.tables();
    println!("Task SR against the master's epoch (Fig. 4a):");
    print!("{task}");
    println!("\nSubgoal SR against the policies' epoch (Fig. 6; expert prefix, then the policy):");
    print!("{subgoal}");
    let epoch = |e: Option<usize>| e.map_or("-".to_string(), |e| e.to_string());
    println!(
        "\nplateau (first epoch within one point of the best): master {} (paper, full size: about epoch 25), policies {} (paper: about 2)",
        epoch(report.task_plateau),
        epoch(report.subgoal_plateau)
    );
    for chart in &report.charts {
        println!("chart: {}", chart.display());
    }
    if let Some(path) = &args.json {
        write_json(path, &report)?;
    }
    Ok(())
}
