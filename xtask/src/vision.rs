//! `train-encoder`, `eval-encoder` and `features`: the compact encoder pre-trained on rendered
//! expert frames, its auxiliary and linear-probe figures on held-out frames, and the feature cache
//! of expert trajectories (hacr-episodes' `vision` module does the work).

use std::path::{Path, PathBuf};

use anyhow::Context;
use hacr_episodes::vision::{
    build_cache, cache_config, eval_encoder, train_encoder, EncoderEvaluation, EncoderTraining,
};
use hacr_types::{fnv1a_64, View};
use hacr_vision::{
    aux_table, probe_table, Backbone, CacheDtype, CacheWriter, PretrainConfig, VisualEncoder,
    COMPONENT, GRID,
};

use crate::common::{episodes, print_skipped, print_table, set_threads, write_json, Bars};

/// Arguments of `train-encoder`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes
    /// only.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose replayed experts give the training frames.
    #[arg(long, default_value = "train")]
    split: String,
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
    /// Series of the procedural episodes.
    #[arg(long, default_value_t = 1)]
    procedural_seed: u64,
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
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the figures as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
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
    /// Held-out trajectories (0: all; without ALFRED, procedural episodes of series 2).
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
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the figures as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `features`.
#[derive(Debug, clap::Args)]
pub struct FeaturesArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose expert trajectories are encoded.
    #[arg(long, default_value = "valid_seen")]
    split: String,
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
    /// Channel-shuffled copies stored beside each trajectory's original features (one
    /// permutation per trajectory and copy).
    #[arg(long, default_value_t = 0)]
    copies: usize,
    /// How the features are stored: u8 (one byte a value, each stack over its maximum in 255
    /// steps) or f16 (the first caches' two bytes).
    #[arg(long, default_value = "u8")]
    dtype: String,
    /// Seed of the channel shuffles.
    #[arg(long, default_value_t = 1)]
    shuffle_seed: u64,
    /// Encode only the first N trajectories (without ALFRED: N procedural episodes, 50 by
    /// default).
    #[arg(long)]
    limit: Option<usize>,
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the figures as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Runs `train-encoder`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let options = EncoderTraining {
        trajectories: args.trajectories,
        procedural: args.procedural,
        procedural_seed: args.procedural_seed,
        every: args.every,
        held_out_split: args.held_out_split.clone(),
        held_out: args.held_out,
        train: PretrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
            positive_weight: args.positive_weight,
        },
        resume: args.resume,
        threads,
    };
    let bars = Bars::default();
    let t = train_encoder(&source, &args.out, &options, &bars)?;
    bars.finish();
    print_skipped(&t.skipped);
    eprintln!(
        "{}; held out: {} {}, {} frames; {:.1} s",
        t.sources.join("; "),
        t.held_out_episodes,
        t.held_out_source,
        t.held_out.frames,
        t.render_s
    );
    if t.resumed > 0 {
        eprintln!("resumed after epoch {} of {}", t.resumed - 1, args.epochs);
    }
    let rows: Vec<Vec<String>> = t
        .epochs
        .iter()
        .map(|e| vec![e.epoch.to_string(), format!("{:.5}", e.loss)])
        .collect();
    print_table(&["epoch", "training loss"], &rows);
    print!(
        "{}",
        aux_table(&format!("held-out ({})", t.held_out_source), &t.held_out)
    );
    println!(
        "pre-trained on {} frames in {:.1} s ({:.1} frames/s); wrote {}",
        t.frames,
        t.train_s,
        (t.frames * args.epochs) as f64 / t.train_s,
        t.dir.display()
    );
    crate::plot::report(&t.dir);
    if let Some(path) = &args.json {
        write_json(path, &t)?;
    }
    Ok(())
}

/// Runs `eval-encoder`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let source = episodes(args.alfred.as_deref(), &args.probe_split, 1)?;
    let evaluation = EncoderEvaluation {
        split: args.split.clone(),
        limit: args.limit,
        probe_split: args.probe_split.clone(),
        probe_trajectories: args.probe_trajectories,
        every: args.every,
        seed: args.seed,
    };
    let bars = Bars::default();
    let r = eval_encoder(&source, &args.run, &evaluation, &bars)?;
    bars.finish();
    print_skipped(&r.skipped);
    print!(
        "{}",
        aux_table(&format!("held-out ({})", r.held_out_source), &r.aux)
    );
    print!("{}", probe_table(&r.probe));
    println!(
        "probe: a logistic regression per class on the flattened {}x{GRID}x{GRID} ego-view features of {} navigation frames of {}; scored on the OEM target's class (the next interaction's target) at {} held-out navigation frames; chance is 50% balanced accuracy and 0.5 AUC; wall {:.1} s",
        r.channels,
        r.probe_fit_frames,
        r.probe_source,
        r.probe[0].test_frames,
        r.wall_s
    );
    if let Some(path) = &args.json {
        write_json(path, &r)?;
    }
    Ok(())
}

/// The identity of an encoder's weights: the file and the hash of its bytes.
fn weights_identity(weights: &Path) -> anyhow::Result<String> {
    let bytes = std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
    Ok(format!("{} {:016x}", weights.display(), fnv1a_64(&bytes)))
}

/// The encoder `features` asks for, and the identity of its weights.
fn backbone(args: &FeaturesArgs) -> anyhow::Result<(Backbone, String)> {
    Ok(match (&args.encoder, &args.resnet18) {
        (_, Some(file)) => (Backbone::resnet18(file)?, weights_identity(file)?),
        (Some(run), None) => {
            let dir = run.join(COMPONENT);
            let encoder =
                VisualEncoder::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
            let identity = weights_identity(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
            (Backbone::Compact(encoder), identity)
        }
        (None, None) => anyhow::bail!("give --encoder RUN or --resnet18 FILE"),
    })
}

/// Runs `features`.
pub fn features(args: FeaturesArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let (encoder, identity) = backbone(&args)?;
    let source = episodes(args.alfred.as_deref(), &args.split, 2)?;
    let episodes = source.first(args.limit, 50);
    let channels = encoder.channels();
    let config = cache_config(
        &args.split,
        args.shard,
        identity,
        channels,
        (args.copies, args.shuffle_seed),
        match args.dtype.as_str() {
            "f16" => CacheDtype::F16,
            "u8" => CacheDtype::U8,
            other => anyhow::bail!("unknown --dtype {other:?}: give u8 or f16"),
        },
    );
    let mut writer = CacheWriter::open(&args.out, config)?;
    let bars = Bars::default();
    let r = build_cache(&source, &episodes, &mut writer, &encoder, &bars)?;
    bars.finish();
    if r.resumed_shards > 0 {
        let out = args.out.display();
        eprintln!(
            "resumed {out}: {} shards were already written",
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
    if let Some(path) = &args.json {
        write_json(path, &r)?;
    }
    Ok(())
}
