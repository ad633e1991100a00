//! `train-master` and `eval-nav`: the navigation policy trained by behaviour cloning on the
//! experts' navigation and scored by ALFRED's GotoLocation subgoal protocol (hacr-episodes'
//! `navigation`, `nav_jobs` and `nav_eval` modules do the work).

use std::path::PathBuf;

use anyhow::Context;
use hacr_episodes::nav_eval::{eval_nav, NavEvalConfig};
use hacr_episodes::nav_jobs::{train_master, MasterTraining, RunMaster, NAV_LEFT_OUT_FILE};
use hacr_episodes::policy_jobs::EncoderRecord;
use hacr_master_policy::{NavPreset, NavSizes, NavTrainConfig, ObjectSource, Oem, Views};

use crate::common::{episodes, print_skipped, set_threads, write_json, Bars};

/// Procedural episodes `train-master` learns from without ALFRED.
const PROCEDURAL_EPISODES: usize = 300;

/// Arguments of `train-master`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes
    /// (said on stderr), scored afterwards on procedural episodes of another series.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose replayed experts are imitated.
    #[arg(long, default_value = "train")]
    split: String,
    /// Feature cache of the split made by the same encoder (`cargo xtask features`); without
    /// one the five views of every state are rendered and encoded first.
    #[arg(long)]
    features: Option<PathBuf>,
    /// Run folder; the master goes to RUN/master.
    #[arg(long, default_value = "runs/master")]
    out: PathBuf,
    /// Run folder of the pre-trained compact encoder (RUN/encoder); without it (and without
    /// --resnet18) an untrained compact encoder of --encoder-seed, and the manifest says so.
    #[arg(long)]
    encoder: Option<PathBuf>,
    /// ResNet-18 weights (torchvision names, safetensors) for 512x7x7 features instead.
    #[arg(long)]
    resnet18: Option<PathBuf>,
    /// Seed of the untrained encoder used without --encoder.
    #[arg(long, default_value_t = 1)]
    encoder_seed: u64,
    /// paper (6-way head, monitors 0.2 / 0.3) or mcr_parity (7-way head with STOP, 0.2 / 0.2).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// panoramic (ego, left, right, up, down) or ego_only (Table 4's ablation).
    #[arg(long, default_value = "panoramic")]
    views: String,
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
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1)]
    procedural_seed: u64,
    /// Leave out the trajectories of these floor plans (scene numbers, comma-separated): a
    /// held-out stand-in for unseen rooms, scored with `eval-nav --split train --scenes`.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Continue RUN/master after its last finished epoch.
    #[arg(long)]
    resume: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report (epochs, what was left out) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `eval-nav`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ALFRED root; falls back to ALFRED_ROOT, else procedural episodes.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split evaluated.
    #[arg(long, default_value = "valid_seen")]
    split: String,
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
    /// Trajectories evaluated, the first ones of the split (default: all); without ALFRED,
    /// procedural episodes (default 30).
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
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1001)]
    procedural_seed: u64,
    /// Score only the trajectories of these floor plans (scene numbers, comma-separated), e.g.
    /// the ones train-master left out with --exclude-scenes.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report (per task type, every outcome) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn encoder_record(args: &TrainArgs) -> anyhow::Result<EncoderRecord> {
    let record = EncoderRecord::choose(
        args.encoder.as_deref(),
        args.resnet18.as_deref(),
        args.encoder_seed,
    )?;
    if let EncoderRecord::Untrained { seed } = record {
        eprintln!(
            "note: no --encoder: the master reads an untrained compact encoder of seed {seed} (random features)"
        );
    }
    Ok(record)
}

/// Runs `train-master`.
pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let trajectories = args.trajectories.unwrap_or(if source.is_alfred() {
        0
    } else {
        PROCEDURAL_EPISODES
    });
    let options = MasterTraining {
        preset: NavPreset::parse(&args.preset).with_context(|| {
            format!("unknown preset {:?}: give paper or mcr_parity", args.preset)
        })?,
        views: Views::parse(&args.views).with_context(|| {
            format!("unknown views {:?}: give panoramic or ego_only", args.views)
        })?,
        reading: crate::common::reading(&args.reading)?,
        sizes: NavSizes::parse(&args.sizes)
            .with_context(|| format!("unknown sizes {:?}: give small or paper", args.sizes))?,
        train: NavTrainConfig {
            epochs: args.epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed,
            annotations_per_epoch: args.annotations_per_epoch,
            object_source: ObjectSource::parse(&args.object_source).with_context(|| {
                format!(
                    "unknown object source {:?}: give gt, oem, mixed or none",
                    args.object_source
                )
            })?,
        },
        episodes: source.excluding_scenes(source.spread(trajectories)?, &args.exclude_scenes),
        excluded_scenes: args.exclude_scenes.clone(),
        encoder: encoder_record(&args)?,
        features: args.features.clone(),
        copies: args.copies,
        oem: args.oem.clone(),
        resume: args.resume,
        snapshots: args.epoch_snapshots.clone(),
    };
    let bars = Bars::default();
    let report = train_master(&source, &args.out, &options, &bars)?;
    bars.finish();
    print_skipped(&report.skipped);
    eprintln!(
        "{} episodes, {} annotations, {} labelled steps from {}; features: {}; {:.1} s labelling; {} left out (listed in {})",
        report.episodes,
        report.annotations,
        report.steps,
        report.source,
        report.features,
        report.build_s,
        report.left_out.len(),
        args.out.join(NAV_LEFT_OUT_FILE).display()
    );
    print!("{}", report.table());
    eprintln!(
        "wall time {:.1} s (labelling {:.1} s, training {:.1} s); wrote {}",
        report.build_s + report.train_s,
        report.build_s,
        report.train_s,
        report.dir.display()
    );
    crate::plot::report(&report.dir);
    if let Some(path) = &args.json {
        write_json(path, &report)?;
    }
    if !source.is_alfred() {
        let eval_source = hacr_episodes::Source::procedural(args.procedural_seed + 1000);
        println!(
            "\nGotoLocation evaluation on 30 procedural episodes of series {}:",
            args.procedural_seed + 1000
        );
        let master = RunMaster::load(&args.out)?;
        let bars = Bars::default();
        let report = eval_nav(
            &eval_source,
            &eval_source.spread(30)?,
            &*master.factory(),
            &master.encoder,
            None,
            &NavEvalConfig::default(),
            &bars,
        )?;
        bars.finish();
        print!("{}", report.table());
    }
    Ok(())
}

/// Runs `eval-nav`.
pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let source = episodes(args.alfred.as_deref(), &args.split, args.procedural_seed)?;
    let episodes = if args.scenes.is_empty() {
        source.first(args.limit, 30)
    } else {
        source.of_scenes(&args.scenes, args.limit)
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
    let bars = Bars::default();
    let report = eval_nav(
        &source,
        &episodes,
        &*master.factory(),
        &master.encoder,
        oem.as_ref(),
        &config,
        &bars,
    )?;
    bars.finish();
    print_skipped(&report.skipped);
    println!(
        "master {} ({} views, {}); objects from {}; loop escape {}, obstruction evasion {}, gate {}; {} GotoLocations counted apart (the expert's prefix failed)",
        args.run.display(),
        master.model.config().views.name(),
        master.record.describe(),
        args.oem.as_ref().map_or("the ground truth".to_string(), |r| format!("the OEM in {}", r.display())),
        if args.no_lem { "off" } else { "on" },
        config
            .obstruction_threshold
            .map_or("off".to_string(), |t| format!("below {t}")),
        if args.gate { "on (a perfect detector)" } else { "off" },
        report.apart.len()
    );
    print!("{}", report.table());
    if let Some(path) = &args.json {
        write_json(path, &report.to_json())?;
    }
    Ok(())
}
