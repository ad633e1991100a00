//! `train-subgoal` and `eval-subgoal`: the seven interaction policies trained on the experts'
//! runs and scored by ALFRED's subgoal protocol (hacr-episodes' `policies` and `policy_jobs`
//! modules do the work).

use std::path::{Path, PathBuf};

use anyhow::Context;
use hacr_alfred::Reading;
use hacr_episodes::policies::{
    eval_subgoals, expert_policy, Masking, SubgoalEvalOptions, SubgoalReport,
};
use hacr_episodes::policy_jobs::{
    train_subgoals, EncoderRecord, RunPolicies, SubgoalTrainReport, SubgoalTraining, LEFT_OUT_FILE,
};
use hacr_episodes::Source;
use hacr_interaction_policies::{PolicyKind, PolicyTrainConfig, Preset, Sizes};
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_types::SubgoalKind;

use crate::common::{episodes, print_skipped, set_threads, write_json, Bars};

/// Procedural episodes `train-subgoal` takes runs from without ALFRED.
const PROCEDURAL_EPISODES: usize = 600;

/// Arguments of `train-subgoal`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// The policy to train: pickup, put, cool, heat, clean, slice, toggle, all seven, or flat
    /// (the flat baseline of the paper's Table 2b: one network over every action of the whole
    /// episode, from the goal and all instructions concatenated; RUN/subgoal-flat, scored by
    /// `cargo xtask eval --flat RUN`).
    kind: String,
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes
    /// (said on stderr), evaluated afterwards on procedural episodes of another series.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose replayed experts give the runs.
    #[arg(long, default_value = "train")]
    split: String,
    /// Run folder; each policy goes to RUN/subgoal-<type>.
    #[arg(long, default_value = "runs/subgoal")]
    out: PathBuf,
    /// Run folder of a pre-trained compact encoder (RUN/encoder, `cargo xtask train-encoder`);
    /// without it (and without --resnet18) the features are those of an untrained compact
    /// encoder seeded by --encoder-seed, and the manifests say so.
    #[arg(long)]
    encoder: Option<PathBuf>,
    /// ResNet-18 weights (torchvision names, safetensors) for 512x7x7 features instead.
    #[arg(long)]
    resnet18: Option<PathBuf>,
    /// Seed of the untrained encoder used without --encoder.
    #[arg(long, default_value_t = 1)]
    encoder_seed: u64,
    /// paper (action and perception modules factorised) or mcr_parity (one stream).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Layer sizes: small (the default, a quarter of the paper's widths) or paper.
    #[arg(long, default_value = "small")]
    sizes: String,
    /// Train one policy for all seven types (RUN/subgoal-shared; the paper's Table 2c).
    #[arg(long)]
    shared: bool,
    /// Passes over the samples (the last at a tenth of the rate).
    #[arg(long, default_value_t = PolicyTrainConfig::default().epochs)]
    epochs: usize,
    /// Sequences per step.
    #[arg(long, default_value_t = PolicyTrainConfig::default().batch)]
    batch: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = PolicyTrainConfig::default().lr)]
    lr: f64,
    /// Seeds the weights, the sample order, the channel shuffles and the dropout masks.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Copies of each frame: the original and copies-1 with the trajectory's channel orders
    /// shuffled; each epoch draws one per trajectory.
    #[arg(long, default_value_t = 2)]
    copies: usize,
    /// What the policies read for their instruction: their own instruction (subtasks, the
    /// default; strict-pair and navigation-only read it too), goal-only (the goal sentence) or
    /// blank (one constant word: no language). Recorded in the manifests; `eval-subgoal` and
    /// `eval` read it from there.
    #[arg(long, default_value = "subtasks")]
    reading: String,
    /// Copy each finished epoch's checkpoint (without the optimizer state) to
    /// DIR/epoch-<n>/subgoal-<type>/, so each epoch can be evaluated as a run folder of its own (the
    /// curves against epoch of `cargo xtask curves`).
    #[arg(long, value_name = "DIR")]
    epoch_snapshots: Option<PathBuf>,
    /// Trajectories to take runs from, spread evenly over the split (default 0: all); without
    /// ALFRED, procedural episodes (default 600).
    #[arg(long)]
    trajectories: Option<usize>,
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1)]
    procedural_seed: u64,
    /// Continue each policy's folder after its last finished epoch.
    #[arg(long)]
    resume: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report (epochs, samples, everything left out) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `eval-subgoal`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The subgoal type to score (pickup, ..., toggle) or all seven.
    kind: String,
    /// ALFRED root; falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split evaluated.
    #[arg(long, default_value = "valid_seen")]
    split: String,
    /// Run folder holding RUN/subgoal-<type>.
    #[arg(long, default_value = "runs/subgoal")]
    run: PathBuf,
    /// target (the subgoal's own instance of the predicted class: isolates the policy),
    /// oracle (the simulator's instances, ALFRED's choice rule) or learned:RUN (the masker
    /// trained in RUN/masker, with RUN/masker-regions when there is one) or external:CMD (a
    /// detector process per worker speaking hacr-mask-rcnn-adapter's JSON-lines protocol).
    #[arg(long, default_value = "target")]
    masker: String,
    /// Score RUN/subgoal-shared, the one policy for all types.
    #[arg(long)]
    shared: bool,
    /// Replay the expert's own run of each subgoal instead of a policy: the ceiling the
    /// replicas and the masker allow (no RUN needed).
    #[arg(long)]
    expert: bool,
    /// Trajectories evaluated, the first ones of the split (default: all); without ALFRED,
    /// procedural episodes (default 60).
    #[arg(long)]
    limit: Option<usize>,
    /// Annotations per subgoal (default: all, as ALFRED).
    #[arg(long)]
    annotations: Option<usize>,
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1001)]
    procedural_seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report (per type, per task type, every outcome) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// The policies a `train-subgoal` or `eval-subgoal` argument names.
fn kinds(kind: &str, shared: bool) -> anyhow::Result<Vec<PolicyKind>> {
    if shared {
        return Ok(vec![PolicyKind::Shared]);
    }
    if kind == "all" {
        return Ok(PolicyKind::seven());
    }
    match PolicyKind::parse(kind) {
        Some(k @ (PolicyKind::One(_) | PolicyKind::Flat)) => Ok(vec![k]),
        _ => anyhow::bail!(
            "unknown subgoal type {kind:?}: give pickup, put, cool, heat, clean, slice, toggle, all or flat"
        ),
    }
}

/// The subgoal types an evaluation scores.
fn subgoal_kinds(kind: &str) -> anyhow::Result<Vec<SubgoalKind>> {
    let kinds: Vec<SubgoalKind> = kinds(kind, false)?
        .into_iter()
        .filter_map(|k| match k {
            PolicyKind::One(k) => Some(k),
            PolicyKind::Shared | PolicyKind::Flat => None,
        })
        .collect();
    if kinds.is_empty() {
        anyhow::bail!(
            "the flat policy acts whole episodes, not subgoals: score it with `cargo xtask eval --flat RUN`"
        );
    }
    Ok(kinds)
}

fn encoder_record(args: &TrainArgs) -> anyhow::Result<EncoderRecord> {
    let record = EncoderRecord::choose(
        args.encoder.as_deref(),
        args.resnet18.as_deref(),
        args.encoder_seed,
    )?;
    if let EncoderRecord::Untrained { seed } = record {
        eprintln!(
            "note: no --encoder: the policies read an untrained compact encoder of seed {seed} (random features)"
        );
    }
    Ok(record)
}

/// Runs `train-subgoal`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let policies = kinds(&args.kind, args.shared)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let trajectories = args.trajectories.unwrap_or(if source.is_alfred() {
        0
    } else {
        PROCEDURAL_EPISODES
    });
    let options = SubgoalTraining {
        kinds: policies,
        preset: Preset::parse(&args.preset).with_context(|| {
            format!("unknown preset {:?}: give paper or mcr_parity", args.preset)
        })?,
        sizes: Sizes::parse(&args.sizes)
            .with_context(|| format!("unknown sizes {:?}: give small or paper", args.sizes))?,
        train: PolicyTrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
        },
        episodes: source.spread(trajectories)?,
        copies: args.copies,
        encoder: encoder_record(&args)?,
        reading: crate::common::reading(&args.reading)?,
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
    };
    let bars = Bars::default();
    let report = train_subgoals(&source, &args.out, &options, &bars)?;
    bars.finish();
    print_skipped(&report.skipped);
    print_training(&report, &args.out);
    for t in &report.trained {
        crate::plot::report(&t.dir);
    }
    if let Some(path) = &args.json {
        write_json(path, &report)?;
    }
    if !source.is_alfred() && options.kinds != [PolicyKind::Flat] {
        score_procedural(&args, &options)?;
    }
    Ok(())
}

/// After training on procedural episodes: the subgoal SR on 60 episodes of another series.
fn score_procedural(args: &TrainArgs, options: &SubgoalTraining) -> anyhow::Result<()> {
    let eval_source = Source::procedural(args.procedural_seed + 1000);
    let scored: Vec<SubgoalKind> = SubgoalKind::INTERACTIONS
        .into_iter()
        .filter(|k| options.kinds.iter().any(|p| p.covers(*k)))
        .collect();
    println!(
        "\nsubgoal evaluation on 60 procedural episodes of series {} (target masks):",
        args.procedural_seed + 1000
    );
    let policies = Policies::Run {
        run: &args.out,
        shared: args.shared,
    };
    let report = evaluate(
        &eval_source,
        policies,
        &scored,
        "target",
        eval_source.spread(60)?,
        None,
    )?;
    print_evaluation(&report);
    Ok(())
}

fn print_training(report: &SubgoalTrainReport, out: &Path) {
    eprintln!(
        "{} runs, {} frames from {} in {:.1} s ({:.0} frames/s), features of {}; {} runs or samples left out (listed in {})",
        report.runs,
        report.frames,
        report.source,
        report.build_s,
        report.frames as f64 / report.build_s.max(1e-9),
        report.encoder,
        report.left_out.len(),
        out.join(LEFT_OUT_FILE).display()
    );
    print!("{}", report.table());
    let total: f64 = report.build_s + report.trained.iter().map(|t| t.train_s).sum::<f64>();
    eprintln!(
        "wall time {total:.1} s (samples {:.1} s); wrote {}",
        report.build_s,
        out.display()
    );
}

/// Loads the masker a `--masker` argument names, with the mode's name.
fn masking(mode: &str) -> anyhow::Result<(Masking<AnyMasker>, String)> {
    if mode == "target" {
        let name = "target (the subgoal's own instance of the predicted class)";
        return Ok((Masking::Target, name.into()));
    }
    match AnyMasker::parse(mode).with_context(|| format!("loading the masker {mode:?}"))? {
        Some((masker, name)) => Ok((Masking::Masker(masker), name)),
        None => anyhow::bail!(
            "unknown --masker {mode:?}: give target, oracle, learned:RUN or external:CMD"
        ),
    }
}

/// Which policies an evaluation runs.
enum Policies<'a> {
    /// The run's trained policies (the shared one with `shared`).
    Run { run: &'a Path, shared: bool },
    /// The expert's own runs.
    Expert,
}

fn evaluate(
    source: &Source,
    policies: Policies<'_>,
    kinds: &[SubgoalKind],
    masker: &str,
    episodes: Vec<usize>,
    annotations: Option<usize>,
) -> anyhow::Result<SubgoalReport> {
    let (masking, name) = masking(masker)?;
    let mut options = SubgoalEvalOptions {
        kinds: kinds.to_vec(),
        max_failures: 10,
        annotations,
        reading: Reading::Subtasks,
    };
    let bars = Bars::default();
    let report = match policies {
        Policies::Run { run, shared } => {
            let loaded = RunPolicies::load(run, kinds, shared, None)?;
            options.reading = loaded.reading;
            let factory = loaded.factory();
            eval_subgoals(
                source, &episodes, &options, &factory, &masking, &name, &bars,
            )?
        }
        Policies::Expert => {
            let name = format!("{name}; the expert's own runs");
            eval_subgoals(
                source,
                &episodes,
                &options,
                &expert_policy,
                &masking,
                &name,
                &bars,
            )?
        }
    };
    bars.finish();
    print_skipped(&report.skipped);
    Ok(report)
}

fn print_evaluation(report: &SubgoalReport) {
    println!("masks: {}", report.masker);
    print!("{}", report.table());
    println!("\nSR per task type:");
    print!("{}", report.task_table());
}

/// Runs `eval-subgoal`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let kinds = subgoal_kinds(&args.kind)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let episodes = source.first(args.limit, 60);
    let policies = if args.expert {
        Policies::Expert
    } else {
        Policies::Run {
            run: &args.run,
            shared: args.shared,
        }
    };
    let report = evaluate(
        &source,
        policies,
        &kinds,
        &args.masker,
        episodes,
        args.annotations,
    )?;
    print_evaluation(&report);
    if let Some(path) = &args.json {
        write_json(path, &report.to_json())?;
    }
    Ok(())
}
