//! `eval`, `eval-merge` and `replay-actseqs`: the whole agent run closed-loop on every
//! annotation of a split (hacr-experiments' `prepare_eval` and hacr-orchestrator do the work),
//! shards joined into the result of one run, and a leaderboard file replayed.

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::Source;
use hacr_experiments::{prepare_eval, write_gifs, AgentEval, AgentEvalOutcome};
use hacr_orchestrator::{
    actseqs, merge_episodes, replay_actseqs, AgentConfig, EvalReport, HistoryRules, LevelRuns,
    LookAround, Oracles, PccGrammar,
};

use crate::common::{episodes, json_to, spread, watched, write_json, Episodes, Output, Preset};

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    data: Episodes,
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
    /// The policies' run holds one shared policy for all seven types (RUN/subgoal-shared,
    /// `train-subgoal --shared`) instead of seven.
    #[arg(long)]
    shared_policy: bool,
    /// Run the flat baseline instead of the hierarchy (the paper's Table 2b): the one policy
    /// in FLAT/subgoal-flat (`cargo xtask train-subgoal flat --out FLAT`) acts whole episodes
    /// from the goal and all instructions concatenated; only the masks oracle applies.
    #[arg(long, value_name = "FLAT")]
    flat: Option<PathBuf>,
    /// No OEM (the paper's Table 2a): the master, trained with `train-master --object-source
    /// none`, reads no object, and the MANIPULATE gate lets every MANIPULATE through.
    #[arg(long)]
    no_oem: bool,
    /// The masker: oracle (the simulator's instances, ALFRED's choice rule), learned (the
    /// run's own, RUN/masker and RUN/masker-regions), learned:RUN (another run's) or
    /// external:CMD. The episodes go to RUN/eval-<split> with the oracle, else to
    /// RUN/eval-<split>-learned-masker (or -masker-<name>).
    #[arg(long, default_value = "oracle")]
    masker: String,
    /// Levels replaced by their oracles, comma-separated: pcc (ground-truth plan), oem
    /// (ground-truth objects), nav (the planner's path to the subgoal's end pose), interactions
    /// (the expert's interactions from the current pose), masks (target masks), or all.
    #[arg(long, default_value = "")]
    oracle: String,
    /// The group of hand-written inference rules (hacr-model.md §14).
    #[arg(long, value_enum, default_value = "paper")]
    preset: Preset,
    /// Plan decoding, overriding the preset: off (each instruction's best label; a plan that
    /// breaks the grammar ends as InvalidPlan) or constrained (the best plan that keeps it).
    #[arg(long)]
    pcc_grammar: Option<String>,
    /// MANIPULATE masked in the first N steps and for N steps after each attempt (overrides
    /// the preset: paper 0, mcr-parity 3).
    #[arg(long)]
    manipulate_cooldown: Option<usize>,
    /// The 20-action history rules, `off` or `WINDOW,MAX_MANIPULATE` (overrides the preset:
    /// paper off, mcr-parity 20,3).
    #[arg(long)]
    history_rules: Option<String>,
    /// The gate's threshold on the masker's best score for the subtask's object (overrides the
    /// preset: paper 0, mcr-parity 0.3).
    #[arg(long)]
    gate_min_score: Option<f32>,
    /// An interaction step whose ego features change by less than this counts as failed, or
    /// `off` (overrides the preset: paper off, mcr-parity 1.0).
    #[arg(long)]
    nochange_fail: Option<String>,
    /// Interactions per MANIPULATE before the rest of the chain is skipped, or `none` for no
    /// limit (overrides the preset: paper none, mcr-parity 3).
    #[arg(long)]
    max_chain: Option<String>,
    /// Turn obstruction evasion off.
    #[arg(long)]
    no_evasion: bool,
    /// Obstruction evasion's threshold on the ego features' L2 change between steps.
    #[arg(long, default_value_t = 1.0)]
    evasion_threshold: f64,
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
    /// all); without ALFRED, the first N procedural episodes (default 30).
    #[arg(long)]
    limit: Option<usize>,
    /// Episodes run at once.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Run only shard K of N (every N-th episode from the K-th, K from 0), into
    /// RUN/eval-<split>/episodes.shard-K-of-N.jsonl; `eval-merge` joins the shards.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Continue an evaluation whose episodes file already holds episodes.
    #[arg(long)]
    resume: bool,
    /// Episodes file, instead of RUN/eval-<split>/episodes.jsonl.
    #[arg(long)]
    episodes_file: Option<PathBuf>,
    #[command(flatten)]
    output: Output,
    /// Write every episode's actions in ALFRED's leaderboard format here (the ALFRED
    /// repository's models/eval/leaderboard.py): replayable in AI2-THOR 2.1.0, or in the
    /// replicas with `replay-actseqs`.
    #[arg(long)]
    export_actseqs: Option<PathBuf>,
    /// Write the episodes named by --episodes as animated GIFs into this folder (the action,
    /// the subtask or plan item it served, and the object its mask chose, tinted).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Episodes to draw with --video, comma-separated: a record id (`<key>#<annotation>`), its
    /// end (`trial_T...#0`) or `<index>#<annotation>` (default: the first success and the first
    /// failure).
    #[arg(long, value_delimiter = ',')]
    episodes: Vec<String>,
    /// Milliseconds per GIF frame.
    #[arg(long, default_value_t = 250)]
    frame_ms: u32,
}

/// Arguments of `replay-actseqs`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The leaderboard file (`{"tests_seen": [{task_id: [api_action, ...]}], "tests_unseen":
    /// [...]}`).
    file: PathBuf,
    /// ALFRED root; falls back to ALFRED_ROOT, else procedural episodes (task ids
    /// trial_P<series>_<index>).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// The split whose episodes the task ids name.
    #[arg(long, default_value = "valid_seen")]
    split: String,
    /// Write every entry's outcome as JSON here.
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

/// `K/N` of `--shard`.
fn parse_shard(text: &str) -> anyhow::Result<(usize, usize)> {
    let (k, n) = text.split_once('/').context("give K/N, e.g. 0/2")?;
    Ok((
        k.trim().parse().context("K")?,
        n.trim().parse().context("N")?,
    ))
}

/// `word` (`off`, `none`) as `None`, else the number `text` is.
fn unless<T: std::str::FromStr>(text: &str, word: &str, flag: &str) -> anyhow::Result<Option<T>> {
    if text == word {
        return Ok(None);
    }
    let number = text.parse().ok();
    number
        .map(Some)
        .with_context(|| format!("--{flag} {text:?}: give {word} or a number"))
}

/// The agent's configuration from the arguments.
fn agent_config(args: &EvalArgs) -> anyhow::Result<AgentConfig> {
    let mut config = AgentConfig::preset(hacr_orchestrator::Preset::parse(args.preset.name())?);
    config.budget.max_steps = args.max_steps;
    config.budget.max_failures = args.max_failures;
    config.pcc_grammar = match args.pcc_grammar.as_deref() {
        None => config.pcc_grammar,
        Some("off") => PccGrammar::Off,
        Some("constrained") => PccGrammar::Constrained,
        Some(other) => anyhow::bail!("--pcc-grammar {other:?}: give off or constrained"),
    };
    config.manipulate_cooldown = args
        .manipulate_cooldown
        .unwrap_or(config.manipulate_cooldown);
    if let Some(h) = args.history_rules.as_deref().filter(|h| *h != "off") {
        let (w, m) = h
            .split_once(',')
            .with_context(|| format!("--history-rules {h:?}: give off or WINDOW,MAX"))?;
        let window = w.trim().parse().context("--history-rules WINDOW")?;
        let max_manipulate = m.trim().parse().context("--history-rules MAX")?;
        config.history_rules = Some(HistoryRules {
            window,
            max_manipulate,
        });
    } else if args.history_rules.is_some() {
        config.history_rules = None;
    }
    config.gate_min_score = args.gate_min_score.unwrap_or(config.gate_min_score);
    if let Some(n) = &args.nochange_fail {
        config.nochange_fail = unless(n, "off", "nochange-fail")?;
    }
    if let Some(m) = &args.max_chain {
        config.max_chain = unless(m, "none", "max-chain")?;
    }
    config.obstruction_threshold = (!args.no_evasion).then_some(args.evasion_threshold);
    if args.count_look_around {
        config.look_around = LookAround::Counted;
    }
    config.lem_window = (!args.no_lem).then_some(args.lem_window);
    config.oracles = Oracles::parse(&args.oracle)?;
    (config.seed, config.flat, config.no_oem) = (args.seed, args.flat.is_some(), args.no_oem);
    Ok(config)
}

/// The tables of an evaluation's report and its one-line figures.
fn print_report(report: &EvalReport) {
    print!(
        "{}\n{}\n{}",
        report.table(),
        report.end_table(),
        report.subgoal_table()
    );
    let (n, (wins, fails), (escapes, evasions, gates)) = (
        report.overall.episodes,
        report.mean_length,
        report.per_episode,
    );
    println!(
        "\nexact plans {} of {n}; failed episodes whose first failure is a mask: {:.2}%; mean length {wins:.1} (successes) / {fails:.1} (failures) actions; per episode {escapes:.2} loop escapes, {evasions:.2} evasions, {gates:.2} gate misses",
        report.exact_plans,
        100.0 * report.mask_first_share,
    );
    if n != report.expected {
        println!(
            "warning: {n} episodes recorded of {} asked for",
            report.expected
        );
    }
    println!("The replicas are not AI2-THOR: the paper's column compares the level, not identity.");
}

/// Runs `eval`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let config = agent_config(&args)?;
    let source = args.data.source()?;
    let pick = |own: &Option<PathBuf>| Some(own.clone().unwrap_or_else(|| args.run.clone()));
    let levels = LevelRuns {
        pcc: pick(&args.pcc),
        oem: pick(&args.oem),
        master: pick(&args.master),
        policies: pick(&args.policies),
        shared_policy: args.shared_policy,
        flat: args.flat.clone(),
    };
    let job = AgentEval {
        run: args.run.clone(),
        levels,
        masker: args.masker.clone(),
        episodes: spread(&source, args.limit, 30)?,
        shard: args.shard,
        episodes_file: args.episodes_file.clone(),
        resume: args.resume,
        workers: args.workers,
    };
    let prepared = prepare_eval(&source, &job, &config)?;
    let shard = args
        .shard
        .map_or("all".into(), |(k, n)| format!("shard {k}/{n}"));
    let masker = if config.oracles.masks {
        "target (oracle)"
    } else {
        args.masker.as_str()
    };
    eprintln!(
        "{} episodes of {} ({shard}); preset {:?}, oracles {}, masker {masker}, look-around {:?}; episodes in {}",
        prepared.items.len(),
        source.describe(),
        config.preset,
        config.oracles.describe(),
        config.look_around,
        prepared.episodes_file.display()
    );
    let done = watched(|bars| prepared.run(&source, &config, bars))?;
    let (outcome, wall) = (&done.outcome, done.wall_s);
    print_report(&outcome.report);
    println!("\ntime per level (summed over the episodes of this run and earlier ones resumed):");
    print!("{}", outcome.report.timing_table());
    let n = outcome.records.len();
    eprintln!(
        "wall time {wall:.1} s ({:.3} episodes/s over the {n} episodes of this shard)",
        n as f64 / wall.max(1e-9)
    );
    write_outputs(&args, &source, &done)
}

/// What `eval` writes besides its tables: the JSON report, the charts' names, the GIFs and the
/// leaderboard file.
fn write_outputs(args: &EvalArgs, source: &Source, done: &AgentEvalOutcome) -> anyhow::Result<()> {
    let outcome = &done.outcome;
    let mut value = outcome.report.to_json();
    value["timing_s"] = serde_json::to_value(outcome.report.timing)?;
    value["wall_s"] = serde_json::json!(done.wall_s);
    args.output.write(&value)?;
    let charts: Vec<String> = done
        .charts
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    eprintln!("charts: {}", charts.join(", "));
    if let Some(dir) = &args.video {
        for (r, path, frames) in write_gifs(source, outcome, dir, &args.episodes, args.frame_ms)? {
            eprintln!(
                "{} ({:?}): {frames} frames in {}",
                r.id,
                r.end,
                path.display()
            );
        }
    }
    if let Some(path) = &args.export_actseqs {
        write_json(path, &actseqs(&outcome.records, source.split()))?;
        let n = outcome.records.len();
        eprintln!("leaderboard actions of {n} episodes in {}", path.display());
    }
    Ok(())
}

/// Runs `replay-actseqs`.
pub fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    let name = args.file.display();
    let text = std::fs::read_to_string(&args.file).with_context(|| format!("reading {name}"))?;
    let file: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {name}"))?;
    let source = episodes(args.alfred.as_deref(), &args.split, 0)?;
    let entries = replay_actseqs(&source, &file).with_context(|| format!("replaying {name}"))?;
    let successes = entries.iter().filter(|e| e.success()).count();
    let satisfied: usize = entries.iter().map(|e| e.satisfied).sum();
    let total: usize = entries.iter().map(|e| e.total).sum();
    println!(
        "{} entries replayed in {}: SR {:.2}% ({successes}), GC {:.2}%, {} refused calls",
        entries.len(),
        source.describe(),
        100.0 * successes as f64 / entries.len().max(1) as f64,
        100.0 * satisfied as f64 / total.max(1) as f64,
        entries.iter().map(|e| e.failed).sum::<usize>()
    );
    json_to(args.json.as_deref(), &entries)
}

/// Runs `eval-merge`.
pub fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let outcome = merge_episodes(&args.files)?;
    print_report(&outcome.report);
    json_to(args.json.as_deref(), &outcome.report.to_json())
}
