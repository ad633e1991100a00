//! `train-masker`, `train-regions` and `eval-masker`: the learned masker on expert episodes
//! (hacr-episodes' `masker` module does the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::masker::{
    eval_masker, train_regions as fit_regions, train_segmenter, MaskerEvaluation, MaskerUnderTest,
    MissSink, RegionTraining, SegmenterTraining,
};
use hacr_mask_rcnn_adapter::evaluation::{Picture, COLUMNS_EXPLAINED};
use hacr_mask_rcnn_adapter::regions::{RegionEpoch, RegionTrainConfig, AIM_POWER};
use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
use hacr_mask_rcnn_adapter::{MaskerEpoch, MaskerTrainConfig, DEFAULT_THRESHOLD};

use crate::common::{print_resumed, print_skipped, series, set_threads, train_split, write_png};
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
    /// Trajectories to take frames from, spread evenly over the split (0: all); without ALFRED,
    /// procedural episodes. The default is the headline run of docs/results/masker.md (19,277
    /// frames of ALFRED's train split, 5.2 GB in memory, about 85 minutes on 2 cores at 5 epochs).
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
    /// Cap of the class weights (inverse square root of each class's share of the cells); 0
    /// weights every cell alike.
    #[arg(long, default_value_t = 10.0)]
    class_weight_cap: f32,
    /// Channels of the layer over the full 300x300 frame in front of the stem (0: average the
    /// frame down to 150x150 instead, as the first checkpoints did). Ignored with --init, which
    /// keeps its checkpoint's layers.
    #[arg(long, default_value_t = SegmenterConfig::default().full_stem)]
    full_stem: usize,
    /// Channels of the stem (the first 75x75 layer). Ignored with --init.
    #[arg(long, default_value_t = SegmenterConfig::default().stem)]
    stem: usize,
    /// Channels of the 38x38 context layers. Ignored with --init.
    #[arg(long, default_value_t = SegmenterConfig::default().context)]
    context: usize,
    /// Channels of the 75x75 decoder in front of the class output. Ignored with --init.
    #[arg(long, default_value_t = SegmenterConfig::default().decoder)]
    decoder: usize,
    /// Also learn which cells border another instance of their class, and cut the proposals
    /// there (adjacent cabinet doors, stacked drawers, slices then come apart). Ignored with
    /// --init.
    #[arg(long)]
    boundaries: bool,
    /// Start from the weights of this masker checkpoint folder (an earlier run's RUN/masker)
    /// instead of seeded ones, to train on longer or on more frames; the new manifest records
    /// the folder and what it was trained on, and `train-regions` leaves out both runs' frames.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Continue RUN/masker after its last finished epoch (the same settings and frames are
    /// required); the weights come out as an uninterrupted run's.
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
    /// Score the simulator's oracle masker instead of a trained one: every visible instance of
    /// the class, largest first, so its hit rate is the ceiling the instance choice rule itself
    /// sets when several instances of the target's class are in view.
    #[arg(long, conflicts_with = "no_regions")]
    oracle: bool,
    /// Score only the first N trajectories of the split (with --held-out: N of them spread
    /// evenly); without ALFRED, N procedural episodes (300 by default).
    #[arg(long)]
    limit: Option<usize>,
    /// Score proposals by their mean class probability even when RUN/masker-regions holds a
    /// region classifier (an ablation).
    #[arg(long)]
    no_regions: bool,
    /// Score only trajectories that neither RUN's segmenter (nor the run it was initialised from)
    /// nor its region classifier trained on, read from their manifests: a held-out set of the
    /// training split for choosing settings without touching valid_seen. With --limit N, N of
    /// them spread evenly.
    #[arg(long, requires = "run")]
    held_out: bool,
    /// The masker keeps, besides its best-scored candidate, only those scoring at least this
    /// much, as a detector drops weak detections (region classifier scores; 0 keeps every
    /// proposal labelled with the class; the default is detectron2's Mask R-CNN test-time
    /// threshold). Unlike --min-score, it never leaves a query without a candidate.
    #[arg(long, default_value_t = DEFAULT_THRESHOLD)]
    threshold: f32,
    /// The choice rule keeps only candidates scoring at least this much (0, the paper's code,
    /// keeps all; a choice with no candidate left is a miss).
    #[arg(long, default_value_t = 0.0)]
    min_score: f32,
    /// Also write each miss as a PNG into this folder: the frame, the target's pixels tinted and
    /// edged green, the chosen mask's red (both: yellow), and beside it the segmenter's proposals in
    /// false colour (for the oracle, its instances of the class), named by trajectory,
    /// interaction, target class and what the choice resolved to.
    #[arg(long)]
    miss_images: Option<PathBuf>,
    /// Give the masker the simulator's true instances as its proposals (each output cell goes to
    /// the instance at its centre, as the segmenter's labels do) in place of the segmenter's
    /// regions, and score them as usual: the hit rate the scoring and the choice rule reach when
    /// the outlines are right, which separates outlining errors from naming and choosing ones.
    #[arg(long, requires = "run", conflicts_with = "oracle")]
    true_proposals: bool,
    /// With --true-proposals, give only the true instances of the target's class: the outlines
    /// and the naming are right, and the hit rate is that of the masker's choice among the
    /// instances alone (the oracle's rule ranks the same instances by size).
    #[arg(long, requires = "true_proposals")]
    true_class: bool,
    /// The power the masker raises the region classifier's aims to (1 takes them as trained, 0
    /// ignores them; the default was chosen on held-out train trajectories).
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
    /// Trajectories to take frames from, spread evenly over those the segmenter did not see;
    /// without ALFRED, procedural episodes. The default is the headline run of
    /// docs/results/masker.md (about 2.3 million proposals of ALFRED's train split, 20 to 35
    /// minutes on 2 cores).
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
    /// Continue RUN/masker-regions after its last finished epoch (the same settings and
    /// proposals are required); the weights come out as an uninterrupted run's.
    #[arg(long)]
    resume: bool,
    /// Weight of the choice loss that fits the aim: at each interaction frame, a softmax over
    /// the proposals competing for the target's class, of their log scores (class probability
    /// times aim), should pick the proposal that selects the target (0: no aim, the
    /// per-proposal class loss alone).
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
    let (stem, context, decoder) = (args.stem, args.context, args.decoder);
    anyhow::ensure!(
        stem > 0 && context > 0 && decoder > 0,
        "--stem, --context and --decoder need at least one channel each (got {stem}, {context}, {decoder})"
    );
    let options = SegmenterTraining {
        trajectories: args.trajectories,
        layers: SegmenterConfig {
            stem,
            context,
            decoder,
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
        resume: args.resume,
        threads,
    };
    let t = watched(|bars| train_segmenter(&source, &args.out, &options, bars))?;
    print_skipped(&t.skipped);
    eprintln!(
        "{} frames from {} {} in {:.1} s",
        t.frames,
        t.episodes,
        source.describe(),
        t.render_s
    );
    print_resumed(t.resumed, args.epochs);
    print!("{}", MaskerEpoch::table(&t.epochs));
    eprintln!("trained in {:.1} s; wrote {}", t.train_s, t.dir.display());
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
        resume: args.resume,
        threads,
    };
    let t = watched(|bars| {
        fit_regions(&source, &args.run, &options, bars)
            .with_context(|| format!("fitting the region classifier of {}", args.run.display()))
    })?;
    print_skipped(&t.skipped);
    eprintln!(
        "{} proposals ({} of no object) and {} interactions whose target some proposal selects ({:.1} competing proposals each), from {} {} ({} of the segmenter's left out) in {:.1} s",
        t.proposals, t.background, t.queries, t.competing, t.episodes, source.describe(), t.left_out, t.propose_s
    );
    print_resumed(t.resumed, args.epochs);
    print!("{}", RegionEpoch::table(&t.epochs));
    eprintln!("trained in {:.1} s; wrote {}", t.train_s, t.dir.display());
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
    if let Some(dir) = &args.miss_images {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let write_miss = |name: &str, picture: &Picture| {
        let dir = args
            .miss_images
            .as_ref()
            .expect("called only with --miss-images");
        write_png(&dir.join(name), &png(picture)).map_err(|e| format!("{e:#}"))
    };
    let sink: Option<MissSink> = args.miss_images.as_ref().map(|_| &write_miss as _);
    let report = watched(|bars| eval_masker(&source, &evaluation, sink, bars))?;
    print_skipped(&report.skipped);
    let [groups, sizes] = report.tallies.tables();
    println!(
        "{groups}\n{sizes}{}\n{COLUMNS_EXPLAINED}",
        report.settings()
    );
    let (misses, missed, kinds) = report.tallies.miss_table(MISSES_SHOWN);
    if missed > 0 {
        println!(
            "\n{misses}the {} most frequent of {kinds} kinds of miss, {missed} misses in all (\"no object\": the chosen mask selects nothing; \"no candidate\": the masker offered none)",
            misses.rows.len()
        );
    }
    args.output.write(&report.to_json())
}

/// A picture as a PNG image.
fn png(picture: &Picture) -> image::RgbImage {
    let (width, height) = (picture.width as u32, picture.height as u32);
    image::RgbImage::from_fn(width, height, |x, y| {
        image::Rgb(picture.pixels[(y * width + x) as usize])
    })
}

/// The kinds of miss `eval-masker` prints (the JSON has them all).
const MISSES_SHOWN: usize = 12;
