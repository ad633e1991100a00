//! `train-master` and `eval-nav`: the navigation policy trained by behaviour cloning on the
//! experts' navigation and scored by ALFRED's GotoLocation subgoal protocol (hacr-episodes'
//! `nav_jobs` and `nav_eval` modules do the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::nav_eval::{eval_nav, NavEvalConfig};
use hacr_episodes::nav_jobs::{train_master, MasterTraining, RunMaster, NAV_LEFT_OUT_FILE};
use hacr_experiments::score_master_procedural;
use hacr_master_policy::{NavPreset, NavSizes, NavTrainConfig, ObjectSource, Oem, Views};

use crate::common::{
    series, spread, train_split, watched, EncoderChoice, Episodes, Output, Preset,
};

/// `--views`.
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
    /// Feature cache of the split made by the same encoder (`cargo xtask features`); without
    /// one the five views of every state are rendered and encoded first.
    #[arg(long)]
    features: Option<PathBuf>,
    /// Run folder; the master goes to RUN/master. Without ALFRED the master is scored
    /// afterwards on 30 procedural episodes of series --procedural-seed + 1000.
    #[arg(long, default_value = "runs/master")]
    out: PathBuf,
    #[command(flatten)]
    encoder: EncoderChoice,
    /// paper (6-way head, monitors 0.2 / 0.3) or mcr-parity (7-way head with STOP, 0.2 / 0.2).
    #[arg(long, value_enum, default_value = "paper")]
    preset: Preset,
    /// The views the master reads: panoramic (ego, left, right, up, down) or ego-only (Table
    /// 4's ablation).
    #[arg(long, value_enum, default_value = "panoramic")]
    views: ViewsArg,
    /// Layer sizes: small (a quarter of the paper's widths) or paper.
    #[arg(long, default_value = "small")]
    sizes: String,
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
    /// The object class the master reads in training: gt (the ground truth's), oem (the OEM's
    /// prediction from the annotation's text; needs --oem), mixed (either, even odds per
    /// episode and epoch) or none (the background class always: the paper's no-OEM ablation,
    /// scored with `cargo xtask eval --no-oem`).
    #[arg(long, default_value = "gt")]
    object_source: String,
    /// What the master reads of each annotation: subtasks (every instruction from a
    /// GotoLocation to the next, the public code's rule), strict-pair (the GotoLocation's
    /// instruction and the next one, the paper's), navigation-only (the GotoLocation's
    /// instruction alone), goal-only (the goal sentence) or blank (one constant word: no
    /// language). Recorded in the manifest; `eval-nav` and `eval` read it from there.
    #[arg(long, default_value = "subtasks")]
    reading: String,
    /// Copy each finished epoch's checkpoint (without the optimizer state) to
    /// DIR/epoch-<n>/master/, so each epoch can be evaluated as a run folder of its own (the
    /// curves against epoch of `cargo xtask curves`).
    #[arg(long, value_name = "DIR")]
    epoch_snapshots: Option<PathBuf>,
    /// Run folder of the OEM (RUN/oem, `cargo xtask train-oem`) for --object-source oem|mixed.
    #[arg(long)]
    oem: Option<PathBuf>,
    /// Channel-shuffled copies encoded beside the originals when there is no cache.
    #[arg(long, default_value_t = 1)]
    copies: usize,
    /// Trajectories to learn from, spread evenly over the split (default 0: all); without
    /// ALFRED, procedural episodes (default 300).
    #[arg(long)]
    trajectories: Option<usize>,
    /// Leave out the trajectories of these floor plans (scene numbers, comma-separated): a
    /// held-out stand-in for unseen rooms, scored with `eval-nav --split train --scenes`.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Continue RUN/master after its last finished epoch.
    #[arg(long)]
    resume: bool,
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
    /// Turn the loop escape module off.
    #[arg(long)]
    no_lem: bool,
    /// Turn obstruction evasion off.
    #[arg(long)]
    no_evasion: bool,
    /// Obstruction evasion's threshold on the ego features' L2 change between steps.
    #[arg(long, default_value_t = 1.0)]
    evasion_threshold: f64,
    /// Navigation steps per GotoLocation.
    #[arg(long, default_value_t = 100)]
    max_steps: usize,
    /// Trajectories evaluated, spread evenly over the split (or over --scenes' trajectories;
    /// default: all); without ALFRED, the first N procedural episodes (default 30).
    #[arg(long)]
    limit: Option<usize>,
    /// Annotations per GotoLocation (default: all, as ALFRED).
    #[arg(long)]
    annotations: Option<usize>,
    /// Seeds the loop escape draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replay the expert's own actions of each GotoLocation instead of the master's: the
    /// ceiling the replicas allow (RUN/master still gives the encoder).
    #[arg(long)]
    expert: bool,
    /// The subgoal monitor's gate with a perfect detector: a MANIPULATE with no object of the
    /// subtask's class in view costs a step and navigation goes on (default: every MANIPULATE
    /// ends the GotoLocation).
    #[arg(long)]
    gate: bool,
    /// Give the master the OEM's class for each subtask (RUN/oem of this run folder) instead
    /// of the ground truth's.
    #[arg(long)]
    oem: Option<PathBuf>,
    /// Score only the trajectories of these floor plans (scene numbers, comma-separated), e.g.
    /// the ones train-master left out with --exclude-scenes.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
    #[command(flatten)]
    output: Output,
}

/// The training options the arguments ask for.
fn training(args: &TrainArgs, source: &hacr_episodes::Source) -> anyhow::Result<MasterTraining> {
    let object_source = &args.object_source;
    let train = NavTrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        annotations_per_epoch: args.annotations_per_epoch,
        object_source: ObjectSource::parse(object_source).with_context(|| {
            format!("unknown object source {object_source:?}: give gt, oem, mixed or none")
        })?,
    };
    let all = if source.is_alfred() { 0 } else { 300 };
    let episodes = source.spread(args.trajectories.unwrap_or(all))?;
    let views = match args.views {
        ViewsArg::Panoramic => Views::Panoramic,
        ViewsArg::EgoOnly => Views::EgoOnly,
    };
    Ok(MasterTraining {
        preset: NavPreset::parse(args.preset.name()).context("the master's preset")?,
        views,
        reading: crate::common::reading(&args.reading)?,
        sizes: NavSizes::parse(&args.sizes)
            .with_context(|| format!("unknown sizes {:?}: give small or paper", args.sizes))?,
        train,
        episodes: source.excluding_scenes(episodes, &args.exclude_scenes),
        excluded_scenes: args.exclude_scenes.clone(),
        encoder: args.encoder.record()?,
        features: args.features.clone(),
        copies: args.copies,
        oem: args.oem.clone(),
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
    })
}

/// Runs `train-master`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let options = training(&args, &source)?;
    let r = watched(|bars| train_master(&source, &args.out, &options, bars))?;
    crate::common::print_skipped(&r.skipped);
    let left_out = args.out.join(NAV_LEFT_OUT_FILE);
    eprintln!(
        "{} episodes, {} annotations, {} labelled steps from {}; features: {}; {:.1} s labelling; {} left out (listed in {})",
        r.episodes, r.annotations, r.steps, r.source, r.features, r.build_s, r.left_out.len(), left_out.display()
    );
    print!("{}", r.table());
    let (build, train) = (r.build_s, r.train_s);
    let wall = build + train;
    eprintln!(
        "wall time {wall:.1} s (labelling {build:.1} s, training {train:.1} s); wrote {}",
        r.dir.display()
    );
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
    let episodes = match args.scenes.is_empty() {
        true => spread(&source, args.limit, 30)?,
        false => hacr_episodes::spread_over(
            &source.of_scenes(&args.scenes, None),
            args.limit.unwrap_or(0),
        ),
    };
    let master = RunMaster::load(&args.run)?;
    let oem = match &args.oem {
        Some(run) => {
            Some(Oem::load(run).with_context(|| format!("loading the OEM in {}", run.display()))?)
        }
        None => None,
    };
    let mut config = NavEvalConfig {
        max_steps: args.max_steps,
        seed: args.seed,
        annotations: args.annotations.unwrap_or(0),
        obstruction_threshold: (!args.no_evasion).then_some(args.evasion_threshold),
        expert: args.expert,
        gate: args.gate,
        reading: master.reading,
        ..NavEvalConfig::default()
    };
    if args.no_lem {
        config.lem = None;
    }
    let (factory, encoder) = (master.factory(), &master.encoder);
    let report = watched(|bars| {
        eval_nav(
            &source,
            &episodes,
            &*factory,
            encoder,
            oem.as_ref(),
            &config,
            bars,
        )
    })?;
    crate::common::print_skipped(&report.skipped);
    let on_off = |on: bool| if on { "on" } else { "off" };
    let objects = args.oem.as_ref().map_or("the ground truth".into(), |r| {
        format!("the OEM in {}", r.display())
    });
    let evasion = config
        .obstruction_threshold
        .map_or("off".into(), |t| format!("below {t}"));
    println!(
        "master {} ({} views, {}); objects from {objects}; loop escape {}, obstruction evasion {evasion}, gate {}; {} GotoLocations counted apart (the expert's prefix failed)",
        args.run.display(),
        master.model.config().views.name(),
        master.record.describe(),
        on_off(!args.no_lem),
        if args.gate { "on (a perfect detector)" } else { "off" },
        report.apart.len()
    );
    print!("{}", report.table());
    args.output.write(&report.to_json())
}
