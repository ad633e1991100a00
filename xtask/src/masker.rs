//! `train-masker`, `train-regions` and `eval-masker`: the learned masker on expert episodes
//! (hacr-episodes' `masker` module does the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::masker::{
    eval_masker, train_regions as fit_regions, train_segmenter, MaskerEvaluation, MaskerUnderTest,
    MissSink, RegionTraining, SegmenterTraining,
};
use hacr_mask_rcnn_adapter::evaluation::Picture;
use hacr_mask_rcnn_adapter::regions::{RegionTrainConfig, AIM_POWER};
use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
use hacr_mask_rcnn_adapter::{MaskerTrainConfig, DEFAULT_THRESHOLD};

use crate::common::{series, set_threads, train_split, write_png};
use crate::common::{watched, Episodes, Output};

/// Arguments of `train-masker`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("split", train_split), mut_arg("procedural_seed", series("1")))]
pub struct TrainArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder; the checkpoint goes to RUN/masker.
    #[arg(long)]
    out: PathBuf,
    /// Trajectories spread evenly over the split (0: all; procedural: episodes); the default is
    /// docs/results/masker.md's headline run (19,277 frames, 5.2 GB, 85 minutes on 2 cores; with
    /// its region classifier the masker takes 105-125 minutes).
    #[arg(long, default_value_t = 3000)]
    trajectories: usize,
    /// Passes over the frames.
    #[arg(long, default_value_t = 5)]
    epochs: usize,
    /// Frames per training step.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Adam's learning rate (the last epoch runs at a tenth).
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    /// Seeds the weights and the frame order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cap of the class weights (inverse square root of each class's share; 0: all alike).
    #[arg(long, default_value_t = 10.0)]
    class_weight_cap: f32,
    /// Channels of the layer over the full 300x300 frame before the stem (0: average it down to
    /// 150x150, as the first checkpoints did). This and the next four: ignored with --init.
    #[arg(long, default_value_t = SegmenterConfig::default().full_stem)]
    full_stem: usize,
    /// Channels of the stem (the first 75x75 layer).
    #[arg(long, default_value_t = SegmenterConfig::default().stem)]
    stem: usize,
    /// Channels of the 38x38 context layers.
    #[arg(long, default_value_t = SegmenterConfig::default().context)]
    context: usize,
    /// Channels of the 75x75 decoder in front of the class output.
    #[arg(long, default_value_t = SegmenterConfig::default().decoder)]
    decoder: usize,
    /// Also learn which cells border another instance of their class and cut proposals there
    /// (adjacent doors, drawers and slices then come apart).
    #[arg(long)]
    boundaries: bool,
    /// Start from the weights of an earlier RUN/masker (recorded; `train-regions` then leaves
    /// out both runs' frames).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Continue RUN/masker after its last finished epoch, to an uninterrupted run's weights.
    #[arg(long)]
    resume: bool,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Arguments of `eval-masker`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("procedural_seed", eval_series))]
pub struct EvalArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder holding RUN/masker (not needed with --oracle).
    #[arg(long, required_unless_present = "oracle")]
    run: Option<PathBuf>,
    /// Score the simulator's oracle masker (every visible instance, largest first): the
    /// ceiling the instance choice rule itself sets.
    #[arg(long, conflicts_with = "no_regions")]
    oracle: bool,
    /// Score N trajectories spread evenly over the split (with --held-out, over the held-out
    /// ones); without ALFRED, the first N procedural episodes (300 by default).
    #[arg(long)]
    limit: Option<usize>,
    /// Score proposals by their mean class probability, not RUN/masker-regions (an ablation).
    #[arg(long)]
    no_regions: bool,
    /// Score only trajectories none of RUN's levels (nor its --init run) trained on: a
    /// held-out set of the training split for choosing settings.
    #[arg(long, requires = "run")]
    held_out: bool,
    /// The masker keeps its best candidate and those scoring at least this (0: all; the default
    /// is detectron2's Mask R-CNN test-time threshold); never leaves a query without one.
    #[arg(long, default_value_t = DEFAULT_THRESHOLD)]
    threshold: f32,
    /// The choice rule keeps only candidates scoring at least this (0: all, the paper's code).
    #[arg(long, default_value_t = 0.0)]
    min_score: f32,
    /// Write each miss as a PNG here: the target green, the chosen mask red (both: yellow),
    /// beside them the proposals in false colour; named by trajectory, interaction and class.
    #[arg(long)]
    miss_images: Option<PathBuf>,
    /// Give the masker the simulator's true instances as proposals instead of its regions:
    /// separates outlining errors from naming and choosing ones.
    #[arg(long, requires = "run", conflicts_with = "oracle")]
    true_proposals: bool,
    /// With --true-proposals, only those of the target's class: the masker's choice alone.
    #[arg(long, requires = "true_proposals")]
    true_class: bool,
    /// The power of the region classifier's aims (1: as trained, 0: ignored; chosen held-out).
    #[arg(long, default_value_t = AIM_POWER)]
    aim_power: f32,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `train-regions`.
#[derive(Debug, clap::Args)]
#[command(
    mut_arg("split", region_split),
    mut_arg("procedural_seed", region_series)
)]
pub struct RegionArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder holding RUN/masker; the classifier goes to RUN/masker-regions.
    #[arg(long)]
    run: PathBuf,
    /// Trajectories spread evenly over those the segmenter did not see (procedural: episodes);
    /// the default is docs/results/masker.md's headline run (2.3 million proposals).
    #[arg(long, default_value_t = 3000)]
    trajectories: usize,
    /// Passes over the proposals.
    #[arg(long, default_value_t = 20)]
    epochs: usize,
    /// Proposals per training step.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Adam's learning rate (the last epoch runs at a tenth).
    #[arg(long, default_value_t = 1e-2)]
    lr: f64,
    /// Seeds the weights and the proposal order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Continue RUN/masker-regions after its last finished epoch, to an uninterrupted run's.
    #[arg(long)]
    resume: bool,
    /// Weight of the choice loss fitting the aim: a softmax over the proposals competing for
    /// the target's class should pick the target's (0: no aim, the class loss alone).
    #[arg(long, default_value_t = 1.0)]
    query_weight: f64,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// `--procedural-seed` of `eval-masker`.
fn eval_series(arg: clap::Arg) -> clap::Arg {
    let help = "Series of procedural episodes used without ALFRED (another than training's)";
    arg.default_value("2").help(help)
}

/// `--split` of `train-regions`.
fn region_split(arg: clap::Arg) -> clap::Arg {
    let help = "Split whose replayed experts give the frames (the segmenter's own trajectories \
                of it are left out)";
    train_split(arg).help(help)
}

/// `--procedural-seed` of `train-regions`.
fn region_series(arg: clap::Arg) -> clap::Arg {
    let help = "Series of procedural episodes used without ALFRED (another than the \
                segmenter's 1 and evaluation's 2)";
    arg.default_value("3").help(help)
}

/// Runs `train-masker`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = args.data.source()?;
    let options = SegmenterTraining {
        trajectories: args.trajectories,
        layers: SegmenterConfig {
            stem: args.stem,
            context: args.context,
            decoder: args.decoder,
            full_stem: args.full_stem,
            boundaries: args.boundaries,
        },
        init: args.init.clone(),
        train: MaskerTrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
            class_weight_cap: args.class_weight_cap,
        },
        navigation_every: 0,
        resume: args.resume,
        threads,
    };
    let t = watched(|bars| train_segmenter(&source, &args.out, &options, bars))?;
    print!("{}", t.summary(&source.describe()));
    crate::plot::report(&t.dir);
    Ok(())
}

/// Runs `train-regions`.
pub fn train_regions(args: RegionArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = args.data.source()?;
    let train = RegionTrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        query_weight: args.query_weight,
    };
    let options = RegionTraining {
        trajectories: args.trajectories,
        train,
        navigation_every: 0,
        resume: args.resume,
        threads,
    };
    let t = watched(|bars| {
        fit_regions(&source, &args.run, &options, bars)
            .with_context(|| format!("fitting the region classifier of {}", args.run.display()))
    })?;
    print!("{}", t.summary(&source.describe()));
    crate::plot::report(&t.dir);
    Ok(())
}

/// Runs `eval-masker`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let masker = match &args.run {
        Some(run) if !args.oracle => MaskerUnderTest::Learned {
            run: run.clone(),
            regions: !args.no_regions,
            threshold: args.threshold,
            aim_power: args.aim_power,
            true_proposals: args.true_proposals.then_some(args.true_class),
        },
        _ => MaskerUnderTest::Oracle,
    };
    let evaluation = MaskerEvaluation {
        masker,
        limit: args.limit,
        held_out: args.held_out,
        min_score: args.min_score,
    };
    let dir = args.miss_images.as_deref();
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let write_miss = |name: &str, picture: &Picture| {
        let dir = dir.expect("called only with --miss-images");
        write_png(&dir.join(name), picture).map_err(|e| format!("{e:#}"))
    };
    let sink: Option<MissSink> = dir.map(|_| &write_miss as _);
    let report = watched(|bars| eval_masker(&source, &evaluation, sink, bars))?;
    args.output.show(report.summary(), &report.to_json())
}
