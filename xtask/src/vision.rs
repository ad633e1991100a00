//! `train-encoder`, `eval-encoder` and `features`: the compact encoder pre-trained on rendered
//! expert frames, its auxiliary and linear-probe figures on held-out frames, and the feature cache
//! of expert trajectories (hacr-episodes' `vision` module does the work).

use std::path::PathBuf;

use hacr_episodes::vision::{eval_encoder, train_encoder, EncoderEvaluation, EncoderTraining};
use hacr_experiments::{build_features, FeatureJob};
use hacr_vision::{CacheDtype, PretrainConfig};

use crate::common::{episodes, series, train_split};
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
    /// Procedural episodes of series --procedural-seed whose frames join (procedural: all).
    #[arg(long, default_value_t = 300)]
    procedural: usize,
    /// Take every N-th state of an episode, one of its five views drawn from --seed.
    #[arg(long, default_value_t = 3)]
    every: usize,
    /// Split whose frames score the auxiliary task after training.
    #[arg(long, default_value = "valid_seen")]
    held_out_split: String,
    /// Held-out trajectories spread over it (procedural: episodes of series 2).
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
    /// Continue RUN/encoder after its last finished epoch, to an uninterrupted run's weights.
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
    /// Held-out trajectories spread evenly over it (0: all; procedural: the first N of series
    /// 2, 100 for 0).
    #[arg(long, default_value_t = 0)]
    limit: usize,
    /// Split whose navigation frames fit the linear probe (not --split, which scores it).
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
    /// Encode with ResNet-18 from torchvision's weights in safetensors (512x7x7, 8x the size).
    #[arg(long)]
    resnet18: Option<PathBuf>,
    /// Trajectories per shard.
    #[arg(long, default_value_t = 32)]
    shard: usize,
    /// Channel-shuffled copies beside each trajectory's features (0: the originals alone).
    #[arg(long, default_value_t = 0)]
    copies: usize,
    /// u8 (a byte a value, each stack over its maximum) or f16 (the first caches' two bytes).
    #[arg(long, default_value = "u8")]
    dtype: CacheDtype,
    /// Seed of the channel shuffles.
    #[arg(long, default_value_t = 1)]
    shuffle_seed: u64,
    /// The first N trajectories (not spread: shards hold consecutive ones, so a run without
    /// --limit continues the cache); procedural: N episodes (50).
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
    print!("{}", t.summary());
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
    args.output.show(r.summary(), &r)
}

/// Runs `features`.
pub fn features(args: FeaturesArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let source = args.data.source()?;
    let job = FeatureJob {
        out: &args.out,
        encoder: args.encoder.as_deref(),
        resnet18: args.resnet18.as_deref(),
        split: &args.data.split,
        shard: args.shard,
        copies: (args.copies, args.shuffle_seed),
        dtype: args.dtype,
        limit: args.limit,
    };
    let built = watched(|bars| build_features(&source, &job, bars))?;
    args.output.show(built.summary(), &built.report)
}
