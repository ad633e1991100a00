//! `train-subgoal` and `eval-subgoal`: the seven interaction policies trained on the experts'
//! runs and scored by ALFRED's subgoal protocol (hacr-episodes' `policy_jobs` and
//! hacr-experiments' `score_subgoals` do the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::policies::SubgoalReport;
use hacr_episodes::policy_jobs::{train_subgoals, SubgoalTraining, LEFT_OUT_FILE};
use hacr_episodes::Source;
use hacr_experiments::{
    covered, policy_kinds, score_subgoals, subgoal_kinds, ScoredPolicies, SubgoalScoring,
};
use hacr_interaction_policies::{PolicyKind, PolicyTrainConfig, Sizes};

use crate::common::{
    reading, series, spread, train_split, watched, EncoderChoice, Episodes, Output,
};

/// Arguments of `train-subgoal`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("split", train_split), mut_arg("procedural_seed", series("1")))]
pub struct TrainArgs {
    /// The policy to train: pickup, put, cool, heat, clean, slice, toggle, all seven, or flat
    /// (the flat baseline of the paper's Table 2b: one network over every action of the whole
    /// episode, from the goal and all instructions concatenated; RUN/subgoal-flat, scored by
    /// `cargo xtask eval --flat RUN`). Without ALFRED the policies are scored afterwards on 60
    /// procedural episodes of series --procedural-seed + 1000.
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
    /// Channel-shuffled copies of each frame added beside the original (with the trajectory's
    /// channel orders shuffled; each epoch draws one of the original and its copies per
    /// trajectory).
    #[arg(long, default_value_t = 1)]
    copies: usize,
    /// What the policies read for their instruction: their own instruction (subtasks, the
    /// default; strict-pair and navigation-only read it too), goal-only (the goal sentence) or
    /// blank (one constant word: no language). Recorded in the manifests; `eval-subgoal` and
    /// `eval` read it from there.
    #[arg(long, default_value = "subtasks")]
    reading: String,
    /// Copy each finished epoch's checkpoint (without the optimizer state) to
    /// DIR/epoch-<n>/subgoal-<type>/, so each epoch can be evaluated as a run folder of its
    /// own (the curves against epoch of `cargo xtask curves`).
    #[arg(long, value_name = "DIR")]
    epoch_snapshots: Option<PathBuf>,
    /// Trajectories to take runs from, spread evenly over the split (default 0: all); without
    /// ALFRED, procedural episodes (default 600).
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
    /// Trajectories evaluated, spread evenly over the split (default: all); without ALFRED,
    /// the first N procedural episodes (default 60).
    #[arg(long)]
    limit: Option<usize>,
    /// Annotations per subgoal (default: all, as ALFRED).
    #[arg(long)]
    annotations: Option<usize>,
    #[command(flatten)]
    output: Output,
}

/// Runs `train-subgoal`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let kinds = policy_kinds(&args.kind, args.shared)?;
    let source = args.data.source()?;
    let all = if source.is_alfred() { 0 } else { 600 };
    let sizes = &args.sizes;
    let options = SubgoalTraining {
        kinds,
        preset: hacr_interaction_policies::Preset::parse(args.preset.name()).context("preset")?,
        sizes: Sizes::parse(sizes)
            .with_context(|| format!("unknown sizes {sizes:?}: give small or paper"))?,
        train: PolicyTrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
        },
        episodes: source.spread(args.trajectories.unwrap_or(all))?,
        // The library counts the original among the copies.
        copies: args.copies + 1,
        encoder: args.encoder.record()?,
        reading: reading(&args.reading)?,
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
    };
    let r = watched(|bars| train_subgoals(&source, &args.out, &options, bars))?;
    crate::common::print_skipped(&r.skipped);
    let left_out = args.out.join(LEFT_OUT_FILE);
    eprintln!(
        "{} runs, {} frames from {} in {:.1} s ({:.0} frames/s), features of {}; {} runs or samples left out (listed in {})",
        r.runs, r.frames, r.source, r.build_s, r.frames as f64 / r.build_s.max(1e-9), r.encoder, r.left_out.len(), left_out.display()
    );
    print!("{}", r.table());
    let total: f64 = r.build_s + r.trained.iter().map(|t| t.train_s).sum::<f64>();
    eprintln!(
        "wall time {total:.1} s (samples {:.1} s); wrote {}",
        r.build_s,
        args.out.display()
    );
    r.trained.iter().for_each(|t| crate::plot::report(&t.dir));
    args.output.write(&r)?;
    if source.is_alfred() || options.kinds == [PolicyKind::Flat] {
        return Ok(());
    }
    let series = args.data.procedural_seed + 1000;
    println!("\nsubgoal evaluation on 60 procedural episodes of series {series} (target masks):");
    let scoring = SubgoalScoring {
        policies: ScoredPolicies::Run {
            run: &args.out,
            shared: args.shared,
        },
        kinds: covered(&options.kinds),
        masker: "target",
        episodes: (0..60).collect(),
        annotations: None,
    };
    let report = watched(|bars| score_subgoals(&Source::procedural(series), &scoring, bars))?;
    print_evaluation(&report);
    Ok(())
}

fn print_evaluation(report: &SubgoalReport) {
    crate::common::print_skipped(&report.skipped);
    println!("masks: {}", report.masker);
    print!(
        "{}\nSR per task type:\n{}",
        report.table(),
        report.task_table()
    );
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
        episodes: spread(&source, args.limit, 60)?,
        annotations: args.annotations,
    };
    let report = watched(|bars| score_subgoals(&source, &scoring, bars))?;
    print_evaluation(&report);
    args.output.write(&report.to_json())
}
