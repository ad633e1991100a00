//! `eval`, `eval-merge` and `replay-actseqs`: the whole agent run closed-loop on every
//! annotation of a split (hacr-experiments' `prepare_eval` and hacr-orchestrator do the work),
//! shards joined into the result of one run, and a leaderboard file replayed.

use std::path::PathBuf;

use anyhow::Context;
use hacr_experiments::{prepare_eval, write_gifs, AgentEval};
use hacr_orchestrator::{
    actseqs, merge_episodes, replay_actseqs, AgentConfig, HistoryRules, LevelRuns, LookAround,
    Oracles, PccGrammar, ReplayedEntry,
};

use crate::common::{episodes, json_to, watched, write_json, Episodes, NavRules, Output, Preset};

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder holding every level (pcc/, oem/, master/, subgoal-*/) and the evaluation.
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
    /// The policies' run holds one shared policy (RUN/subgoal-shared, `train-subgoal --shared`).
    #[arg(long)]
    shared_policy: bool,
    /// Run the flat baseline of FLAT/subgoal-flat (`train-subgoal flat`; the paper's Table 2b)
    /// instead of the hierarchy; only the masks oracle applies.
    #[arg(long, value_name = "FLAT")]
    flat: Option<PathBuf>,
    /// No OEM (Table 2a): the master (`train-master --object-source none`) reads no object and
    /// the gate lets every MANIPULATE through.
    #[arg(long)]
    no_oem: bool,
    /// oracle (the simulator's instances), learned (the run's own), learned:RUN or
    /// external:CMD; episodes go to RUN/eval-<split>, else RUN/eval-<split>-<masker>.
    #[arg(long, default_value = "oracle")]
    masker: String,
    /// Levels replaced by their oracles, comma-separated: pcc, oem, nav (the planner's path),
    /// interactions (the expert's), masks (target masks), or all.
    #[arg(long, default_value = "")]
    oracle: String,
    /// The group of hand-written inference rules (hacr-model.md §14).
    #[arg(long, value_enum, default_value = "paper")]
    preset: Preset,
    /// Plan decoding, overriding the preset: off (a plan breaking the grammar ends as
    /// InvalidPlan) or constrained (the best plan that keeps it).
    #[arg(long)]
    pcc_grammar: Option<String>,
    /// MANIPULATE masked for N steps at the start and after each try (paper 0, mcr-parity 3).
    #[arg(long)]
    manipulate_cooldown: Option<usize>,
    /// The history rules, off or WINDOW,MAX_MANIPULATE (paper off, mcr-parity 20,3).
    #[arg(long)]
    history_rules: Option<String>,
    /// The gate's threshold on the masker's best score for the object (paper 0, mcr-parity 0.3).
    #[arg(long)]
    gate_min_score: Option<f32>,
    /// An interaction step changing the ego features less than this fails, or off (paper off,
    /// mcr-parity 1.0).
    #[arg(long)]
    nochange_fail: Option<String>,
    /// Interactions per MANIPULATE before the chain is cut, or none (paper none, mcr-parity 3).
    #[arg(long)]
    max_chain: Option<String>,
    #[command(flatten)]
    nav: NavRules,
    /// Step cap of an episode (ALFRED's leaderboard: 1000; the public code's validation: 400).
    #[arg(long, default_value_t = 1000)]
    max_steps: usize,
    /// Failed actions that end an episode.
    #[arg(long, default_value_t = 10)]
    max_failures: usize,
    /// Count the side views as actions (8 per navigation step, the public code's leaderboard).
    #[arg(long)]
    count_look_around: bool,
    /// The loop escape module's window W.
    #[arg(long, default_value_t = 10)]
    lem_window: usize,
    /// The global seed every episode's random stream is drawn from.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Trajectories spread evenly over the split (default: all); procedural: the first N (30).
    #[arg(long)]
    limit: Option<usize>,
    /// Episodes run at once.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Run only shard K of N (every N-th episode from the K-th, K from 0); `eval-merge` joins.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Continue RUN/eval-<split>/episodes.jsonl, refusing it if run with other settings (without
    /// it: same settings are continued anyway, other settings left alone for eval-<split>-2/).
    #[arg(long)]
    resume: bool,
    /// Episodes file, instead of RUN/eval-<split>/episodes.jsonl.
    #[arg(long)]
    episodes_file: Option<PathBuf>,
    #[command(flatten)]
    output: Output,
    /// Write the actions in ALFRED's leaderboard format here (for AI2-THOR or `replay-actseqs`).
    #[arg(long)]
    export_actseqs: Option<PathBuf>,
    /// Write the --episodes as animated GIFs into this folder (actions, subtasks, masks).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Episodes for --video: `<key>#<annotation>`, `trial_T...#0` or `<index>#<annotation>`
    /// (default: the first success and the first failure).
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
    config.obstruction_threshold = args.nav.evasion();
    if args.count_look_around {
        config.look_around = LookAround::Counted;
    }
    config.lem_window = (!args.nav.no_lem).then_some(args.lem_window);
    config.oracles = Oracles::parse(&args.oracle)?;
    (config.seed, config.flat, config.no_oem) = (args.seed, args.flat.is_some(), args.no_oem);
    Ok(config)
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
        episodes: source.spread_or(args.limit, 30)?,
        shard: args.shard,
        episodes_file: args.episodes_file.clone(),
        resume: args.resume,
        workers: args.workers,
    };
    let prepared = prepare_eval(&source, &job, &config)?;
    eprintln!("{}", prepared.describe(&source, &config));
    let done = watched(|bars| prepared.run(&source, &config, bars))?;
    print!("{}", done.summary());
    args.output.write(&done.to_json())?;
    let (outcome, split) = (&done.outcome, source.split());
    if let Some(dir) = &args.video {
        for (r, path, frames) in write_gifs(&source, outcome, dir, &args.episodes, args.frame_ms)? {
            eprintln!(
                "{} ({:?}): {frames} frames in {}",
                r.id,
                r.end,
                path.display()
            );
        }
    }
    if let Some(path) = &args.export_actseqs {
        write_json(path, &actseqs(&outcome.records, split))?;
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
    print!("{}", ReplayedEntry::summary(&entries, &source.describe()));
    json_to(args.json.as_deref(), &entries)
}

/// Runs `eval-merge`.
pub fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let outcome = merge_episodes(&args.files)?;
    print!("{}", outcome.report.summary());
    json_to(args.json.as_deref(), &outcome.report.to_json())
}
