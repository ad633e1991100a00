//! `eval` and `eval-merge`: the whole agent run closed-loop on every annotation of a split
//! (hacr-orchestrator does the work), and shards joined into the result of one run.

use std::path::PathBuf;

use anyhow::Context;
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_orchestrator::{
    actseqs, episodes_file, eval_items, load_levels, merge_episodes, replay_actseqs, run_eval,
    write_episode_gif, write_plots, AgentConfig, EvalJob, EvalReport, HistoryRules, LevelRuns,
    LookAround, Oracles, PccGrammar, Preset,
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
    /// The group of hand-written inference rules (hacr-model.md §14): paper or mcr_parity.
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Plan decoding, overriding the preset: off (each instruction's best label; a plan that
    /// breaks the grammar ends as InvalidPlan) or constrained (the best plan that keeps it).
    #[arg(long)]
    pcc_grammar: Option<String>,
    /// MANIPULATE masked in the first N steps and for N steps after each attempt (overrides
    /// the preset: paper 0, mcr_parity 3).
    #[arg(long)]
    manipulate_cooldown: Option<usize>,
    /// The 20-action history rules, `off` or `WINDOW,MAX_MANIPULATE` (overrides the preset:
    /// paper off, mcr_parity 20,3).
    #[arg(long)]
    history_rules: Option<String>,
    /// The gate's threshold on the masker's best score for the subtask's object (overrides the
    /// preset: paper 0, mcr_parity 0.3).
    #[arg(long)]
    gate_min_score: Option<f32>,
    /// An interaction step whose ego features change by less than this counts as failed, or
    /// `off` (overrides the preset: paper off, mcr_parity 1.0).
    #[arg(long)]
    nochange_fail: Option<String>,
    /// Interactions per MANIPULATE before the rest of the chain is skipped, or `none` for no
    /// limit (overrides the preset: paper none, mcr_parity 3).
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
    episodes_file: Option<PathBuf>,
    /// Write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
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

/// The masker `--masker` names: `learned` is the learned masker of the run itself.
fn masker_spec(args: &EvalArgs) -> String {
    match args.masker.as_str() {
        "learned" => format!("learned:{}", args.run.display()),
        other => other.to_string(),
    }
}

/// The folder of an evaluation inside the run: `eval-<split>` with the simulator's instances,
/// `eval-<split>-<masker>` with another masker, so both rows of one run are kept side by side.
fn eval_folder(args: &EvalArgs, split: &str) -> String {
    match args.masker.as_str() {
        "oracle" => format!("eval-{split}"),
        "learned" => format!("eval-{split}-learned-masker"),
        other => {
            let name: String = other
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
                .collect();
            format!("eval-{split}-masker-{name}")
        }
    }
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
    if let Some(c) = args.manipulate_cooldown {
        config.manipulate_cooldown = c;
    }
    if let Some(h) = &args.history_rules {
        config.history_rules = match h.as_str() {
            "off" => None,
            pair => {
                let (w, m) = pair
                    .split_once(',')
                    .with_context(|| format!("--history-rules {pair:?}: give off or WINDOW,MAX"))?;
                Some(HistoryRules {
                    window: w.trim().parse().context("--history-rules WINDOW")?,
                    max_manipulate: m.trim().parse().context("--history-rules MAX")?,
                })
            }
        };
    }
    if let Some(g) = args.gate_min_score {
        config.gate_min_score = g;
    }
    if let Some(n) = &args.nochange_fail {
        config.nochange_fail = match n.as_str() {
            "off" => None,
            x => Some(
                x.parse()
                    .with_context(|| format!("--nochange-fail {x:?}: give off or a number"))?,
            ),
        };
    }
    if let Some(m) = &args.max_chain {
        config.max_chain = match m.as_str() {
            "none" => None,
            x => Some(
                x.parse()
                    .with_context(|| format!("--max-chain {x:?}: give none or a number"))?,
            ),
        };
    }
    config.obstruction_threshold = (!args.no_evasion).then_some(args.evasion_threshold);
    if args.count_look_around {
        config.look_around = LookAround::Counted;
    }
    config.lem_window = (!args.no_lem).then_some(args.lem_window);
    config.oracles = Oracles::parse(&args.oracle)?;
    config.seed = args.seed;
    config.flat = args.flat.is_some();
    config.no_oem = args.no_oem;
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
        let (masker, _) = AnyMasker::parse(&masker_spec(&args))
            .with_context(|| format!("loading the masker {:?}", args.masker))?
            .with_context(|| {
                format!(
                    "unknown --masker {:?}: give oracle, learned, learned:RUN or external:CMD",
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
        shared_policy: args.shared_policy,
        flat: args.flat.clone(),
    };
    let levels = load_levels(&runs, masker, &config)?;
    let split_name = source.split().unwrap_or("procedural").to_string();
    let file = args
        .episodes_file
        .clone()
        .unwrap_or_else(|| episodes_file(&args.run.join(eval_folder(&args, &split_name)), shard));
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
    if let Some(dir) = job.episodes_file.parent() {
        let charts = write_plots(dir, &outcome.report, &outcome.records)?;
        let names: Vec<String> = charts.iter().map(|p| p.display().to_string()).collect();
        eprintln!("charts: {}", names.join(", "));
    }
    if let Some(dir) = &args.video {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let chosen = outcome.chosen(&args.episodes).context("--episodes")?;
        for r in chosen {
            let path = dir.join(format!("{}-{}.gif", r.task_id, r.annotation));
            let frames = write_episode_gif(&source, r, &path, args.frame_ms)?;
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
        eprintln!(
            "leaderboard actions of {} episodes in {}",
            outcome.records.len(),
            path.display()
        );
    }
    Ok(())
}

/// Runs `replay-actseqs`.
pub fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let file: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", args.file.display()))?;
    let source = episodes(args.alfred.as_deref(), &args.split, 0)?;
    let entries = replay_actseqs(&source, &file)
        .with_context(|| format!("replaying {}", args.file.display()))?;
    let successes = entries.iter().filter(|e| e.success()).count();
    let (s, ts): (usize, usize) = entries
        .iter()
        .fold((0, 0), |(a, b), e| (a + e.satisfied, b + e.total));
    println!(
        "{} entries replayed in {}: SR {:.2}% ({successes}), GC {:.2}%, {} refused calls",
        entries.len(),
        source.describe(),
        100.0 * successes as f64 / entries.len().max(1) as f64,
        100.0 * s as f64 / ts.max(1) as f64,
        entries.iter().map(|e| e.failed).sum::<usize>()
    );
    if let Some(path) = &args.json {
        write_json(path, &entries)?;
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
