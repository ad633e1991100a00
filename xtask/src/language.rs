//! `train-pcc`, `eval-pcc`, `train-oem`, `eval-oem`: the language levels on real or embedded data.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::{off_scenes, on_scenes, scores_by_scene, SceneScore, Trajectory};
use hacr_language::{
    ClassificationReport, LstmKernel, ModelSizes, Progress, TrainConfig, TrainOutcome,
};
use hacr_master_policy::{evaluate_oem, train_oem, Oem, OemConfig};
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use serde_json::json;

use crate::common::{
    bar, load_split, pct, print_table, resolve_data, set_threads, write_json, Bar,
};

/// Which language component a command works on.
#[derive(Debug, Clone, Copy)]
pub enum Component {
    /// Policy composition controller.
    Pcc,
    /// Object encoding module.
    Oem,
}

impl Component {
    fn name(self) -> &'static str {
        match self {
            Component::Pcc => "pcc",
            Component::Oem => "oem",
        }
    }
}

/// Network size presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's sizes: embedding 100, BiLSTM 512 per direction.
    Paper,
    /// Embedding 100, BiLSTM 128 per direction, 4 epochs: the default with real data.
    Standard,
    /// Embedding 32, BiLSTM 32: the default on the embedded synthetic set.
    Fast,
}

/// Recurrence kernels, for the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kernel {
    /// The fused BiLSTM custom op with its own backward pass.
    Fused,
    /// Plain candle ops (the reference; slower).
    Composed,
}

/// Arguments of `train-pcc` and `train-oem`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root (default: $ALFRED_ROOT; neither: the embedded synthetic set). Trains on its `train` split.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Run folder; the component is written to RUN/pcc or RUN/oem.
    #[arg(long)]
    out: PathBuf,
    /// Network size preset (default: standard with data, fast on the embedded set).
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Passes over the training set (default: the preset's).
    #[arg(long)]
    epochs: Option<usize>,
    /// Seed of initialisation and batch order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Texts per optimizer step (default: the preset's).
    #[arg(long)]
    batch_size: Option<usize>,
    /// Starting learning rate of Adam (default: the preset's).
    #[arg(long)]
    lr: Option<f64>,
    /// LSTM hidden size per direction (overrides the preset).
    #[arg(long)]
    hidden: Option<usize>,
    /// Probability of replacing each training token by <unk> (word dropout; default: the
    /// preset's: 0.25 for the standard OEM, else 0).
    #[arg(long)]
    word_dropout: Option<f64>,
    /// Recurrence kernel.
    #[arg(long, value_enum, default_value = "fused")]
    kernel: Kernel,
    /// Floor plans (scene numbers, e.g. 5,12,203) left out of training, to measure unseen rooms.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Continue a run whose folder already holds finished epochs.
    #[arg(long)]
    resume: bool,
    /// Also write the training report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `eval-pcc` and `eval-oem`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ALFRED root holding the split (default: $ALFRED_ROOT; neither: the embedded synthetic set).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split folder under json_2.1.0/ to score, e.g. valid_seen.
    #[arg(long)]
    split: String,
    /// Run folder holding the trained component.
    #[arg(long)]
    run: PathBuf,
    /// Score only these floor plans (scene numbers), e.g. the ones left out with --exclude-scenes.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// How many confusion pairs to print.
    #[arg(long, default_value_t = 15)]
    show: usize,
    /// Also score each floor plan on its own (a table, and `by_scene` in the JSON).
    #[arg(long)]
    by_scene: bool,
    /// Also write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// The preset's sizes and training settings, with the command line's overrides.
fn configs(
    component: Component,
    preset: Preset,
    args: &TrainArgs,
) -> anyhow::Result<(ModelSizes, TrainConfig)> {
    let (mut sizes, mut train) = match (component, preset) {
        (Component::Pcc, Preset::Paper) => (PccConfig::paper().sizes, PccConfig::paper().train),
        (Component::Pcc, Preset::Standard) => {
            (PccConfig::standard().sizes, PccConfig::standard().train)
        }
        (Component::Pcc, Preset::Fast) => (PccConfig::fast().sizes, PccConfig::fast().train),
        (Component::Oem, Preset::Paper) => (OemConfig::paper().sizes, OemConfig::paper().train),
        (Component::Oem, Preset::Standard) => {
            (OemConfig::standard().sizes, OemConfig::standard().train)
        }
        (Component::Oem, Preset::Fast) => (OemConfig::fast().sizes, OemConfig::fast().train),
    };
    train.epochs = args.epochs.unwrap_or(train.epochs);
    train.batch_size = args.batch_size.unwrap_or(train.batch_size);
    train.adam.lr = args.lr.unwrap_or(train.adam.lr);
    sizes.hidden = args.hidden.unwrap_or(sizes.hidden);
    if let Some(p) = args.word_dropout {
        anyhow::ensure!(
            (0.0..1.0).contains(&p),
            "--word-dropout must be in [0, 1), got {p}"
        );
        train.word_dropout = p;
    }
    sizes.kernel = match args.kernel {
        Kernel::Fused => LstmKernel::Fused,
        Kernel::Composed => LstmKernel::Composed,
    };
    train.seed = args.seed;
    Ok((sizes, train))
}

/// Runs `train-pcc` or `train-oem`.
pub fn train(component: Component, args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let embedded = args.alfred.is_none() && std::env::var_os("ALFRED_ROOT").is_none();
    let preset = match (args.preset, embedded) {
        (Some(preset), _) => preset,
        (None, true) => Preset::Fast,
        (None, false) => Preset::Standard,
    };
    let (sizes, train) = configs(component, preset, &args)?;
    let trajectories = off_scenes(
        load_split(&data, "train", false)?.trajectories,
        &args.exclude_scenes,
    );
    let training_data = BTreeMap::from([
        ("root".to_string(), json!(data.source)),
        ("split".to_string(), json!("train")),
        ("trajectories".to_string(), json!(trajectories.len())),
        ("excluded_scenes".to_string(), json!(args.exclude_scenes)),
        (
            "preset".to_string(),
            json!(format!("{preset:?}").to_lowercase()),
        ),
    ]);
    eprintln!(
        "training {} on {} trajectories of {} ({preset:?} preset: {}; {threads} threads)",
        component.name(),
        trajectories.len(),
        data.source,
        settings(&sizes, &train)
    );
    let (bar, mut progress) = epoch_bar(train.epochs);
    let job = (
        trajectories.as_slice(),
        &args.out,
        args.resume,
        training_data,
    );
    let outcome = fit(component, (&sizes, &train), job, &mut progress)?;
    bar.finish_and_clear();
    print_outcome(component, &outcome, &args.out);
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({"component": component.name(), "sizes": sizes, "train": train, "outcome": outcome}),
        )?;
    }
    Ok(())
}

/// Trains the component on `trajectories` into `out` (resuming with `resume`).
fn fit(
    component: Component,
    (sizes, train): (&ModelSizes, &TrainConfig),
    (trajectories, out, resume, training_data): (
        &[Trajectory],
        &PathBuf,
        bool,
        BTreeMap<String, serde_json::Value>,
    ),
    progress: &mut dyn FnMut(Progress),
) -> anyhow::Result<TrainOutcome> {
    let (sizes, train) = (sizes.clone(), train.clone());
    Ok(match component {
        Component::Pcc => {
            let config = PccConfig { sizes, train };
            train_pcc(trajectories, &config, out, resume, training_data, progress)?
        }
        Component::Oem => {
            let config = OemConfig { sizes, train };
            train_oem(trajectories, &config, out, resume, training_data, progress)?
        }
    })
}

/// The sizes and training settings in words.
fn settings(sizes: &ModelSizes, train: &TrainConfig) -> String {
    format!(
        "embedding {}, hidden {}, head {:?}; {} epochs, batch {}, lr {}, seed {}",
        sizes.embedding,
        sizes.hidden,
        sizes.head_hidden,
        train.epochs,
        train.batch_size,
        train.adam.lr,
        train.seed
    )
}

/// A bar over each epoch's steps, and the callback the trainer advances it with.
fn epoch_bar(epochs: usize) -> (Bar, impl FnMut(Progress)) {
    let bar = bar(0, "");
    let advance = bar.clone();
    let mut current_epoch = None;
    let progress = move |p: Progress| {
        if current_epoch != Some(p.epoch) {
            current_epoch = Some(p.epoch);
            advance.restart(p.steps as u64);
        }
        if p.step.is_multiple_of(50) || p.step == p.steps {
            advance.set_message(format!("epoch {}/{epochs} loss {:.4}", p.epoch, p.loss));
        }
        advance.set_position(p.step as u64);
    };
    (bar, progress)
}

/// The epochs of a training run, and where its checkpoint is.
fn print_outcome(component: Component, outcome: &TrainOutcome, out: &std::path::Path) {
    let rows: Vec<Vec<String>> = outcome
        .epochs
        .iter()
        .map(|e| {
            let (lr, s, rate) = (
                format!("{:.0e}", e.lr),
                format!("{:.0}", e.seconds),
                format!("{:.0}", e.texts_per_second),
            );
            vec![
                e.epoch.to_string(),
                format!("{:.4}", e.loss),
                pct(e.train_accuracy),
                lr,
                s,
                rate,
            ]
        })
        .collect();
    print_table(
        &["epoch", "loss", "train acc", "lr", "seconds", "texts/s"],
        &rows,
    );
    let resumed = match outcome.resumed_epochs {
        0 => String::new(),
        n => format!(" ({n} epoch(s) resumed from disk)"),
    };
    println!(
        "\n{}: {} training texts, vocabulary {}, wall time {:.1} s, throughput {:.0} texts/s{resumed}",
        component.name(), outcome.examples, outcome.vocab_size, outcome.wall_seconds, outcome.texts_per_second,
    );
    println!("checkpoint: {}", out.join(component.name()).display());
    crate::plot::report(&out.join(component.name()));
}

/// Runs `eval-pcc` or `eval-oem`.
pub fn eval(component: Component, args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let loaded = load_split(&data, &args.split, false)?.trajectories;
    let trajectories = on_scenes(loaded, &args.scenes);
    let (mut report, by_scene) = match component {
        Component::Pcc => eval_pcc(&args, &data.source, &trajectories)?,
        Component::Oem => eval_oem(&args, &data.source, &trajectories)?,
    };
    if let Some(path) = &args.json {
        if !by_scene.is_empty() {
            report["by_scene"] = json!(by_scene);
        }
        write_json(path, &report)?;
    }
    Ok(())
}

/// The PCC's figures on `trajectories`, printed, as JSON and per floor plan when asked.
fn eval_pcc(
    args: &EvalArgs,
    source: &str,
    trajectories: &[Trajectory],
) -> anyhow::Result<(serde_json::Value, Vec<SceneScore>)> {
    let run = &args.run;
    let pcc =
        Pcc::load(run).with_context(|| format!("loading the PCC of run {}", run.display()))?;
    let result = evaluate_pcc(&pcc, &args.split, trajectories)?;
    println!(
        "PCC on {} ({source}): {} instructions, {} annotations",
        args.split, result.count, result.annotations
    );
    let rows = [
        ("instruction accuracy", result.accuracy),
        ("exact-plan accuracy", result.exact_plan_accuracy),
    ];
    print_table(
        &["metric", "value"],
        &rows.map(|(m, v)| vec![m.to_string(), pct(v)]),
    );
    print_classes(&result.report, 0);
    print_confusion_matrix(&result.report);
    let score =
        |t: &[Trajectory]| evaluate_pcc(&pcc, &args.split, t).map(|r| (r.count, r.accuracy));
    let by_scene = by_scene_if(args.by_scene, trajectories, score)?;
    Ok((serde_json::to_value(&result)?, by_scene))
}

/// The OEM's figures on `trajectories`, printed, as JSON and per floor plan when asked.
fn eval_oem(
    args: &EvalArgs,
    source: &str,
    trajectories: &[Trajectory],
) -> anyhow::Result<(serde_json::Value, Vec<SceneScore>)> {
    let run = &args.run;
    let oem =
        Oem::load(run).with_context(|| format!("loading the OEM of run {}", run.display()))?;
    let result = evaluate_oem(&oem, &args.split, trajectories)?;
    println!(
        "OEM on {} ({source}): {} subtasks (ground-truth cuts), {} left out (target outside the vocabulary)",
        args.split, result.count, result.left_out
    );
    let rows = [vec!["target-class accuracy".into(), pct(result.accuracy)]];
    print_table(&["metric", "value"], &rows);
    print_classes(&result.report, 10);
    print_confusions(&result.report, args.show);
    let score =
        |t: &[Trajectory]| evaluate_oem(&oem, &args.split, t).map(|r| (r.count, r.accuracy));
    let by_scene = by_scene_if(args.by_scene, trajectories, score)?;
    Ok((serde_json::to_value(&result)?, by_scene))
}

/// With `wanted`, each floor plan scored alone and printed.
fn by_scene_if<E: std::error::Error + Send + Sync + 'static>(
    wanted: bool,
    trajectories: &[Trajectory],
    score: impl Fn(&[Trajectory]) -> Result<(usize, f64), E>,
) -> anyhow::Result<Vec<SceneScore>> {
    if !wanted {
        return Ok(Vec::new());
    }
    let rows = scores_by_scene(trajectories, score)?;
    println!("\nper floor plan");
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                format!("FloorPlan{}", r.scene),
                r.count.to_string(),
                pct(r.accuracy),
            ]
        })
        .collect();
    print_table(&["floor plan", "count", "accuracy"], &table);
    Ok(rows)
}

/// The most frequent confusions of the OEM.
fn print_confusions(report: &ClassificationReport, show: usize) {
    println!("\nmost frequent confusions (truth -> predicted)");
    let rows: Vec<Vec<String>> = report
        .top_confusions
        .iter()
        .take(show)
        .map(|c| vec![c.truth.clone(), c.predicted.clone(), c.count.to_string()])
        .collect();
    print_table(&["truth", "predicted", "count"], &rows);
}

fn print_classes(report: &ClassificationReport, min_support: usize) {
    println!();
    let rows: Vec<Vec<String>> = report
        .classes
        .iter()
        .filter(|c| c.support >= min_support)
        .map(|c| {
            vec![
                c.name.clone(),
                c.support.to_string(),
                c.predicted.to_string(),
                pct(c.precision),
                pct(c.recall),
            ]
        })
        .collect();
    if min_support > 0 {
        println!("classes with at least {min_support} examples (all are in the JSON)");
    }
    print_table(
        &["class", "support", "predicted", "precision", "recall"],
        &rows,
    );
}

fn print_confusion_matrix(report: &ClassificationReport) {
    println!("\nconfusion matrix (rows: truth, columns: predicted)");
    let short: Vec<String> = report
        .confusion_classes
        .iter()
        .map(|c| c.replace("Object", "").replace("Location", ""))
        .collect();
    let header: Vec<&str> = std::iter::once("")
        .chain(short.iter().map(String::as_str))
        .collect();
    let rows: Vec<Vec<String>> = report
        .confusion
        .iter()
        .zip(&short)
        .map(|(row, name)| {
            std::iter::once(name.clone())
                .chain(row.iter().map(|n| n.to_string()))
                .collect()
        })
        .collect();
    print_table(&header, &rows);
}
