//! `train-subgoal` and `eval-subgoal`: the seven interaction policies trained on the experts'
//! runs and scored by ALFRED's subgoal protocol (hacr-episodes' `policy_jobs` and
//! hacr-experiments' `score_subgoals` do the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::Reading;
use hacr_episodes::perturb::Start;
use hacr_episodes::policy_jobs::{train_subgoals, SubgoalTraining};
use hacr_experiments::{
    policy_kinds, score_subgoals, score_subgoals_procedural, subgoal_kinds, ScoredPolicies,
    SubgoalScoring,
};
use hacr_interaction_policies::{PolicyKind, PolicyTrainConfig, Sizes};

use crate::common::{series, train_split, watched, EncoderChoice, Episodes, Output};

/// Arguments of `train-subgoal`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("split", train_split), mut_arg("procedural_seed", series("1")))]
pub struct TrainArgs {
    /// pickup, put, cool, heat, clean, slice, toggle, all seven, or flat (Table 2b's baseline,
    /// scored by `eval --flat RUN`); procedural: then scored on 60 episodes of series + 1000.
    kind: String,
    #[command(flatten)]
    data: Episodes,
    /// Run folder; each policy goes to RUN/subgoal-<type>.
    #[arg(long, default_value = "runs/subgoal")]
    out: PathBuf,
    #[command(flatten)]
    encoder: EncoderChoice,
    /// paper (action and perception modules factorised) or mcr-parity (one stream).
    #[arg(long, value_enum, default_value = "paper")]
    preset: crate::common::Preset,
    /// Layer sizes: small (a quarter of the paper's widths) or paper.
    #[arg(long, default_value = "small")]
    sizes: Sizes,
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
    /// Channel-shuffled copies added beside each frame (each epoch draws one per trajectory).
    #[arg(long, default_value_t = 1)]
    copies: usize,
    /// What they read: their own instruction (subtasks, strict-pair, navigation-only),
    /// goal-only or blank (no language); recorded for the evaluations.
    #[arg(long, default_value = "subtasks")]
    reading: Reading,
    /// The class heads read the object in hand (held at the start, then their own Pickups).
    #[arg(long)]
    memory: bool,
    /// The class heads read the plan's object: the OEM's class of the subtask.
    #[arg(long)]
    plan_object: bool,
    /// Add a run from a perturbed start beside each expert run; the policies also move and look.
    #[arg(long)]
    perturbed: bool,
    /// Copy each finished epoch's checkpoints to DIR/epoch-<n>/, a run folder each.
    #[arg(long, value_name = "DIR")]
    epoch_snapshots: Option<PathBuf>,
    /// Trajectories spread evenly over the split (default: all; procedural: the first 600).
    #[arg(long)]
    trajectories: Option<usize>,
    /// Continue each policy's folder after its last finished epoch.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `eval-subgoal`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The subgoal type to score (pickup, put, cool, heat, clean, slice, toggle) or all seven.
    kind: String,
    #[command(flatten)]
    data: Episodes,
    /// Run folder holding RUN/subgoal-<type>.
    #[arg(long, default_value = "runs/subgoal")]
    run: PathBuf,
    /// target (the subgoal's own instance: isolates the policy), oracle (the simulator's
    /// instances), learned:RUN or external:CMD (hacr-mask-rcnn-adapter's JSON-lines protocol).
    #[arg(long, default_value = "target")]
    masker: String,
    /// Score RUN/subgoal-shared, the one policy for all types.
    #[arg(long)]
    shared: bool,
    /// Replay the expert's own runs instead (the replicas' and masker's ceiling; no RUN).
    #[arg(long)]
    expert: bool,
    /// Trajectories spread evenly over the split (default: all); procedural: the first N (60).
    #[arg(long)]
    limit: Option<usize>,
    /// Annotations per subgoal (default: all, as ALFRED).
    #[arg(long)]
    annotations: Option<usize>,
    /// Where subgoals start: expert (ALFRED's), perturbed or perturbed:SEED (up to 3 random
    /// moves away; a start the expert cannot finish from is counted apart).
    #[arg(long, default_value = "expert")]
    start: Start,
    #[command(flatten)]
    output: Output,
}

/// Runs `train-subgoal`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let kinds = policy_kinds(&args.kind, args.shared)?;
    let source = args.data.source()?;
    let options = SubgoalTraining {
        kinds,
        preset: hacr_interaction_policies::Preset::parse(args.preset.name()).context("preset")?,
        sizes: args.sizes,
        train: PolicyTrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
        },
        episodes: source.spread_or(args.trajectories, 600)?,
        // The library counts the original among the copies.
        copies: args.copies + 1,
        encoder: args.encoder.record()?,
        reading: args.reading,
        memory: args.memory,
        plan_object: args.plan_object,
        perturbed: args.perturbed,
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
    };
    let r = watched(|bars| train_subgoals(&source, &args.out, &options, bars))?;
    print!("{}", r.summary(&args.out));
    r.trained.iter().for_each(|t| crate::plot::report(&t.dir));
    args.output.write(&r)?;
    if source.is_alfred() || options.kinds == [PolicyKind::Flat] {
        return Ok(());
    }
    let series = args.data.procedural_seed + 1000;
    println!("\nsubgoal evaluation on 60 procedural episodes of series {series} (target masks):");
    let (run, kinds) = ((args.out.as_path(), args.shared), &options.kinds);
    let report = watched(|bars| score_subgoals_procedural(run, kinds, series, 60, bars))?;
    print!("{}", report.summary());
    Ok(())
}

/// Runs `eval-subgoal`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let kinds = subgoal_kinds(&args.kind)?;
    let source = args.data.source()?;
    let policies = match args.expert {
        true => ScoredPolicies::Expert,
        false => ScoredPolicies::Run {
            run: &args.run,
            shared: args.shared,
        },
    };
    let scoring = SubgoalScoring {
        policies,
        kinds,
        masker: &args.masker,
        episodes: source.spread_or(args.limit, 60)?,
        annotations: args.annotations,
        start: args.start,
    };
    let report = watched(|bars| score_subgoals(&source, &scoring, bars))?;
    args.output.show(report.summary(), &report.to_json())
}
