//! `eval`, `eval-merge` and `replay-actseqs`: the whole agent run closed-loop on every
//! annotation of a split (hacr-experiments' `prepare_eval` and hacr-orchestrator do the work),
//! shards joined into the result of one run, and a leaderboard file replayed.

use std::path::PathBuf;

use hacr_experiments::{eval_gate, prepare_eval, write_gifs, AgentEval};
use hacr_orchestrator::{actseqs, merge_episodes, parse_shard, replay_actseqs_file, AgentConfig};
use hacr_orchestrator::{GateThreshold, HistoryRules, LevelRuns, LookAround, Oracles, PccGrammar};
use hacr_orchestrator::{ReplayedEntry, RuleOverrides, Setting};

use crate::common::{episodes, show, watched, write_json, Episodes, NavRules, Output, Preset};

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
    oracle: Oracles,
    /// The group of hand-written inference rules (hacr-model.md §14).
    #[arg(long, value_enum, default_value = "paper")]
    preset: Preset,
    /// Plan decoding, overriding the preset: off (a plan breaking the grammar ends as
    /// InvalidPlan) or constrained (the best plan that keeps it).
    #[arg(long)]
    pcc_grammar: Option<PccGrammar>,
    /// MANIPULATE masked for N steps at the start and after each try (paper 0, mcr-parity 3).
    #[arg(long)]
    manipulate_cooldown: Option<usize>,
    /// The history rules, off or WINDOW,MAX_MANIPULATE (paper off, mcr-parity 20,3).
    #[arg(long)]
    history_rules: Option<Setting<HistoryRules>>,
    /// The gate's threshold on the masker's presence score: a number, or calibrated:FILE (another
    /// split's gates); default with --masker learned the run's own (RUN/gate), else paper 0.02.
    #[arg(long)]
    gate_min_score: Option<GateThreshold>,
    /// An interaction step changing the ego features less than this fails, or off (paper off,
    /// mcr-parity 1.0).
    #[arg(long)]
    nochange_fail: Option<Setting<f64>>,
    /// Interactions per MANIPULATE before the chain is cut, or none (paper none, mcr-parity 3).
    #[arg(long)]
    max_chain: Option<Setting<usize>>,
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
    /// Trajectories spread evenly over the split or --scenes (default: all); procedural: N (30).
    #[arg(long)]
    limit: Option<usize>,
    /// Only the trajectories of these floor plans (e.g. train-agent's --exclude-scenes).
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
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

/// The agent's configuration from the arguments, for the episodes `scored` (`Source::name`).
fn agent_config(args: &EvalArgs, scored: &str) -> anyhow::Result<AgentConfig> {
    let asked = args.gate_min_score.as_ref();
    let (gate_min_score, line) = eval_gate(asked, &args.run, &args.masker, scored)?;
    line.inspect(|l| eprintln!("{l}"));
    let rules = RuleOverrides {
        pcc_grammar: args.pcc_grammar,
        manipulate_cooldown: args.manipulate_cooldown,
        history_rules: args.history_rules,
        gate_min_score,
        nochange_fail: args.nochange_fail,
        max_chain: args.max_chain,
    };
    let preset = hacr_orchestrator::Preset::parse(args.preset.name())?;
    let mut config = AgentConfig::preset(preset).with_rules(&rules);
    config.budget.max_steps = args.max_steps;
    config.budget.max_failures = args.max_failures;
    config.obstruction_threshold = args.nav.evasion();
    if args.count_look_around {
        config.look_around = LookAround::Counted;
    }
    config.lem_window = (!args.nav.no_lem).then_some(args.lem_window);
    (config.oracles, config.seed) = (args.oracle, args.seed);
    (config.flat, config.no_oem) = (args.flat.is_some(), args.no_oem);
    Ok(config)
}

/// Runs `eval`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let config = agent_config(&args, &source.name())?;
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
        episodes: source.spread_over_scenes(args.limit, &args.scenes, 30)?,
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
            let (id, end, path) = (&r.id, r.end, path.display());
            eprintln!("{id} ({end:?}): {frames} frames in {path}");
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
    let source = episodes(args.alfred.as_deref(), &args.split, 0)?;
    let entries = replay_actseqs_file(&source, &args.file)?;
    let summary = ReplayedEntry::summary(&entries, &source.describe());
    show(summary, args.json.as_deref(), &entries)
}

/// Runs `eval-merge`.
pub fn merge(args: MergeArgs) -> anyhow::Result<()> {
    let report = merge_episodes(&args.files)?.report;
    show(report.summary(), args.json.as_deref(), &report.to_json())
}
