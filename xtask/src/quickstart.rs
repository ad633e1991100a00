//! `quickstart` and `gen-fixtures`: the whole agent without a download (hacr-experiments'
//! `quickstart` does the work), and the embedded synthetic set written as an ALFRED root.

use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::SyntheticConfig;
use hacr_experiments::quickstart;

use crate::common::{json_to, watched, AgentSizes};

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
    let config = SyntheticConfig {
        splits: vec![
            ("train".into(), args.train),
            ("valid_seen".into(), args.valid),
        ],
        annotations: 3,
        seed: args.seed,
    };
    let trajectories = hacr_alfred::generate_synthetic(&config);
    hacr_alfred::write_synthetic_root(&args.out, &trajectories)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {} synthetic trajectories under {}",
        trajectories.len(),
        args.out.display()
    );
    Ok(())
}

/// Runs `quickstart`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut config = args.sizes.base()?;
    (config.series, config.seed, config.resume) = (args.series, args.seed, args.resume);
    println!(
        "hacr quickstart: every level trained small on procedural episodes of series {} (the expert planner, template language written for hacr; no download), then the whole agent closed-loop on {} episodes of series {}.",
        config.series,
        config.eval_episodes,
        config.eval_series()
    );
    let (started, out) = (std::time::Instant::now(), args.out.display());
    let report = watched(|bars| {
        quickstart(&args.out, &config, bars).with_context(|| format!("quickstart into {out}"))
    })?;
    crate::plot::component_dirs(&args.out)?
        .iter()
        .for_each(|d| crate::plot::report(d));
    let (agent, masker) = (&report.outcome.report, &report.learned_masker.report);
    print!("\n{}", report.levels_table());
    println!(
        "\nThe whole agent closed-loop, every level learned (PCC, OEM, master with loop escape, seven policies), masks from the simulator's instances (ALFRED's choice rule), {} episodes:",
        report.outcome.records.len()
    );
    print!("{}\n{}", agent.table(), agent.end_table());
    let sr_gc = |f: &hacr_orchestrator::EvalFigures| (100.0 * f.sr, 100.0 * f.gc);
    let ((osr, ogc), (lsr, lgc)) = (sr_gc(&agent.overall), sr_gc(&masker.overall));
    println!(
        "\nwith the learned masker instead: SR {lsr:.2}%, GC {lgc:.2}% (simulator's instances: SR {osr:.2}%, GC {ogc:.2}%); failed episodes whose first failure is a mask: {:.2}%; the evaluations {:.1} s",
        100.0 * masker.mask_first_share,
        report.eval_s
    );
    if let Some(flat) = &report.flat {
        let (fsr, fgc) = sr_gc(&flat.report.overall);
        println!("the flat baseline (one network over every action, all instructions concatenated; the paper's Table 2b), simulator's instances: SR {fsr:.2}%, GC {fgc:.2}% against the whole agent's {osr:.2}%, {ogc:.2}%");
    }
    println!("\nProcedural rooms are small and their language is templated: this shows the levels learn and compose, not how ALFRED's rooms go (docs/results/agent.md).");
    let charts: Vec<String> = report
        .charts
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    println!("charts: {}", charts.join(", "));
    match &report.gif {
        Some(path) => println!("one episode as a GIF: {}", path.display()),
        None => println!("no episode to draw"),
    }
    let seconds = started.elapsed().as_secs_f64();
    println!("checkpoints in {out} (try: cargo xtask eval --run {out} --limit 10); {seconds:.1} s in all");
    json_to(args.json.as_deref(), &report.to_json())
}
