//! `train-agent`: every level of the agent trained into one run folder, stage by stage
//! (hacr-experiments' `train_levels` does the work), ending with the timing table.

use std::path::PathBuf;

use hacr_experiments::{train_levels, AgentData, AgentRecipe};

use crate::common::{resolve_data, watched, Output};

/// Arguments of `train-agent`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT. Not read with --tiny.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Run folder: every level and RUN/train-agent.json (each stage's settings, time, folders); a
    /// rerun keeps finished stages, resumes an unfinished one, refuses a started one's changes.
    #[arg(long, default_value = "runs/agent")]
    out: PathBuf,
    /// The same stages at test size on procedural episodes of series 1 (seconds, no data).
    #[arg(long)]
    tiny: bool,
    /// Also train the flat baseline (the paper's Table 2b) into RUN/flat (3 epochs).
    #[arg(long)]
    flat: bool,
    /// Leave the trajectories of these train floor plans (scene numbers, comma-separated) out
    /// of every stage: an unseen stand-in, scored with `eval --split train --scenes ...`.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Seeds every level's weights, order and augmentation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Change one stage setting, `STAGE.FIELD=VALUE` (repeatable), e.g. `master.epochs=6`,
    /// `master.trajectories=500`, `encoder.epochs=4`, `masker.epochs=0` (no masker),
    /// `policies.sizes.hidden=512`; `--show-recipe` prints every field with its default.
    #[arg(long = "set", value_name = "STAGE.FIELD=VALUE")]
    sets: Vec<String>,
    /// Print the recipe (every stage's settings) as JSON and stop.
    #[arg(long)]
    show_recipe: bool,
    #[command(flatten)]
    output: Output,
}

/// Runs `train-agent`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.output.threads()?;
    let recipe = AgentRecipe {
        seed: args.seed,
        threads,
        excluded_scenes: args.exclude_scenes.clone(),
        ..AgentRecipe::chosen(args.tiny, args.flat)
    };
    let recipe = recipe.with_sets(&args.sets)?;
    if args.show_recipe {
        println!("{}", serde_json::to_string_pretty(&recipe)?);
        return Ok(());
    }
    let data = if args.tiny {
        AgentData::tiny()
    } else {
        let root = resolve_data(args.alfred.as_deref(), false)?;
        eprintln!("reading {} and rebuilding its floor plans", root.source);
        AgentData::alfred(root.root.path())?
    };
    let report = watched(|bars| train_levels(&args.out, &data, &recipe, bars))?;
    args.output.show(report.summary(), &report)
}
