//! `train-master` and `eval-nav`: the navigation policy trained by behaviour cloning on the
//! experts' navigation and scored by ALFRED's GotoLocation subgoal protocol (hacr-episodes'
//! `nav_jobs` and `nav_eval` modules do the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::Reading;
use hacr_episodes::dagger::DaggerConfig;
use hacr_episodes::nav_eval::NavEvalConfig;
use hacr_episodes::nav_jobs::{train_master, MasterTraining};
use hacr_experiments::{score_master, score_master_procedural, MasterScoring};
use hacr_master_policy::{NavPreset, NavSizes, NavTrainConfig, ObjectSource, Views};

use crate::common::Preset;
use crate::common::{series, train_split, watched, EncoderChoice, Episodes, NavRules, Output};

/// `--views`, in the order of the master's `Views`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ViewsArg {
    /// Ego, left, right, up and down.
    Panoramic,
    /// The ego view alone (`ego_only` too).
    #[value(alias = "ego_only")]
    EgoOnly,
}

/// Arguments of `train-master`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("split", train_split), mut_arg("procedural_seed", series("1")))]
pub struct TrainArgs {
    #[command(flatten)]
    data: Episodes,
    /// Feature cache of the split by the same encoder (`features`; else encoded first).
    #[arg(long)]
    features: Option<PathBuf>,
    /// Run folder; the master goes to RUN/master (procedural: then scored on 30 episodes of
    /// series --procedural-seed + 1000).
    #[arg(long, default_value = "runs/master")]
    out: PathBuf,
    #[command(flatten)]
    encoder: EncoderChoice,
    /// paper (6-way head, monitors 0.2 / 0.3) or mcr-parity (7-way head with STOP, 0.2 / 0.2).
    #[arg(long, value_enum, default_value = "paper")]
    preset: Preset,
    /// The views the master reads (ego-only: Table 4's ablation).
    #[arg(long, value_enum, default_value = "panoramic")]
    views: ViewsArg,
    /// Layer sizes: small (a quarter of the paper's widths) or paper.
    #[arg(long, default_value = "small")]
    sizes: NavSizes,
    /// Passes over the episodes (the last at a tenth of the rate).
    #[arg(long, default_value_t = NavTrainConfig::default().epochs)]
    epochs: usize,
    /// Episodes per step.
    #[arg(long, default_value_t = NavTrainConfig::default().batch)]
    batch: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = NavTrainConfig::default().lr)]
    lr: f64,
    /// Annotations of each episode per epoch (0: all; 1 draws one afresh every epoch).
    #[arg(long, default_value_t = NavTrainConfig::default().annotations_per_epoch)]
    annotations_per_epoch: usize,
    /// Seeds the weights, the order, the annotations and copies drawn and the dropout masks.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The object class read in training: gt, oem (the OEM's, needs --oem), mixed (either, even
    /// odds) or none (the no-OEM ablation, scored with `eval --no-oem`).
    #[arg(long, default_value = "gt")]
    object_source: ObjectSource,
    /// What it reads: subtasks (from a GotoLocation to the next, the code's rule), strict-pair
    /// (the paper's pair), navigation-only, goal-only or blank; recorded for the evaluations.
    #[arg(long, default_value = "subtasks")]
    reading: Reading,
    /// Copy each finished epoch's checkpoint to DIR/epoch-<n>/master/, a run folder each.
    #[arg(long, value_name = "DIR")]
    epoch_snapshots: Option<PathBuf>,
    /// Run folder of the OEM (`train-oem`) for --object-source oem or mixed.
    #[arg(long)]
    oem: Option<PathBuf>,
    /// Channel-shuffled copies encoded beside the originals when there is no cache.
    #[arg(long, default_value_t = 1)]
    copies: usize,
    /// Trajectories spread evenly over the split (default: all; procedural: the first 300).
    #[arg(long)]
    trajectories: Option<usize>,
    /// Leave out these floor plans (scene numbers): an unseen stand-in for `eval-nav --scenes`.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Continue RUN/master after its last finished epoch.
    #[arg(long)]
    resume: bool,
    /// DAgger rounds after the teacher-forced epochs, into RUN/dagger (resumed; see
    /// docs/results/navigation.md).
    #[arg(long, default_value_t = 0, value_name = "ROUNDS")]
    dagger: usize,
    /// A DAgger setting, FIELD=VALUE (repeatable): trajectories, beta, decay, max_steps, cap,
    /// epochs, lr, slice, seed.
    #[arg(long, value_name = "FIELD=VALUE")]
    dagger_set: Vec<String>,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `eval-nav`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder holding RUN/master.
    #[arg(long, default_value = "runs/master")]
    run: PathBuf,
    #[command(flatten)]
    nav: NavRules,
    /// Navigation steps per GotoLocation.
    #[arg(long, default_value_t = 100)]
    max_steps: usize,
    /// Trajectories spread evenly over the split or --scenes (default: all); procedural: the
    /// first N (30).
    #[arg(long)]
    limit: Option<usize>,
    /// The first N trajectories of the split instead (what --limit meant before it spread).
    #[arg(long, conflicts_with_all = ["limit", "scenes"])]
    first: Option<usize>,
    /// Annotations per GotoLocation (default: all, as ALFRED).
    #[arg(long)]
    annotations: Option<usize>,
    /// Seeds the loop escape draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replay the expert's own actions instead (the replicas' ceiling; RUN gives the encoder).
    #[arg(long)]
    expert: bool,
    /// The monitor's gate with a perfect detector: a MANIPULATE with no object of the class in
    /// view costs a step and navigation goes on (default: every MANIPULATE ends it).
    #[arg(long)]
    gate: bool,
    /// Give the master the class of this run's OEM instead of the ground truth's.
    #[arg(long)]
    oem: Option<PathBuf>,
    /// Score only these floor plans (scene numbers), e.g. train-master's --exclude-scenes.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
    #[command(flatten)]
    output: Output,
}

/// The training options the arguments ask for.
fn training(args: &TrainArgs, source: &hacr_episodes::Source) -> anyhow::Result<MasterTraining> {
    let train = NavTrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        annotations_per_epoch: args.annotations_per_epoch,
        object_source: args.object_source,
    };
    let episodes = source.spread_or(args.trajectories, 300)?;
    Ok(MasterTraining {
        preset: NavPreset::parse(args.preset.name()).context("the master's preset")?,
        views: [Views::Panoramic, Views::EgoOnly][args.views as usize],
        reading: args.reading,
        sizes: args.sizes,
        train,
        episodes: source.excluding_scenes(episodes, &args.exclude_scenes),
        excluded_scenes: args.exclude_scenes.clone(),
        encoder: args.encoder.record()?,
        features: args.features.clone(),
        copies: args.copies,
        oem: args.oem.clone(),
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
        dagger: Some(DaggerConfig::asked(
            args.dagger,
            args.seed,
            &args.dagger_set,
        )?),
    })
}

/// Runs `train-master`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let options = training(&args, &source)?;
    let r = watched(|bars| train_master(&source, &args.out, &options, bars))?;
    print!("{}", r.summary(&args.out));
    crate::plot::report(&r.dir);
    args.output.write(&r)?;
    if !source.is_alfred() {
        let series = args.data.procedural_seed + 1000;
        println!("\nGotoLocation evaluation on 30 procedural episodes of series {series}:");
        let report = watched(|bars| score_master_procedural(&args.out, series, 30, bars))?;
        print!("{}", report.table());
    }
    Ok(())
}

/// Runs `eval-nav`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let defaults = NavEvalConfig::default();
    let config = NavEvalConfig {
        max_steps: args.max_steps,
        seed: args.seed,
        annotations: args.annotations.unwrap_or(0),
        lem: defaults.lem.filter(|_| !args.nav.no_lem),
        obstruction_threshold: args.nav.evasion(),
        expert: args.expert,
        gate: args.gate,
        ..defaults
    };
    let scoring = MasterScoring {
        run: &args.run,
        oem: args.oem.as_deref(),
        limit: args.limit,
        first: args.first,
        scenes: args.scenes.clone(),
        config,
    };
    let scores = watched(|bars| score_master(&source, &scoring, bars))?;
    args.output.show(scores.summary(), &scores.to_json())
}
