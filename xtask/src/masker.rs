//! `train-masker` and `eval-masker`: the learned segmenter on replayed expert frames.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use hacr_mask_rcnn_adapter::regions::{
    region_features, region_label, RegionHead, RegionQuery, RegionSample, RegionTrainConfig,
    AIM_POWER, COMPETING_PROBABILITY, REGION_COMPONENT,
};
use hacr_mask_rcnn_adapter::segmenter::{
    cell_boundaries, cell_instances, cell_labels, region_mask, SegmenterConfig, OUTPUT_SIZE,
};
use hacr_mask_rcnn_adapter::{
    epoch_metrics, InstanceChoice, LearnedMasker, MaskerTrainConfig, OracleMasker, SegSample,
    COMPONENT, DEFAULT_THRESHOLD,
};
use hacr_sim::{render, render_instances, resolve_mask, Frame, ObjectHandle, World, NO_INSTANCE};
use hacr_types::{Mask, ObjectClass, ObjectMasker, RgbFrame, FRAME_SIZE};
use serde_json::json;

use crate::common::{bar, pct, print_table, set_threads, training_bar, write_json, write_png};
use crate::episodes::{spread_over, Source};

/// Arguments of `train-masker`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose replayed experts give the training frames.
    #[arg(long, default_value = "train")]
    split: String,
    /// Run folder; the checkpoint goes to RUN/masker.
    #[arg(long)]
    out: PathBuf,
    /// Trajectories to take frames from, spread evenly over the split (0: all); without
    /// ALFRED, procedural episodes. The default is the README's headline run (19,277 frames of
    /// ALFRED's train split, 5.2 GB in memory, about 85 minutes on 2 cores at 5 epochs).
    #[arg(long, default_value_t = 3000)]
    trajectories: usize,
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1)]
    procedural_seed: u64,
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
pub struct EvalArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split to score.
    #[arg(long, default_value = "valid_seen")]
    split: String,
    /// Run folder holding RUN/masker (not needed with --oracle).
    #[arg(long, required_unless_present = "oracle")]
    run: Option<PathBuf>,
    /// Score the simulator's oracle masker instead of a trained one: every visible instance of
    /// the class, largest first, so its hit rate is the ceiling the instance choice rule itself
    /// sets when several instances of the target's class are in view.
    #[arg(long, conflicts_with = "no_regions")]
    oracle: bool,
    /// Score only the first N trajectories (without ALFRED: N procedural episodes, 300 by
    /// default).
    #[arg(long)]
    limit: Option<usize>,
    /// Series of procedural episodes used without ALFRED (another than training's).
    #[arg(long, default_value_t = 2)]
    procedural_seed: u64,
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
    /// Threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `train-regions`.
#[derive(Debug, clap::Args)]
pub struct RegionArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose replayed experts give the frames (the segmenter's own trajectories of it are
    /// left out).
    #[arg(long, default_value = "train")]
    split: String,
    /// Run folder holding RUN/masker; the classifier goes to RUN/masker-regions.
    #[arg(long)]
    run: PathBuf,
    /// Trajectories to take frames from, spread evenly over those the segmenter did not see;
    /// without ALFRED, procedural episodes. The default is the README's headline run (about
    /// 2.3 million proposals of ALFRED's train split, 20 to 35 minutes on 2 cores).
    #[arg(long, default_value_t = 3000)]
    trajectories: usize,
    /// Series of procedural episodes used without ALFRED (another than the segmenter's 1 and
    /// evaluation's 2).
    #[arg(long, default_value_t = 3)]
    procedural_seed: u64,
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

/// The RGB frame at the agent's pose, as a policy would get it.
fn rgb(world: &World) -> RgbFrame {
    let f = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
    RgbFrame {
        size: FRAME_SIZE,
        pixels: f.rgb,
    }
}

/// One training frame from a world: the rendered view, its per-cell classes and, when
/// `boundaries`, which cells border another instance of their class.
fn sample(world: &World, boundaries: bool) -> SegSample {
    let instances = render_instances(world, world.agent.pose, FRAME_SIZE);
    let class_of = class_of(world);
    SegSample {
        frame: rgb(world),
        labels: cell_labels(&instances.instance, FRAME_SIZE, &class_of),
        boundaries: if boundaries {
            cell_boundaries(&instances.instance, FRAME_SIZE, &class_of)
        } else {
            Vec::new()
        },
    }
}

/// The per-cell classes of `frame`, the agent's view of `world`.
fn labels(world: &World, frame: &Frame) -> Vec<u32> {
    cell_labels(&frame.instance, FRAME_SIZE, class_of(world))
}

/// The class index of each instance id of `world`'s instance frames (0 for none).
fn class_of(world: &World) -> impl Fn(u32) -> u32 {
    let classes: BTreeMap<u32, u32> = world
        .handles()
        .map(|h| (h.index() as u32 + 1, world.object(h).class.index() as u32))
        .collect();
    move |id| {
        if id == NO_INSTANCE {
            0
        } else {
            classes.get(&id).copied().unwrap_or(0)
        }
    }
}

pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let source = Source::open(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let chosen = source.spread(args.trajectories)?;
    // An --init run keeps its layers, so its configuration says whether frames need
    // boundary targets.
    let (mut masker, initialised_from) = match &args.init {
        Some(init) => {
            let masker = LearnedMasker::load(init)
                .with_context(|| format!("loading --init {}", init.display()))?;
            let earlier = hacr_nn::checkpoint::read_manifest(init, COMPONENT, None)?;
            (masker, Some((init.clone(), earlier.training_data)))
        }
        None => {
            anyhow::ensure!(
                args.stem > 0 && args.context > 0 && args.decoder > 0,
                "--stem, --context and --decoder need at least one channel each (got {}, {}, {})",
                args.stem,
                args.context,
                args.decoder
            );
            let segmenter = SegmenterConfig {
                stem: args.stem,
                context: args.context,
                decoder: args.decoder,
                full_stem: args.full_stem,
                boundaries: args.boundaries,
            };
            (LearnedMasker::untrained(segmenter, args.seed)?, None)
        }
    };
    let boundaries = masker.config().boundaries;
    let started = Instant::now();
    let progress = bar(chosen.len() as u64, "rendering frames");
    let samples: Vec<SegSample> = {
        use rayon::prelude::*;
        chosen
            .par_iter()
            .flat_map_iter(|&k| {
                let mut out = Vec::new();
                source.visit_interactions(k, |world, _, _| out.push(sample(world, boundaries)));
                progress.inc(1);
                out
            })
            .collect()
    };
    progress.finish_and_clear();
    eprintln!(
        "{} frames from {} {} in {:.1} s",
        samples.len(),
        chosen.len(),
        source.describe(),
        started.elapsed().as_secs_f64()
    );
    anyhow::ensure!(!samples.is_empty(), "no interaction frames to train on");
    let config = MaskerTrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        class_weight_cap: args.class_weight_cap,
    };
    let mut training_data = BTreeMap::from([
        ("source".to_string(), json!(source.describe())),
        ("episodes".to_string(), json!(chosen.len())),
        ("frames".to_string(), json!(samples.len())),
        ("train".to_string(), json!(config)),
        ("threads".to_string(), json!(threads)),
    ]);
    if let Some((init, earlier)) = &initialised_from {
        training_data.insert(
            "initialised_from".to_string(),
            json!({"path": init, "training_data": earlier}),
        );
    }
    let dir = args.out.join(COMPONENT);
    let steps = samples.len().div_ceil(args.batch.max(1)) * args.epochs;
    let (progress, advance) = training_bar(steps, "training masker");
    let started = Instant::now();
    let (epochs, resumed) =
        masker.train_into(&dir, &samples, config, args.resume, &training_data, advance)?;
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    if resumed > 0 {
        eprintln!("resumed after epoch {} of {}", resumed - 1, args.epochs);
    }
    let rows: Vec<Vec<String>> = epochs
        .iter()
        .map(|e| {
            vec![
                e.epoch.to_string(),
                format!("{:.4}", e.loss),
                pct(e.cell_accuracy),
                pct(e.object_cell_accuracy),
            ]
        })
        .collect();
    print_table(
        &["epoch", "loss", "cells right", "object cells right"],
        &rows,
    );
    let last = epochs.last().context("no epochs (--epochs 0)")?;
    let mut metrics = epoch_metrics(*last);
    // The wall time of this invocation (a resumed run counts only its own part).
    metrics.insert("train_wall_s".to_string(), wall);
    masker.save(&dir, training_data, metrics)?;
    eprintln!("trained in {wall:.1} s; wrote {}", dir.display());
    crate::plot::report(&dir);
    Ok(())
}

/// The choice an interaction frame (its instance frame `truth`) asks of its proposals
/// `regions` (output cells), whose samples are `samples`, the first being sample `first`: the
/// proposal that selects `target` by ALFRED's IoU rule (the one covering most of it if several
/// do) among the proposals that are of the target's class or that the segmenter gives some
/// probability of it; `None` when no proposal selects the target.
fn query(
    world: &World,
    truth: &Frame,
    target: ObjectHandle,
    regions: &[Vec<usize>],
    samples: &[RegionSample],
    first: usize,
) -> Option<RegionQuery> {
    let want = target.index() as u32 + 1;
    let class = world.object(target).class.index();
    let step = FRAME_SIZE / OUTPUT_SIZE;
    // Target pixels in each output cell.
    let mut covered = vec![0usize; OUTPUT_SIZE * OUTPUT_SIZE];
    for (i, &id) in truth.instance.iter().enumerate() {
        if id == want {
            covered[(i / FRAME_SIZE / step) * OUTPUT_SIZE + i % FRAME_SIZE / step] += 1;
        }
    }
    // Only a proposal that overlaps the target can select it.
    let (best, _) = regions
        .iter()
        .enumerate()
        .map(|(j, r)| (j, r.iter().map(|&i| covered[i]).sum::<usize>()))
        .filter(|&(j, overlap)| {
            overlap > 0
                && resolve_mask(world, &region_mask(&regions[j], FRAME_SIZE), truth) == Some(target)
        })
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?;
    let competing: Vec<usize> = (0..regions.len())
        .filter(|&j| {
            j == best
                || samples[j].label as usize == class
                || samples[j].features[class] >= COMPETING_PROBABILITY
        })
        .collect();
    Some(RegionQuery {
        target: competing.iter().position(|&j| j == best)?,
        proposals: competing.into_iter().map(|j| j + first).collect(),
        class: class as u32,
    })
}

/// The simulator's instances in an instance frame as proposals: the output cells of each
/// instance, a cell going to the instance at the centre of its block (as [`cell_labels`] reads
/// classes), in the order of the instance ids; only the instances `keep` accepts.
fn true_regions(truth: &Frame, keep: impl Fn(u32) -> bool) -> Vec<Vec<usize>> {
    let mut regions: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (i, id) in cell_instances(&truth.instance, FRAME_SIZE)
        .into_iter()
        .enumerate()
    {
        if id != NO_INSTANCE && keep(id) {
            regions.entry(id).or_default().push(i);
        }
    }
    regions.into_values().collect()
}

/// A miss as an image: the frame with the target's pixels tinted and edged green and the chosen
/// mask's red, and beside it the proposals in false colour.
fn miss_image(
    frame: &RgbFrame,
    target: &Mask,
    chosen: Option<&Mask>,
    proposals: &[Mask],
) -> image::RgbImage {
    let size = frame.size;
    let mut image = image::RgbImage::new(2 * size as u32, size as u32);
    let mut owner = vec![usize::MAX; size * size];
    for (j, m) in proposals.iter().enumerate() {
        for (i, &p) in m.pixels().iter().enumerate() {
            if p != 0 {
                owner[i] = j;
            }
        }
    }
    for (i, &own) in owner.iter().enumerate() {
        let (row, col) = (i / size, i % size);
        let [r, g, b] = frame.pixels[i].map(u16::from);
        let (t, c) = (
            target.get(row, col),
            chosen.is_some_and(|m| m.get(row, col)),
        );
        // A mask's edge: a pixel of it beside one that is not.
        let edge = |m: &Mask| {
            m.get(row, col)
                && [(0, 1), (2, 1), (1, 0), (1, 2)].iter().any(|&(dr, dc)| {
                    let (y, x) = ((row + dr).wrapping_sub(1), (col + dc).wrapping_sub(1));
                    y >= size || x >= size || !m.get(y, x)
                })
        };
        // Edges in full colour, insides half the frame's colour and half the tint.
        let tinted = if edge(target) {
            [0, 255, 0]
        } else if chosen.is_some_and(edge) {
            [255, 0, 0]
        } else {
            match (t, c) {
                (false, false) => [r, g, b],
                (true, false) => [r / 2, g / 2 + 127, b / 2],
                (false, true) => [r / 2 + 127, g / 2, b / 2],
                (true, true) => [r / 2 + 127, g / 2 + 127, b / 2],
            }
        };
        image.put_pixel(col as u32, row as u32, image::Rgb(tinted.map(|v| v as u8)));
        // Proposal j takes the colour `render --instances` gives instance j + 1.
        let colour = match own {
            usize::MAX => [0, 0, 0],
            j => crate::sim::false_colour(j as u32 + 1),
        };
        image.put_pixel((size + col) as u32, row as u32, image::Rgb(colour));
    }
    image
}

/// Which group a class's figures are reported in.
fn group(class: ObjectClass) -> &'static str {
    let p = class.props();
    match (p.pickupable, p.receptacle) {
        (true, false) => "small objects",
        (true, true) => "movable receptacles",
        (false, _) => "fixed objects",
    }
}

fn iou(a: &Mask, b: &Mask) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (x, y) in a.pixels().iter().zip(b.pixels()) {
        inter += usize::from(*x != 0 && *y != 0);
        union += usize::from(*x != 0 || *y != 0);
    }
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// One scored interaction.
struct Scored {
    class: ObjectClass,
    /// The rule's choice, with its memory of the subgoal's earlier choices, resolves to the
    /// target.
    hit: bool,
    /// The highest-scored candidate alone resolves to the target.
    hit_alone: bool,
    /// The choice resolves to some object of the target's class.
    class_hit: bool,
    /// IoU of the chosen mask with the target's rendered mask.
    iou: f64,
    /// Some candidate of the class, not only the chosen one, resolves to the target.
    recalled: bool,
    /// Some proposal of the segmenter, whatever its class, resolves to the target.
    proposed: bool,
    /// What a miss resolved to: another instance of the class, an object of another class
    /// (named), or nothing; `None` for a hit.
    missed_for: Option<String>,
    /// How many pixels of the frame show the target.
    area: usize,
}

/// The upper ends of the target-area bands `eval-masker` reports, in pixels of the 300x300
/// frame (each band four times the one before); the last band is open.
const AREA_BANDS: [usize; 4] = [100, 400, 1_600, 6_400];

/// The index of the band of [`AREA_BANDS`] an area of `pixels` falls in.
fn area_band(pixels: usize) -> usize {
    AREA_BANDS
        .iter()
        .take_while(|&&high| pixels >= high)
        .count()
}

/// The lower end of band `band` of [`AREA_BANDS`], in pixels.
fn area_band_low(band: usize) -> usize {
    band.checked_sub(1).map_or(0, |b| AREA_BANDS[b])
}

/// The name of band `band` of [`AREA_BANDS`].
fn area_band_name(band: usize) -> String {
    let low = area_band_low(band);
    match AREA_BANDS.get(band) {
        Some(high) => format!("{low}-{high} px"),
        None => format!("{low}+ px"),
    }
}

/// The most frequent kinds of miss `eval-masker` prints (the JSON has them all).
const MISSES_SHOWN: usize = 12;

/// Counts of (target class, what the choice resolved to), the most frequent first, ties in the
/// order of the names.
fn most_frequent_first<'a>(
    misses: BTreeMap<(&'a str, &'a str), usize>,
) -> Vec<((&'a str, &'a str), usize)> {
    let mut misses: Vec<_> = misses.into_iter().collect();
    misses.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    misses
}

#[derive(Default, Clone)]
struct Tally {
    interactions: usize,
    hits: usize,
    hits_alone: usize,
    class_hits: usize,
    iou_sum: f64,
    /// Interactions where some candidate of the class, not only the chosen one, hit.
    recalled: usize,
    /// Interactions where some proposal, whatever its class, hit.
    proposed: usize,
}

pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let source = Source::open(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let masker = match &args.run {
        Some(run) if !args.oracle => {
            let dir = run.join(COMPONENT);
            let mut masker =
                LearnedMasker::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
            let regions_dir = run.join(REGION_COMPONENT);
            if !args.no_regions
                && regions_dir
                    .join(hacr_nn::checkpoint::MANIFEST_FILE)
                    .is_file()
            {
                let head = RegionHead::load(&regions_dir)
                    .with_context(|| format!("loading {}", regions_dir.display()))?;
                masker.set_regions(Some(head));
            }
            masker.set_threshold(args.threshold);
            masker.set_aim_power(args.aim_power);
            Some(masker)
        }
        _ => None,
    };
    let scoring = match &masker {
        None => "oracle (simulator instances, largest first)",
        Some(m) if m.has_regions() && args.true_class => {
            "region classifier, on the true instances of the target's class as proposals"
        }
        Some(m) if m.has_regions() && args.true_proposals => {
            "region classifier, on the true instances as proposals"
        }
        Some(m) if m.has_regions() => "region classifier",
        Some(_) if args.true_proposals => {
            "mean class probability, on the true instances as proposals"
        }
        Some(_) => "mean class probability",
    };
    let episodes: Vec<usize> = match &args.run {
        Some(run) if args.held_out => {
            let with_regions = masker.as_ref().is_some_and(|m| m.has_regions());
            spread_over(
                &held_out_trajectories(&source, run, with_regions)?,
                args.limit.unwrap_or(0),
            )
        }
        _ => {
            let count = match (args.limit, source.len()?) {
                (Some(n), Some(all)) => n.min(all),
                (Some(n), None) => n,
                (None, Some(all)) => all,
                (None, None) => 300,
            };
            (0..count).collect()
        }
    };
    let count = episodes.len();
    if let Some(dir) = &args.miss_images {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let started = Instant::now();
    let progress = bar(count as u64, "scoring masker");
    let results: Vec<(Vec<Scored>, usize)> = {
        use rayon::prelude::*;
        episodes
            .par_iter()
            .map(|&k| {
                let mut scored = Vec::new();
                let mut unaimed = 0;
                let mut failed = None;
                let mut image_failed = None;
                // The rule's memory lasts one invocation of an interaction policy: a subgoal.
                let mut choice = InstanceChoice::new(args.min_score);
                let mut invocation = None;
                source.visit_interactions(k, |world, subgoal, aimed| {
                    if invocation != Some(subgoal) {
                        choice.reset();
                        invocation = Some(subgoal);
                    }
                    let Some(target) = aimed else {
                        unaimed += 1;
                        return;
                    };
                    let class = world.object(target).class;
                    let frame = rgb(world);
                    let truth = render_instances(world, world.agent.pose, FRAME_SIZE);
                    // Inference needs no mutable state, so the threads share one masker.
                    let found = match &masker {
                        Some(masker) if args.true_proposals => {
                            let regions = if args.true_class {
                                let class_of = class_of(world);
                                let k = class.index() as u32;
                                true_regions(&truth, |id| class_of(id) == k)
                            } else {
                                true_regions(&truth, |_| true)
                            };
                            masker.candidates_of_regions(&frame, class, &regions).map(
                                |candidates| {
                                    let masks = regions
                                        .iter()
                                        .map(|r| region_mask(r, FRAME_SIZE))
                                        .collect();
                                    (candidates, masks)
                                },
                            )
                        }
                        Some(masker) => masker.candidates_and_proposals(&frame, class),
                        None => {
                            // The oracle's proposals are its instances of the class.
                            let mut oracle = OracleMasker::new(FRAME_SIZE);
                            oracle.observe(world);
                            oracle.instances(&frame, class).map(|instances| {
                                let masks = instances.iter().map(|i| i.mask.clone()).collect();
                                (instances, masks)
                            })
                        }
                    };
                    let (instances, proposals) = match found {
                        Ok(found) => found,
                        Err(e) => {
                            failed.get_or_insert(e);
                            return;
                        }
                    };
                    let mut target_mask = Mask::empty(FRAME_SIZE);
                    let mut area = 0;
                    let want = target.index() as u32 + 1;
                    for (i, &id) in truth.instance.iter().enumerate() {
                        if id == want {
                            target_mask.set(i / FRAME_SIZE, i % FRAME_SIZE, true);
                            area += 1;
                        }
                    }
                    let resolved = |m: &Mask| resolve_mask(world, m, &truth);
                    let chosen = choice.choose(class, &instances);
                    let alone = InstanceChoice::new(args.min_score)
                        .choose(class, &instances)
                        .and_then(|m| resolved(&m));
                    let picked = chosen.as_ref().and_then(resolved);
                    let class_hit = picked.is_some_and(|h| world.object(h).class == class);
                    let missed_for = match picked {
                        Some(h) if h == target => None,
                        Some(_) if class_hit => Some("another instance".to_string()),
                        Some(h) => Some(world.object(h).class.name().to_string()),
                        None => Some(if chosen.is_some() {
                            "no object".to_string()
                        } else {
                            "no candidate".to_string()
                        }),
                    };
                    if let (Some(dir), Some(what)) = (&args.miss_images, &missed_for) {
                        let name = format!(
                            "{k:05}-{:03}-{}-as-{}.png",
                            scored.len(),
                            class.name(),
                            what.replace(' ', "-")
                        );
                        let image = miss_image(&frame, &target_mask, chosen.as_ref(), &proposals);
                        if let Err(e) = write_png(&dir.join(name), &image) {
                            image_failed.get_or_insert(e);
                        }
                    }
                    scored.push(Scored {
                        class,
                        hit: picked == Some(target),
                        hit_alone: alone == Some(target),
                        class_hit,
                        iou: chosen.map_or(0.0, |m| iou(&m, &target_mask)),
                        recalled: instances.iter().any(|m| resolved(&m.mask) == Some(target)),
                        proposed: proposals.iter().any(|m| resolved(m) == Some(target)),
                        missed_for,
                        area,
                    });
                });
                progress.inc(1);
                if let Some(e) = image_failed {
                    return Err(e);
                }
                match failed {
                    // A masker that fails is a bug to report, not a miss to count.
                    Some(e) => Err(anyhow::Error::new(e)
                        .context(format!("masking frames of {}", source.key(k)))),
                    None => Ok((scored, unaimed)),
                }
            })
            .collect::<anyhow::Result<_>>()?
    };
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let mut total = Tally::default();
    let mut groups: BTreeMap<&str, Tally> = BTreeMap::new();
    let mut sizes: BTreeMap<usize, Tally> = BTreeMap::new();
    let mut unaimed = 0;
    // (target class, what it resolved to) -> misses.
    let mut misses: BTreeMap<(&str, &str), usize> = BTreeMap::new();
    for (scored, missing) in &results {
        unaimed += missing;
        for s in scored {
            if let Some(what) = &s.missed_for {
                *misses.entry((s.class.name(), what)).or_default() += 1;
            }
            for t in [
                &mut total,
                groups.entry(group(s.class)).or_default(),
                sizes.entry(area_band(s.area)).or_default(),
            ] {
                t.interactions += 1;
                t.hits += usize::from(s.hit);
                t.hits_alone += usize::from(s.hit_alone);
                t.class_hits += usize::from(s.class_hit);
                t.iou_sum += s.iou;
                t.recalled += usize::from(s.recalled);
                t.proposed += usize::from(s.proposed);
            }
        }
    }
    let share = |n: usize, t: &Tally| n as f64 / t.interactions.max(1) as f64;
    let rate = |t: &Tally| share(t.hits, t);
    let alone = |t: &Tally| share(t.hits_alone, t);
    let class_rate = |t: &Tally| share(t.class_hits, t);
    let recall = |t: &Tally| share(t.recalled, t);
    let proposed = |t: &Tally| share(t.proposed, t);
    let mean_iou = |t: &Tally| t.iou_sum / t.interactions.max(1) as f64;
    let row = |name: &str, t: &Tally| {
        vec![
            name.to_string(),
            t.interactions.to_string(),
            pct(rate(t)),
            pct(alone(t)),
            pct(class_rate(t)),
            format!("{:.3}", mean_iou(t)),
            pct(recall(t)),
            pct(proposed(t)),
        ]
    };
    let mut rows: Vec<Vec<String>> = groups.iter().map(|(g, t)| row(g, t)).collect();
    rows.push(row("all", &total));
    let headers = |first| {
        [
            first,
            "interactions",
            "hit rate",
            "top score hits",
            "class hit",
            "mean IoU",
            "some candidate hits",
            "some proposal hits",
        ]
    };
    print_table(&headers("class group"), &rows);
    println!();
    let size_rows: Vec<Vec<String>> = sizes
        .iter()
        .map(|(&band, t)| row(&area_band_name(band), t))
        .collect();
    print_table(&headers("target's area"), &size_rows);
    println!(
        "{count} {}{}; proposals scored by {scoring}{}; {}the rule keeps candidates scoring at least {}; {unaimed} interaction(s) whose target the replay itself could not find are not scored; wall {wall:.1} s",
        if args.held_out { "held-out " } else { "" },
        source.describe(),
        match &masker {
            Some(m) if m.has_regions() => format!(" (aims to the power {})", args.aim_power),
            _ => String::new(),
        },
        // The oracle offers every visible instance; the threshold is the learned masker's.
        match &masker {
            Some(_) => format!(
                "the masker keeps candidates scoring at least {} (and its best), ",
                args.threshold
            ),
            None => String::new(),
        },
        args.min_score,
    );
    println!(
        "hit rate: the instance choice rule, remembering its choices within a subgoal, resolves to the target; top score hits: the highest-scored candidate alone does; class hit: the choice resolves to some object of the target's class; some candidate / proposal hits: some candidate of the class / some proposal of any class would resolve to the target"
    );
    let misses = most_frequent_first(misses);
    if !misses.is_empty() {
        let missed: usize = misses.iter().map(|m| m.1).sum();
        println!();
        let rows: Vec<Vec<String>> = misses
            .iter()
            .take(MISSES_SHOWN)
            .map(|((class, what), n)| vec![class.to_string(), what.to_string(), n.to_string()])
            .collect();
        print_table(&["target class", "the choice resolved to", "misses"], &rows);
        println!(
            "the {} most frequent of {} kinds of miss, {missed} misses in all (\"no object\": the chosen mask selects nothing; \"no candidate\": the masker offered none)",
            rows.len(),
            misses.len()
        );
    }
    if let Some(path) = &args.json {
        // One tally's figures, as both breakdowns write them.
        let summary = |t: &Tally| {
            json!({
                "interactions": t.interactions,
                "hit_rate": rate(t),
                "top_score_hit_rate": alone(t),
                "class_hit_rate": class_rate(t),
                "mean_iou": mean_iou(t),
                "candidate_recall": recall(t),
                "proposal_recall": proposed(t),
            })
        };
        let per_group: serde_json::Map<String, serde_json::Value> = groups
            .iter()
            .map(|(g, t)| (g.to_string(), summary(t)))
            .collect();
        let per_size: Vec<serde_json::Value> = sizes
            .iter()
            .map(|(&band, t)| {
                let mut band_json = summary(t);
                band_json["min_pixels"] = json!(area_band_low(band));
                band_json["max_pixels"] = json!(AREA_BANDS.get(band));
                band_json
            })
            .collect();
        write_json(
            path,
            &json!({
                "split": args.split,
                "source": source.describe(),
                "scoring": scoring,
                "held_out": args.held_out,
                "threshold": args.threshold,
                "min_score": args.min_score,
                "aim_power": args.aim_power,
                "episodes": count,
                "interactions": total.interactions,
                "hit_rate": rate(&total),
                "top_score_hit_rate": alone(&total),
                "class_hit_rate": class_rate(&total),
                "mean_iou": mean_iou(&total),
                "candidate_recall": recall(&total),
                "proposal_recall": proposed(&total),
                "per_group": per_group,
                "per_size": per_size,
                "misses": misses
                    .iter()
                    .map(|((class, what), n)| json!({"target": class, "resolved_to": what, "count": n}))
                    .collect::<Vec<_>>(),
                "unscored_interactions": unaimed,
                "wall_s": wall,
            }),
        )?;
    }
    Ok(())
}

/// The trajectories of `source` a segmenter's weights were trained on, from the manifest in
/// `dir` and those of the runs it was initialised from (none for a procedural source), sorted.
fn segmenter_trajectories(source: &Source, dir: &Path) -> anyhow::Result<Vec<usize>> {
    let manifest = hacr_nn::checkpoint::read_manifest(dir, COMPONENT, None)?;
    let mut seen: Vec<usize> = Vec::new();
    let mut data = Some(json!(manifest.training_data));
    while let Some(d) = data {
        if source.is_alfred() && d.get("source") == Some(&json!(source.describe())) {
            if let Some(n) = d.get("episodes") {
                let n = n
                    .as_u64()
                    .context("masker manifest: training_data.episodes is not a count")?;
                seen.extend(source.spread(n as usize)?);
            }
        }
        data = d
            .get("initialised_from")
            .and_then(|i| i.get("training_data"))
            .cloned();
    }
    seen.sort_unstable();
    seen.dedup();
    Ok(seen)
}

/// The indices below `all` not in the sorted `seen`.
fn unseen_of(all: usize, seen: &[usize]) -> Vec<usize> {
    (0..all)
        .filter(|k| seen.binary_search(k).is_err())
        .collect()
}

/// The `n` trajectories (all for 0) of `all` that `train-regions` takes for a segmenter that saw
/// the sorted `seen`: spread evenly over the others.
fn region_trajectories(all: usize, seen: &[usize], n: usize) -> Vec<usize> {
    spread_over(&unseen_of(all, seen), n)
}

/// The trajectories of `all` that neither a segmenter that saw the sorted `seen` nor (when
/// `region_episodes` is given) its region classifier trained on.
fn held_out_pool(all: usize, seen: &[usize], region_episodes: Option<usize>) -> Vec<usize> {
    let mut used = seen.to_vec();
    if let Some(n) = region_episodes {
        used.extend(region_trajectories(all, seen, n));
        used.sort_unstable();
    }
    unseen_of(all, &used)
}

/// The trajectories `eval-masker --held-out` scores: those of the split that neither the
/// segmenter in `run` (with its init chain) nor, when it is used, its region classifier saw.
fn held_out_trajectories(
    source: &Source,
    run: &Path,
    with_regions: bool,
) -> anyhow::Result<Vec<usize>> {
    let all = source
        .len()?
        .context("--held-out needs ALFRED trajectories (--alfred)")?;
    let seen = segmenter_trajectories(source, &run.join(COMPONENT))?;
    let mut region_episodes = None;
    if with_regions {
        let dir = run.join(REGION_COMPONENT);
        let manifest = hacr_nn::checkpoint::read_manifest(&dir, REGION_COMPONENT, None)?;
        let data = json!(manifest.training_data);
        if data.get("source") == Some(&json!(source.describe())) {
            let n = data
                .get("episodes")
                .and_then(|n| n.as_u64())
                .context("region classifier manifest: training_data.episodes is not a count")?;
            region_episodes = Some(n as usize);
        }
    }
    let pool = held_out_pool(all, &seen, region_episodes);
    anyhow::ensure!(
        !pool.is_empty(),
        "every trajectory of {} was used in training",
        source.describe()
    );
    Ok(pool)
}

pub fn train_regions(args: RegionArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let dir = args.run.join(COMPONENT);
    let masker = LearnedMasker::load(&dir).with_context(|| format!("loading {}", dir.display()))?;
    let source = Source::open(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    // The segmenter's own trajectories, from its manifest, are left out, and those of the run
    // it was initialised from.
    let seen = segmenter_trajectories(&source, &dir)?;
    let chosen: Vec<usize> = match source.len()? {
        Some(all) => {
            anyhow::ensure!(
                seen.len() < all,
                "the segmenter saw every trajectory of {}",
                args.split
            );
            region_trajectories(all, &seen, args.trajectories)
        }
        None => source.spread(args.trajectories)?,
    };
    let started = Instant::now();
    let progress = bar(chosen.len() as u64, "proposing regions");
    let per_episode: Vec<(Vec<RegionSample>, Vec<RegionQuery>)> = {
        use rayon::prelude::*;
        chosen
            .par_iter()
            .map(|&k| {
                let (mut out, mut queries) = (Vec::new(), Vec::new());
                let mut failed = None;
                source.visit_interactions(k, |world, _, aimed| {
                    let frame = rgb(world);
                    match masker.proposals(&frame) {
                        Ok((probs, regions)) => {
                            let instances = render_instances(world, world.agent.pose, FRAME_SIZE);
                            let truth = labels(world, &instances);
                            let first = out.len();
                            for region in &regions {
                                out.push(RegionSample {
                                    features: region_features(&probs, &frame, region),
                                    label: region_label(&truth, region),
                                    cells: region.len(),
                                });
                            }
                            if let Some(target) = aimed {
                                queries.extend(query(
                                    world,
                                    &instances,
                                    target,
                                    &regions,
                                    &out[first..],
                                    first,
                                ));
                            }
                        }
                        Err(e) => failed = Some(e),
                    }
                });
                progress.inc(1);
                match failed {
                    Some(e) => Err(anyhow::Error::new(e)
                        .context(format!("segmenting frames of {}", source.key(k)))),
                    None => Ok((out, queries)),
                }
            })
            .collect::<anyhow::Result<_>>()?
    };
    let (mut samples, mut queries) = (Vec::new(), Vec::new());
    for (episode_samples, episode_queries) in per_episode {
        let offset = samples.len();
        queries.extend(episode_queries.into_iter().map(|q| RegionQuery {
            proposals: q.proposals.iter().map(|j| j + offset).collect(),
            ..q
        }));
        samples.extend(episode_samples);
    }
    progress.finish_and_clear();
    anyhow::ensure!(!samples.is_empty(), "no region proposals to train on");
    let background = samples.iter().filter(|s| s.label == 0).count();
    eprintln!(
        "{} proposals ({} of no object) and {} interactions whose target some proposal selects ({:.1} competing proposals each), from {} {} in {:.1} s",
        samples.len(),
        background,
        queries.len(),
        queries.iter().map(|q| q.proposals.len()).sum::<usize>() as f64 / queries.len().max(1) as f64,
        chosen.len(),
        source.describe(),
        started.elapsed().as_secs_f64()
    );
    let config = RegionTrainConfig {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        query_weight: args.query_weight,
    };
    let aim = config.query_weight > 0.0 && !queries.is_empty();
    let mut head = RegionHead::untrained(args.seed, aim)?;
    let steps = samples.len().div_ceil(args.batch.max(1)) * args.epochs;
    let (progress, advance) = training_bar(steps, "training region classifier");
    let started = Instant::now();
    let epochs = head.train(&samples, &queries, config, advance)?;
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let rows: Vec<Vec<String>> = epochs
        .iter()
        .map(|e| {
            vec![
                e.epoch.to_string(),
                format!("{:.4}", e.loss),
                pct(e.accuracy),
                format!("{:.4}", e.query_loss),
                pct(e.query_accuracy),
            ]
        })
        .collect();
    print_table(
        &[
            "epoch",
            "loss",
            "proposals right",
            "choice loss",
            "targets ranked first",
        ],
        &rows,
    );
    let last = epochs.last().context("no epochs (--epochs 0)")?;
    let training_data = BTreeMap::from([
        ("source".to_string(), json!(source.describe())),
        ("episodes".to_string(), json!(chosen.len())),
        ("proposals".to_string(), json!(samples.len())),
        ("queries".to_string(), json!(queries.len())),
        ("segmenter_episodes_left_out".to_string(), json!(seen.len())),
        ("train".to_string(), json!(config)),
        ("threads".to_string(), json!(threads)),
    ]);
    let metrics = BTreeMap::from([
        ("loss".to_string(), last.loss),
        ("accuracy".to_string(), last.accuracy),
        ("query_loss".to_string(), last.query_loss),
        ("query_accuracy".to_string(), last.query_accuracy),
        ("train_wall_s".to_string(), wall),
    ]);
    let out = args.run.join(REGION_COMPONENT);
    head.save(&out, training_data, metrics)?;
    eprintln!("trained in {wall:.1} s; wrote {}", out.display());
    // The classifier does not resume, so its epochs go to a file of their own for the chart.
    write_json(
        &out.join(crate::plot::EPOCHS_FILE),
        &json!({ "epochs": epochs }),
    )?;
    crate::plot::report(&out);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_areas_fall_in_bands_four_times_wider_each_and_the_last_is_open() {
        let bands: Vec<usize> = [0, 99, 100, 399, 400, 1_599, 1_600, 6_399, 6_400, 90_000]
            .into_iter()
            .map(area_band)
            .collect();
        assert_eq!(bands, [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]);
        let names: Vec<String> = (0..=AREA_BANDS.len()).map(area_band_name).collect();
        assert_eq!(
            names,
            [
                "0-100 px",
                "100-400 px",
                "400-1600 px",
                "1600-6400 px",
                "6400+ px"
            ]
        );
    }

    #[test]
    fn misses_are_listed_most_frequent_first_and_ties_by_name() {
        let misses = BTreeMap::from([
            (("Knife", "no object"), 2),
            (("Cabinet", "another instance"), 5),
            (("Apple", "Tomato"), 2),
            (("Faucet", "no object"), 1),
        ]);
        let listed: Vec<(&str, usize)> = most_frequent_first(misses)
            .into_iter()
            .map(|((class, _), n)| (class, n))
            .collect();
        assert_eq!(
            listed,
            [("Cabinet", 5), ("Apple", 2), ("Knife", 2), ("Faucet", 1)]
        );
    }

    #[test]
    fn true_regions_take_each_kept_instance_at_the_cell_centres() {
        // Instance 3 fills the top-left 8x8 pixels (four cells), instance 5 one pixel that is
        // no cell's centre, and instance 7 the cell block at the bottom right.
        let mut instance = vec![NO_INSTANCE; FRAME_SIZE * FRAME_SIZE];
        for r in 0..8 {
            for c in 0..8 {
                instance[r * FRAME_SIZE + c] = 3;
            }
        }
        instance[FRAME_SIZE * 20 + 20] = 5;
        for r in FRAME_SIZE - 4..FRAME_SIZE {
            for c in FRAME_SIZE - 4..FRAME_SIZE {
                instance[r * FRAME_SIZE + c] = 7;
            }
        }
        let n = FRAME_SIZE * FRAME_SIZE;
        let truth = Frame {
            size: FRAME_SIZE,
            rgb: vec![[0; 3]; n],
            depth: vec![f32::INFINITY; n],
            instance,
        };
        let last = OUTPUT_SIZE * OUTPUT_SIZE - 1;
        assert_eq!(
            true_regions(&truth, |_| true),
            vec![vec![0, 1, OUTPUT_SIZE, OUTPUT_SIZE + 1], vec![last]]
        );
        assert_eq!(true_regions(&truth, |id| id == 7), vec![vec![last]]);
    }

    #[test]
    fn spreading_takes_evenly_from_the_start_and_all_for_zero() {
        let pool: Vec<usize> = (10..20).collect();
        assert_eq!(spread_over(&pool, 0), pool);
        assert_eq!(spread_over(&pool, 50), pool);
        assert_eq!(spread_over(&pool, 5), vec![10, 12, 14, 16, 18]);
        assert_eq!(spread_over(&pool, 3), vec![10, 13, 16]);
    }

    #[test]
    fn the_held_out_pool_avoids_both_training_sets_and_keeps_the_rest() {
        let all = 40;
        let seen: Vec<usize> = (0..all).filter(|k| k % 3 == 0).collect();
        let regions = region_trajectories(all, &seen, 7);
        assert_eq!(regions.len(), 7);
        let pool = held_out_pool(all, &seen, Some(7));
        for k in 0..all {
            let used = seen.contains(&k) || regions.contains(&k);
            assert_eq!(pool.contains(&k), !used, "trajectory {k}");
        }
        // Without a region classifier only the segmenter's trajectories are left out.
        assert_eq!(held_out_pool(all, &seen, None), unseen_of(all, &seen));
        // A region classifier that took every remaining trajectory leaves nothing held out.
        assert!(held_out_pool(all, &seen, Some(0)).is_empty());
    }
}
