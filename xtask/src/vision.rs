//! `train-encoder`, `eval-encoder` and `features`: the compact encoder pre-trained on rendered
//! expert frames, its auxiliary and linear-probe figures on held-out frames, and the feature
//! cache of expert trajectories.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use candle_core::Tensor;
use hacr_sim::{panorama_poses, render, Frame, World, NO_INSTANCE};
use hacr_types::{fnv1a_64, RgbFrame, SeededRng, FRAME_SIZE};
use hacr_vision::{
    encoder_pixels, entry_name, flatten_features, occupancy, stack_views, AuxReport, AuxSample,
    Backbone, CacheConfig, CacheWriter, ChannelShuffle, EncoderConfig, PresenceProbe,
    PretrainConfig, ProbeConfig, VisualEncoder, CELLS, COMPONENT, GRID,
};
use rayon::prelude::*;
use serde_json::json;

use crate::common::{bar, pct, print_table, set_threads, training_bar, write_json};
use crate::episodes::{Source, StateInfo};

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
    /// Split whose navigation frames fit the linear probe.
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

/// The object class (vocabulary index, 0 for none) at every pixel of a rendered frame.
fn pixel_classes(world: &World, frame: &Frame) -> Vec<u32> {
    let classes: BTreeMap<u32, u32> = world
        .handles()
        .map(|h| (h.index() as u32 + 1, world.object(h).class.index() as u32))
        .collect();
    frame
        .instance
        .iter()
        .map(|&id| {
            if id == NO_INSTANCE {
                0
            } else {
                classes.get(&id).copied().unwrap_or(0)
            }
        })
        .collect()
}

/// View `view` (hacr-types' panorama order) of the agent's pose, rendered.
fn view_frame(world: &World, view: usize) -> Frame {
    render(
        world,
        panorama_poses(world.agent.pose)[view],
        FRAME_SIZE,
        &world.palette(),
    )
}

fn rgb(frame: &Frame) -> RgbFrame {
    RgbFrame {
        size: frame.size,
        pixels: frame.rgb.clone(),
    }
}

/// A pre-training frame of a rendered view.
fn aux_sample(world: &World, frame: &Frame) -> AuxSample {
    AuxSample {
        pixels: encoder_pixels(&rgb(frame), ChannelShuffle::IDENTITY)
            .expect("rendered frames are 300x300"),
        occupied: occupancy(&pixel_classes(world, frame), FRAME_SIZE),
    }
}

/// The view drawn for state `step` of episode `k`.
fn drawn_view(seed: u64, k: usize, step: usize) -> usize {
    SeededRng::derive(seed, (k as u64) << 20 | step as u64).below(5)
}

/// One pre-training frame from every `every`-th state of each episode of `episodes`.
fn aux_frames(
    source: &Source,
    episodes: &[usize],
    every: usize,
    seed: u64,
    what: &str,
) -> Vec<AuxSample> {
    let progress = bar(episodes.len() as u64, what);
    let out: Vec<AuxSample> = episodes
        .par_iter()
        .flat_map_iter(|&k| {
            let mut out = Vec::new();
            source.visit_states(k, |world, info| {
                if info.step.is_multiple_of(every.max(1)) {
                    let frame = view_frame(world, drawn_view(seed, k, info.step));
                    out.push(aux_sample(world, &frame));
                }
            });
            progress.inc(1);
            out
        })
        .collect();
    progress.finish_and_clear();
    out
}

fn aux_rows(name: &str, r: &AuxReport) -> Vec<String> {
    vec![
        name.to_string(),
        r.frames.to_string(),
        pct(r.accuracy),
        pct(r.all_empty_accuracy),
        pct(r.precision),
        pct(r.recall),
        format!("{:.3}", r.f1),
    ]
}

const AUX_HEADER: [&str; 7] = [
    "frames",
    "count",
    "pairs right",
    "all-empty baseline",
    "precision",
    "recall",
    "F1",
];

/// The held-out frames: another split of ALFRED, or procedural series 2.
fn held_out_source(source: &Source, split: &str) -> Source {
    source.other_split(split, 2)
}

pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = Source::open(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let started = Instant::now();
    let mut samples = Vec::new();
    let mut described = Vec::new();
    if source.is_alfred() {
        let episodes = source.spread(args.trajectories)?;
        samples = aux_frames(
            &source,
            &episodes,
            args.every,
            args.seed,
            "rendering replicas",
        );
        described.push(format!(
            "{} {}: {} frames",
            episodes.len(),
            source.describe(),
            samples.len()
        ));
    }
    if args.procedural > 0 || !source.is_alfred() {
        let procedural = Source::Procedural {
            seed: args.procedural_seed,
        };
        let n = if source.is_alfred() {
            args.procedural
        } else {
            args.trajectories.max(1)
        };
        let episodes: Vec<usize> = (0..n).collect();
        let frames = aux_frames(
            &procedural,
            &episodes,
            args.every,
            args.seed,
            "rendering procedural",
        );
        described.push(format!(
            "{n} {}: {} frames",
            procedural.describe(),
            frames.len()
        ));
        samples.extend(frames);
    }
    let held = held_out_source(&source, &args.held_out_split);
    let held_episodes = held.spread(args.held_out)?;
    let held_out = aux_frames(
        &held,
        &held_episodes,
        args.every,
        args.seed ^ 0x5eed,
        "rendering held-out",
    );
    eprintln!(
        "{}; held out: {} {}, {} frames; {:.1} s",
        described.join("; "),
        held_episodes.len(),
        held.describe(),
        held_out.len(),
        started.elapsed().as_secs_f64()
    );
    anyhow::ensure!(!samples.is_empty(), "no training frames");

    let config = PretrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        positive_weight: args.positive_weight,
    };
    let training_data = BTreeMap::from([
        ("sources".to_string(), json!(described)),
        ("frames".to_string(), json!(samples.len())),
        ("every".to_string(), json!(args.every)),
        ("train".to_string(), json!(config)),
        ("threads".to_string(), json!(threads)),
    ]);
    let dir = args.out.join(COMPONENT);
    let mut encoder = VisualEncoder::untrained(EncoderConfig::default(), args.seed)?;
    let steps = samples.len().div_ceil(args.batch.max(1)) * args.epochs;
    let (progress, advance) = training_bar(steps, "pre-training encoder");
    let started = Instant::now();
    let (epochs, resumed) =
        encoder.pretrain_into(&dir, &samples, config, args.resume, &training_data, advance)?;
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    if resumed > 0 {
        eprintln!("resumed after epoch {} of {}", resumed - 1, args.epochs);
    }
    print_table(
        &["epoch", "training loss"],
        &epochs
            .iter()
            .map(|e| vec![e.epoch.to_string(), format!("{:.5}", e.loss)])
            .collect::<Vec<_>>(),
    );
    let report = encoder.evaluate(&held_out)?;
    print_table(
        &AUX_HEADER,
        &[aux_rows(
            &format!("held-out ({})", held.describe()),
            &report,
        )],
    );
    let metrics = BTreeMap::from([
        (
            "loss".to_string(),
            epochs.last().map_or(f64::NAN, |e| e.loss),
        ),
        ("held_out_accuracy".to_string(), report.accuracy),
        ("held_out_f1".to_string(), report.f1),
        ("train_wall_s".to_string(), wall),
    ]);
    encoder.save(&dir, training_data, metrics)?;
    println!(
        "pre-trained on {} frames in {wall:.1} s ({:.1} frames/s); wrote {}",
        samples.len(),
        (samples.len() * args.epochs) as f64 / wall,
        dir.display()
    );
    crate::plot::report(&dir);
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({
                "frames": samples.len(),
                "sources": described,
                "epochs": epochs,
                "held_out": {"source": held.describe(), "aux": report},
                "train_wall_s": wall,
            }),
        )?;
    }
    Ok(())
}

/// A probe frame: the ego view's features, the classes present in it, and the class of the
/// next interaction's target (the OEM's answer) for navigation states.
struct ProbeFrame {
    pixels: Vec<u8>,
    present: Vec<u16>,
    target: Option<u16>,
}

fn probe_frames(source: &Source, episodes: &[usize], every: usize, what: &str) -> Vec<ProbeFrame> {
    let progress = bar(episodes.len() as u64, what);
    let out: Vec<ProbeFrame> = episodes
        .par_iter()
        .flat_map_iter(|&k| {
            let mut out = Vec::new();
            source.visit_states(k, |world, info: StateInfo| {
                if !info.navigating || !info.step.is_multiple_of(every.max(1)) {
                    return;
                }
                let frame = view_frame(world, 0);
                let occupied = occupancy(&pixel_classes(world, &frame), FRAME_SIZE);
                let present: BTreeSet<u16> = occupied.iter().map(|&i| i / CELLS as u16).collect();
                out.push(ProbeFrame {
                    pixels: encoder_pixels(&rgb(&frame), ChannelShuffle::IDENTITY)
                        .expect("rendered frames are 300x300"),
                    present: present.into_iter().collect(),
                    target: info.next_target.map(|c| c.index() as u16),
                });
            });
            progress.inc(1);
            out
        })
        .collect();
    progress.finish_and_clear();
    out
}

fn features_of(encoder: &VisualEncoder, frames: &[ProbeFrame]) -> anyhow::Result<Tensor> {
    let parts = frames
        .chunks(64)
        .map(|chunk| {
            let pixels: Vec<&[u8]> = chunk.iter().map(|f| f.pixels.as_slice()).collect();
            Ok(flatten_features(&encoder.encode_pixels(&pixels)?)?)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Tensor::cat(&parts, 0)?)
}

/// Area under the ROC curve of scores against 0/1 truths (ties count half).
fn auc(scored: &[(f32, bool)]) -> f64 {
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut rank_sum, mut positives) = (0.0, 0usize);
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        let mean_rank = (i + j + 1) as f64 / 2.0;
        for s in &sorted[i..j] {
            if s.1 {
                rank_sum += mean_rank;
                positives += 1;
            }
        }
        i = j;
    }
    let negatives = sorted.len() - positives;
    if positives == 0 || negatives == 0 {
        return 0.5;
    }
    (rank_sum - (positives * (positives + 1)) as f64 / 2.0) / (positives * negatives) as f64
}

/// The probe's figures for "is the OEM's target class in view?" on held-out frames.
#[derive(Debug, serde::Serialize)]
struct ProbeReport {
    encoder: String,
    test_frames: usize,
    positive_share: f64,
    accuracy: f64,
    balanced_accuracy: f64,
    auc: f64,
}

fn probe_report(
    name: &str,
    encoder: &VisualEncoder,
    fit: &[ProbeFrame],
    test: &[ProbeFrame],
    seed: u64,
) -> anyhow::Result<ProbeReport> {
    let x = features_of(encoder, fit)?;
    let present: Vec<Vec<u16>> = fit.iter().map(|f| f.present.clone()).collect();
    let probe = PresenceProbe::fit(
        &x,
        &present,
        ProbeConfig {
            seed,
            ..ProbeConfig::default()
        },
    )?;
    let p: Vec<Vec<f32>> = probe
        .probabilities(&features_of(encoder, test)?)?
        .to_vec2()?;
    let pairs: Vec<(f32, bool)> = test
        .iter()
        .zip(&p)
        .map(|(f, row)| {
            let c = f.target.expect("test frames have a target");
            (row[usize::from(c)], f.present.binary_search(&c).is_ok())
        })
        .collect();
    let (mut tp, mut tn, mut pos) = (0usize, 0usize, 0usize);
    for &(score, truth) in &pairs {
        pos += usize::from(truth);
        match (score > 0.5, truth) {
            (true, true) => tp += 1,
            (false, false) => tn += 1,
            _ => {}
        }
    }
    let n = pairs.len().max(1);
    let neg = pairs.len() - pos;
    Ok(ProbeReport {
        encoder: name.to_string(),
        test_frames: pairs.len(),
        positive_share: pos as f64 / n as f64,
        accuracy: (tp + tn) as f64 / n as f64,
        balanced_accuracy: 0.5 * (tp as f64 / pos.max(1) as f64 + tn as f64 / neg.max(1) as f64),
        auc: auc(&pairs),
    })
}

pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let dir = args.run.join(COMPONENT);
    let encoder =
        VisualEncoder::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
    let started = Instant::now();
    let source = Source::open(args.alfred.as_deref(), &args.probe_split, 1)?;
    let held = held_out_source(&source, &args.split);
    let held_episodes = match (args.limit, held.len()?) {
        (0, None) => (0..100).collect(),
        (n, _) => held.spread(n)?,
    };
    let aux = aux_frames(
        &held,
        &held_episodes,
        args.every,
        args.seed ^ 0x5eed,
        "rendering held-out",
    );
    let report = encoder.evaluate(&aux)?;
    print_table(
        &AUX_HEADER,
        &[aux_rows(
            &format!("held-out ({})", held.describe()),
            &report,
        )],
    );

    let fit = probe_frames(
        &source,
        &source.spread(args.probe_trajectories)?,
        args.every,
        "probe frames (fit)",
    );
    // Scored frames are those with an interaction ahead (the OEM has a target to look for).
    let test: Vec<ProbeFrame> =
        probe_frames(&held, &held_episodes, args.every, "probe frames (test)")
            .into_iter()
            .filter(|f| f.target.is_some())
            .collect();
    let control = VisualEncoder::untrained(encoder.config(), args.seed)?;
    let reports = [
        probe_report("pre-trained", &encoder, &fit, &test, args.seed)?,
        probe_report("untrained (control)", &control, &fit, &test, args.seed)?,
    ];
    print_table(
        &[
            "probe on features of",
            "test frames",
            "target in view",
            "accuracy",
            "balanced accuracy",
            "AUC",
        ],
        &reports
            .iter()
            .map(|r| {
                vec![
                    r.encoder.clone(),
                    r.test_frames.to_string(),
                    pct(r.positive_share),
                    pct(r.accuracy),
                    pct(r.balanced_accuracy),
                    format!("{:.3}", r.auc),
                ]
            })
            .collect::<Vec<_>>(),
    );
    let wall = started.elapsed().as_secs_f64();
    println!(
        "probe: a logistic regression per class on the flattened {}x{GRID}x{GRID} ego-view features of {} navigation frames of {}; scored on the OEM target's class (the next interaction's target) at {} held-out navigation frames; chance is 50% balanced accuracy and 0.5 AUC; wall {wall:.1} s",
        encoder.config().channels,
        fit.len(),
        source.describe(),
        reports[0].test_frames,
    );
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({
                "split": args.split,
                "aux": report,
                "probe": reports,
                "probe_fit_frames": fit.len(),
                "wall_s": wall,
            }),
        )?;
    }
    Ok(())
}

/// The identity of an encoder's weights: the file and the hash of its bytes.
fn weights_identity(weights: &Path) -> anyhow::Result<String> {
    let bytes = std::fs::read(weights).with_context(|| format!("reading {}", weights.display()))?;
    Ok(format!("{} {:016x}", weights.display(), fnv1a_64(&bytes)))
}

/// The stacks (states, 5, C, 7, 7) of one episode: the original and each shuffled copy.
fn episode_stacks(
    source: &Source,
    k: usize,
    encoder: &Backbone,
    shuffles: &[ChannelShuffle],
) -> anyhow::Result<Vec<Tensor>> {
    let mut views: Vec<RgbFrame> = Vec::new();
    source.visit_states(k, |world, _| {
        let frames = [0, 1, 2, 3, 4].map(|v| view_frame(world, v));
        for f in stack_views(frames) {
            views.push(rgb(&f));
        }
    });
    anyhow::ensure!(!views.is_empty(), "episode {k} has no states");
    let states = views.len() / 5;
    let channels = encoder.channels();
    shuffles
        .iter()
        .map(|&shuffle| {
            let parts = views
                .chunks(80)
                .map(|chunk| {
                    let refs: Vec<&RgbFrame> = chunk.iter().collect();
                    Ok(encoder.encode(&refs, shuffle)?)
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Ok(Tensor::cat(&parts, 0)?.reshape((states, 5, channels, GRID, GRID))?)
        })
        .collect()
}

pub fn features(args: FeaturesArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let (encoder, identity) = match (&args.encoder, &args.resnet18) {
        (_, Some(file)) => (Backbone::resnet18(file)?, weights_identity(file)?),
        (Some(run), None) => {
            let dir = run.join(COMPONENT);
            let encoder =
                VisualEncoder::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
            let identity = weights_identity(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
            (Backbone::Compact(encoder), identity)
        }
        (None, None) => anyhow::bail!("give --encoder RUN or --resnet18 FILE"),
    };
    let source = Source::open(args.alfred.as_deref(), &args.split, 2)?;
    let count = match (args.limit, source.len()?) {
        (Some(n), Some(all)) => n.min(all),
        (Some(n), None) => n,
        (None, Some(all)) => all,
        (None, None) => 50,
    };
    let shard = args.shard.max(1);
    let config = CacheConfig {
        split: args.split.clone(),
        shard_trajectories: shard,
        encoder: identity,
        channels: encoder.channels(),
        grid: GRID,
        shuffled_copies: args.copies,
        shuffle_seed: args.shuffle_seed,
    };
    let mut writer = CacheWriter::open(&args.out, config)?;
    let shards = count.div_ceil(shard);
    let resumed = (0..shards).filter(|&s| writer.shard_done(s)).count();
    if resumed > 0 {
        eprintln!(
            "resuming {}: {resumed} of {shards} shards already written",
            args.out.display()
        );
    }
    let started = Instant::now();
    let progress = bar(count as u64, "encoding trajectories");
    progress.inc((resumed * shard).min(count) as u64);
    let mut encoded_states = 0usize;
    for s in 0..shards {
        if writer.shard_done(s) {
            continue;
        }
        let episodes: Vec<usize> = (s * shard..((s + 1) * shard).min(count)).collect();
        let entries = episodes
            .par_iter()
            .map(|&k| {
                let key = source.key(k);
                let shuffles: Vec<ChannelShuffle> = (0..=args.copies)
                    .map(|copy| ChannelShuffle::for_trajectory(args.shuffle_seed, &key, copy))
                    .collect();
                let stacks = episode_stacks(&source, k, &encoder, &shuffles)
                    .with_context(|| format!("encoding {key}"))?;
                progress.inc(1);
                Ok(stacks
                    .into_iter()
                    .enumerate()
                    .map(|(copy, t)| (entry_name(&key, copy), t))
                    .collect::<Vec<_>>())
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let entries: Vec<(String, Tensor)> = entries.into_iter().flatten().collect();
        encoded_states +=
            entries.iter().map(|(_, t)| t.dims()[0]).sum::<usize>() / (args.copies + 1);
        writer.write_shard(s, entries)?;
    }
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let states = writer.states();
    let frames = states * 5 * (args.copies + 1);
    let bytes = writer.bytes();
    let encoded_frames = encoded_states * 5 * (args.copies + 1);
    print_table(
        &[
            "split",
            "trajectories",
            "states",
            "frames",
            "size",
            "wall (this run)",
            "frames/s",
        ],
        &[vec![
            args.split.clone(),
            count.to_string(),
            states.to_string(),
            frames.to_string(),
            format!("{:.3} GB", bytes as f64 / 1e9),
            format!("{wall:.1} s"),
            format!("{:.1}", encoded_frames as f64 / wall.max(1e-9)),
        ]],
    );
    println!(
        "{} views per state ({}), {} x {GRID} x {GRID} f16 features each; {} bytes per frame",
        5,
        hacr_vision::VIEW_ORDER.join(", "),
        encoder.channels(),
        bytes / frames.max(1) as u64
    );
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({
                "split": args.split,
                "trajectories": count,
                "states": states,
                "frames": frames,
                "bytes": bytes,
                "wall_s": wall,
                "frames_encoded_this_run": encoded_frames,
                "resumed_shards": resumed,
            }),
        )?;
    }
    Ok(())
}
