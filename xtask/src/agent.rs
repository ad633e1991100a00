//! `eval` and `eval-merge`: the whole agent run closed-loop on every annotation of a split
//! (hacr-orchestrator does the work), and shards joined into the result of one run.

use std::path::PathBuf;

use anyhow::Context;
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_orchestrator::{
    episodes_file, eval_items, load_levels, merge_episodes, run_eval, AgentConfig, EvalJob,
    EvalReport, LevelRuns, LookAround, Oracles, PccGrammar, Preset,
};

use crate::common::{episodes, set_threads, write_json, Bars};

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ALFRED root; falls back to ALFRED_ROOT, else procedural episodes (series
    /// --procedural-seed).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split evaluated: every annotation of every trajectory is one episode.
    #[arg(long, default_value = "valid_seen")]
    split: String,
    /// Run folder holding every level (pcc/, oem/, master/, subgoal-*/); the episodes go to
    /// RUN/eval-<split>/.
    #[arg(long, default_value = "runs/a")]
    run: PathBuf,
    /// Run folder of the PCC, when not --run.
    #[arg(long)]
    pcc: Option<PathBuf>,
    /// Run folder of the OEM, when not --run.
    #[arg(long)]
    oem: Option<PathBuf>,
    /// Run folder of the master, when not --run.
    #[arg(long)]
    master: Option<PathBuf>,
    /// Run folder of the seven interaction policies, when not --run.
    #[arg(long)]
    policies: Option<PathBuf>,
    /// The masker: oracle (the simulator's instances, ALFRED's choice rule), learned:RUN or
    /// external:CMD.
    #[arg(long, default_value = "oracle")]
    masker: String,
    /// Levels replaced by their oracles, comma-separated: pcc (ground-truth plan), oem
    /// (ground-truth objects), nav (the planner's path to the subgoal's end pose), interactions
    /// (the expert's interactions from the current pose), masks (target masks), or all.
    #[arg(long, default_value = "")]
    oracle: String,
    /// The group of hand-written inference rules (hacr-model.md §14): paper or mcr_parity.
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Plan decoding, overriding the preset: off (each instruction's best label; a plan that
    /// breaks the grammar ends as InvalidPlan) or constrained (the best plan that keeps it).
    #[arg(long)]
    pcc_grammar: Option<String>,
    /// Step cap of an episode (ALFRED's leaderboard: 1000; the public code's validation: 400).
    #[arg(long, default_value_t = 1000)]
    max_steps: usize,
    /// Failed actions that end an episode.
    #[arg(long, default_value_t = 10)]
    max_failures: usize,
    /// Count the side views as actions (8 per navigation step, the public code's leaderboard
    /// setting) instead of a free peek.
    #[arg(long)]
    count_look_around: bool,
    /// Turn the loop escape module off.
    #[arg(long)]
    no_lem: bool,
    /// The loop escape module's window W.
    #[arg(long, default_value_t = 10)]
    lem_window: usize,
    /// The global seed every episode's random stream is drawn from.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Trajectories evaluated, spread evenly over the split so every task type shows (default:
    /// all); without ALFRED, the first procedural episodes (default 30).
    #[arg(long)]
    limit: Option<usize>,
    /// Episodes run at once.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Run only shard K of N (every N-th episode from the K-th, K from 0), into
    /// RUN/eval-<split>/episodes.shard-K-of-N.jsonl; `eval-merge` joins the shards.
    #[arg(long)]
    shard: Option<String>,
    /// Continue an evaluation whose episodes file already holds episodes.
    #[arg(long)]
    resume: bool,
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1001)]
    procedural_seed: u64,
    /// Threads of the numeric kernels (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Episodes file, instead of RUN/eval-<split>/episodes.jsonl.
    #[arg(long)]
    episodes: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `eval-merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Episodes files of the shards (each `episodes.shard-K-of-N.jsonl`).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn parse_shard(text: &str) -> anyhow::Result<(usize, usize)> {
    let (k, n) = text
        .split_once('/')
        .with_context(|| format!("--shard {text:?}: give K/N, e.g. 0/2"))?;
    Ok((
        k.trim()
            .parse()
            .with_context(|| format!("--shard {text:?}: K"))?,
        n.trim()
            .parse()
            .with_context(|| format!("--shard {text:?}: N"))?,
    ))
}

/// The agent's configuration from the arguments.
fn agent_config(args: &EvalArgs) -> anyhow::Result<AgentConfig> {
    let mut config = AgentConfig::preset(Preset::parse(&args.preset)?);
    config.budget.max_steps = args.max_steps;
    config.budget.max_failures = args.max_failures;
    if let Some(g) = &args.pcc_grammar {
        config.pcc_grammar = match g.as_str() {
            "off" => PccGrammar::Off,
            "constrained" => PccGrammar::Constrained,
            other => anyhow::bail!("--pcc-grammar {other:?}: give off or constrained"),
        };
    }
    if args.count_look_around {
        config.look_around = LookAround::Counted;
    }
    config.lem_window = (!args.no_lem).then_some(args.lem_window);
    config.oracles = Oracles::parse(&args.oracle)?;
    config.seed = args.seed;
    Ok(config)
}

fn print_report(report: &EvalReport) {
    print!("{}", report.table());
    println!();
    print!("{}", report.end_table());
    println!();
    print!("{}", report.subgoal_table());
    println!(
        "\nexact plans {} of {}; failed episodes whose first failure is a mask: {:.2}%; mean length {:.1} (successes) / {:.1} (failures) actions; per episode {:.2} loop escapes, {:.2} evasions, {:.2} gate misses",
        report.exact_plans,
        report.overall.episodes,
        100.0 * report.mask_first_share,
        report.mean_length.0,
        report.mean_length.1,
        report.per_episode.0,
        report.per_episode.1,
        report.per_episode.2
    );
    if report.overall.episodes != report.expected {
        println!(
            "warning: {} episodes recorded of {} asked for",
            report.overall.episodes, report.expected
        );
    }
    println!("The replicas are not AI2-THOR: the paper's column compares the level, not identity.");
}

/// Runs `eval`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let config = agent_config(&args)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let episodes_asked = match (args.limit, source.is_alfred()) {
        (Some(n), true) => source.spread(n)?,
        (limit, _) => source.first(limit, 30),
    };
    let expected = eval_items(&source, &episodes_asked, None)?.len();
    let items = eval_items(&source, &episodes_asked, shard)?;
    let masker = if config.oracles.masks {
        None
    } else {
        let (masker, _) = AnyMasker::parse(&args.masker)
            .with_context(|| format!("loading the masker {:?}", args.masker))?
            .with_context(|| {
                format!(
                    "unknown --masker {:?}: give oracle, learned:RUN or external:CMD",
                    args.masker
                )
            })?;
        Some(masker)
    };
    let pick = |own: &Option<PathBuf>| Some(own.clone().unwrap_or_else(|| args.run.clone()));
    let runs = LevelRuns {
        pcc: pick(&args.pcc),
        oem: pick(&args.oem),
        master: pick(&args.master),
        policies: pick(&args.policies),
    };
    let levels = load_levels(&runs, masker, &config)?;
    let split_name = source.split().unwrap_or("procedural").to_string();
    let file = args
        .episodes
        .clone()
        .unwrap_or_else(|| episodes_file(&args.run.join(format!("eval-{split_name}")), shard));
    eprintln!(
        "{} episodes of {} ({}); preset {:?}, oracles {}, masker {}, look-around {:?}; episodes in {}",
        items.len(),
        source.describe(),
        shard.map_or("all".to_string(), |(k, n)| format!("shard {k}/{n}")),
        config.preset,
        config.oracles.describe(),
        if config.oracles.masks { "target (oracle)" } else { args.masker.as_str() },
        config.look_around,
        file.display()
    );
    let job = EvalJob {
        source: &source,
        items: items.clone(),
        expected,
        levels: &levels,
        config: &config,
        episodes_file: file,
        resume: args.resume,
        workers: args.workers,
    };
    let started = std::time::Instant::now();
    let bars = Bars::default();
    let outcome = run_eval(&job, &bars)?;
    bars.finish();
    let wall = started.elapsed().as_secs_f64();
    print_report(&outcome.report);
    println!("\ntime per level (summed over the episodes of this run and earlier ones resumed):");
    print!("{}", outcome.report.timing_table());
    eprintln!(
        "wall time {wall:.1} s ({:.3} episodes/s over the {} episodes of this shard)",
        outcome.records.len() as f64 / wall.max(1e-9),
        outcome.records.len()
    );
    if let Some(path) = &args.json {
        let mut value = outcome.report.to_json();
        value["timing_s"] = serde_json::to_value(outcome.report.timing)?;
        value["wall_s"] = serde_json::json!(wall);
        write_json(path, &value)?;
    }
    Ok(())
}

/// Runs `eval-merge`.
pub fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let outcome = merge_episodes(&args.files)?;
    print_report(&outcome.report);
    if let Some(path) = &args.json {
        write_json(path, &outcome.report.to_json())?;
    }
    Ok(())
}
