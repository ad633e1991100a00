//! `train-encoder`, `eval-encoder` and `features`: the compact encoder pre-trained on rendered
//! expert frames, its auxiliary and linear-probe figures on held-out frames, and the feature cache
//! of expert trajectories (hacr-episodes' `vision` module does the work).

use std::path::PathBuf;

use hacr_episodes::vision::{
    build_cache, cache_config, eval_encoder, train_encoder, EncoderEvaluation, EncoderTraining,
};
use hacr_experiments::cache_encoder;
use hacr_types::View;
use hacr_vision::{aux_table, probe_table, CacheDtype, CacheWriter, PretrainConfig, GRID};

use crate::common::{episodes, print_resumed, print_skipped, series, train_split};
use crate::common::{watched, Episodes, Output};

/// Arguments of `train-encoder`.
#[derive(Debug, clap::Args)]
#[command(
    mut_arg("split", train_split),
    mut_arg("procedural_seed", procedural_series)
)]
pub struct TrainArgs {
    #[command(flatten)]
    data: Episodes,
    /// Run folder; the checkpoint goes to RUN/encoder.
    #[arg(long)]
    out: PathBuf,
    /// Trajectories to take frames from, spread evenly over the split (0: all).
    #[arg(long, default_value_t = 1000)]
    trajectories: usize,
    /// Procedural episodes (expert planner, series --procedural-seed) whose frames join the
    /// training set (without ALFRED they are the whole set).
    #[arg(long, default_value_t = 300)]
    procedural: usize,
    /// Take every N-th state of an episode; each taken state contributes one of its five
    /// panoramic views, drawn from --seed.
    #[arg(long, default_value_t = 3)]
    every: usize,
    /// Split whose frames score the auxiliary task after training (held-out episodes).
    #[arg(long, default_value = "valid_seen")]
    held_out_split: String,
    /// Held-out trajectories (spread over the split; without ALFRED, procedural episodes of
    /// series 2).
    #[arg(long, default_value_t = 100)]
    held_out: usize,
    /// Passes over the frames.
    #[arg(long, default_value_t = 6)]
    epochs: usize,
    /// Frames per training step.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Adam's learning rate (the last epoch runs at a tenth).
    #[arg(long, default_value_t = 2e-3)]
    lr: f64,
    /// Weight of the occupied (cell, class) pairs in the loss.
    #[arg(long, default_value_t = 4.0)]
    positive_weight: f64,
    /// Seeds the weights, the frame order and the view draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Continue RUN/encoder after its last finished epoch (the same settings and frames are
    /// required); the weights come out as an uninterrupted run's.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `eval-encoder`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Run folder holding RUN/encoder.
    #[arg(long)]
    run: PathBuf,
    /// Held-out split whose frames are scored.
    #[arg(long, default_value = "valid_seen")]
    split: String,
    /// Held-out trajectories, spread evenly over the split (0: all); without ALFRED, the first
    /// N procedural episodes of series 2 (100 for 0).
    #[arg(long, default_value_t = 0)]
    limit: usize,
    /// Split whose navigation frames fit the linear probe (another than --split: the probe must
    /// not be fitted on the frames it is scored on).
    #[arg(long, default_value = "train")]
    probe_split: String,
    /// Trajectories of --probe-split (spread evenly) whose frames fit the probe.
    #[arg(long, default_value_t = 600)]
    probe_trajectories: usize,
    /// Take every N-th state of an episode.
    #[arg(long, default_value_t = 3)]
    every: usize,
    /// Seeds the view draws, the probe and the untrained control encoder.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `features`.
#[derive(Debug, clap::Args)]
#[command(mut_arg("procedural_seed", series("2")))]
pub struct FeaturesArgs {
    #[command(flatten)]
    data: Episodes,
    /// Cache folder (created; a folder of the same configuration is resumed).
    #[arg(long)]
    out: PathBuf,
    /// Run folder holding the pre-trained compact encoder (RUN/encoder).
    #[arg(
        long,
        required_unless_present = "resnet18",
        conflicts_with = "resnet18"
    )]
    encoder: Option<PathBuf>,
    /// Encode with ResNet-18 instead, from this safetensors file of torchvision's weights
    /// (512x7x7 features: about eight times the compact encoder's cache size).
    #[arg(long)]
    resnet18: Option<PathBuf>,
    /// Trajectories per shard.
    #[arg(long, default_value_t = 32)]
    shard: usize,
    /// Channel-shuffled copies added beside each trajectory's original features (one
    /// permutation per trajectory and copy; 0: the originals alone).
    #[arg(long, default_value_t = 0)]
    copies: usize,
    /// How the features are stored: u8 (one byte a value, each stack over its maximum in 255
    /// steps) or f16 (the first caches' two bytes).
    #[arg(long, default_value = "u8")]
    dtype: String,
    /// Seed of the channel shuffles.
    #[arg(long, default_value_t = 1)]
    shuffle_seed: u64,
    /// Encode only the first N trajectories of the split (not spread, unlike other commands'
    /// --limit: shards hold consecutive trajectories, so a later run without --limit continues
    /// the same cache); without ALFRED, N procedural episodes (50 by default).
    #[arg(long)]
    limit: Option<usize>,
    #[command(flatten)]
    output: Output,
}

/// `--procedural-seed` of `train-encoder`: its frames join ALFRED's too.
fn procedural_series(arg: clap::Arg) -> clap::Arg {
    arg.default_value("1")
        .help("Series of the procedural episodes")
}

/// Runs `train-encoder`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let threads = args.output.threads()?;
    let source = args.data.source()?;
    let train = PretrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        positive_weight: args.positive_weight,
    };
    let options = EncoderTraining {
        trajectories: args.trajectories,
        procedural: args.procedural,
        procedural_seed: args.data.procedural_seed,
        every: args.every,
        held_out_split: args.held_out_split.clone(),
        held_out: args.held_out,
        train,
        resume: args.resume,
        threads,
    };
    let t = watched(|bars| train_encoder(&source, &args.out, &options, bars))?;
    print_skipped(&t.skipped);
    let (held, frames) = (&t.held_out_source, t.held_out.frames);
    eprintln!(
        "{}; held out: {} {held}, {frames} frames; {:.1} s",
        t.sources.join("; "),
        t.held_out_episodes,
        t.render_s
    );
    print_resumed(t.resumed, args.epochs);
    let mut losses = hacr_types::Table::new(&["epoch", "training loss"]);
    t.epochs
        .iter()
        .for_each(|e| losses.row([e.epoch.to_string(), format!("{:.5}", e.loss)]));
    print!(
        "{losses}{}",
        aux_table(&format!("held-out ({held})"), &t.held_out)
    );
    let rate = (t.frames * args.epochs) as f64 / t.train_s;
    println!(
        "pre-trained on {} frames in {:.1} s ({rate:.1} frames/s); wrote {}",
        t.frames,
        t.train_s,
        t.dir.display()
    );
    crate::plot::report(&t.dir);
    args.output.write(&t)
}

/// Runs `eval-encoder`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = episodes(args.alfred.as_deref(), &args.probe_split, 1)?;
    let evaluation = EncoderEvaluation {
        split: args.split.clone(),
        limit: args.limit,
        probe_split: args.probe_split.clone(),
        probe_trajectories: args.probe_trajectories,
        every: args.every,
        seed: args.seed,
    };
    let r = watched(|bars| eval_encoder(&source, &args.run, &evaluation, bars))?;
    print_skipped(&r.skipped);
    let aux = aux_table(&format!("held-out ({})", r.held_out_source), &r.aux);
    print!("{aux}{}", probe_table(&r.probe));
    println!(
        "probe: a logistic regression per class on the flattened {}x{GRID}x{GRID} ego-view features of {} navigation frames of {}; scored on the OEM target's class (the next interaction's target) at {} held-out navigation frames; chance is 50% balanced accuracy and 0.5 AUC; wall {:.1} s",
        r.channels, r.probe_fit_frames, r.probe_source, r.probe[0].test_frames, r.wall_s
    );
    args.output.write(&r)
}

/// Runs `features`.
pub fn features(args: FeaturesArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let (encoder, identity) = cache_encoder(args.encoder.as_deref(), args.resnet18.as_deref())?;
    let source = args.data.source()?;
    let episodes = source.first(args.limit, 50);
    let channels = encoder.channels();
    let dtype = match args.dtype.as_str() {
        "f16" => CacheDtype::F16,
        "u8" => CacheDtype::U8,
        other => anyhow::bail!("unknown --dtype {other:?}: give u8 or f16"),
    };
    let shuffles = (args.copies, args.shuffle_seed);
    let config = cache_config(
        &args.data.split,
        args.shard,
        identity,
        channels,
        shuffles,
        dtype,
    );
    let mut writer = CacheWriter::open(&args.out, config)?;
    let r = watched(|bars| build_cache(&source, &episodes, &mut writer, &encoder, bars))?;
    if r.resumed_shards > 0 {
        eprintln!(
            "resumed {}: {} shards were already written",
            args.out.display(),
            r.resumed_shards
        );
    }
    print!("{}", r.table());
    let views: Vec<&str> = View::ALL.iter().map(|v| v.name()).collect();
    println!(
        "{} views per state ({}), {channels} x {GRID} x {GRID} {} features each; {} bytes per frame",
        views.len(),
        views.join(", "),
        args.dtype,
        r.bytes / r.frames.max(1) as u64
    );
    args.output.write(&r)
}
