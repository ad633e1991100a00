//! `train-pcc`, `eval-pcc`, `train-oem`, `eval-oem`: the language levels on real or embedded data.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use hacr_alfred::Trajectory;
use hacr_language::{
    ClassificationReport, LstmKernel, ModelSizes, Progress, TrainConfig, TrainOutcome,
};
use hacr_master_policy::{evaluate_oem, train_oem, Oem, OemConfig};
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use serde_json::json;

use crate::common::{bar, load_split, pct, print_table, resolve_data, set_threads, write_json};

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

fn sizes_and_train(component: Component, preset: Preset) -> (ModelSizes, TrainConfig) {
    match component {
        Component::Pcc => {
            let c = match preset {
                Preset::Paper => PccConfig::paper(),
                Preset::Standard => PccConfig::standard(),
                Preset::Fast => PccConfig::fast(),
            };
            (c.sizes, c.train)
        }
        Component::Oem => {
            let c = match preset {
                Preset::Paper => OemConfig::paper(),
                Preset::Standard => OemConfig::standard(),
                Preset::Fast => OemConfig::fast(),
            };
            (c.sizes, c.train)
        }
    }
}

fn filter_scenes(trajectories: Vec<Trajectory>, keep: impl Fn(i64) -> bool) -> Vec<Trajectory> {
    trajectories
        .into_iter()
        .filter(|t| keep(t.scene.scene_num))
        .collect()
}

/// Runs `train-pcc` or `train-oem`.
pub fn train(component: Component, args: TrainArgs) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let embedded = args.alfred.is_none() && std::env::var_os("ALFRED_ROOT").is_none();
    let preset = args.preset.unwrap_or(if embedded {
        Preset::Fast
    } else {
        Preset::Standard
    });
    let (mut sizes, mut train) = sizes_and_train(component, preset);
    if let Some(e) = args.epochs {
        train.epochs = e;
    }
    if let Some(b) = args.batch_size {
        train.batch_size = b;
    }
    if let Some(lr) = args.lr {
        train.adam.lr = lr;
    }
    if let Some(h) = args.hidden {
        sizes.hidden = h;
    }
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
    let loaded = load_split(&data, "train", false)?;
    let excluded: std::collections::BTreeSet<i64> = args.exclude_scenes.iter().copied().collect();
    let trajectories = filter_scenes(loaded.trajectories, |s| !excluded.contains(&s));
    let mut training_data = BTreeMap::new();
    training_data.insert("root".to_string(), json!(data.source));
    training_data.insert("split".to_string(), json!("train"));
    training_data.insert("trajectories".to_string(), json!(trajectories.len()));
    training_data.insert("excluded_scenes".to_string(), json!(args.exclude_scenes));
    training_data.insert(
        "preset".to_string(),
        json!(format!("{preset:?}").to_lowercase()),
    );
    eprintln!(
        "training {} on {} trajectories of {} ({preset:?} preset: embedding {}, hidden {}, head {:?}; {} epochs, batch {}, lr {}, seed {}, {threads} threads)",
        component.name(),
        trajectories.len(),
        data.source,
        sizes.embedding,
        sizes.hidden,
        sizes.head_hidden,
        train.epochs,
        train.batch_size,
        train.adam.lr,
        train.seed,
    );
    let bar = bar(0, "");
    let mut current_epoch = None;
    let mut progress = |p: Progress| {
        if current_epoch != Some(p.epoch) {
            current_epoch = Some(p.epoch);
            bar.restart(p.steps as u64);
        }
        if p.step.is_multiple_of(50) || p.step == p.steps {
            bar.set_message(format!(
                "epoch {}/{} loss {:.4}",
                p.epoch, train.epochs, p.loss
            ));
        }
        bar.set_position(p.step as u64);
    };
    let outcome: TrainOutcome = match component {
        Component::Pcc => {
            let config = PccConfig {
                sizes: sizes.clone(),
                train: train.clone(),
            };
            train_pcc(
                &trajectories,
                &config,
                &args.out,
                args.resume,
                training_data,
                &mut progress,
            )?
        }
        Component::Oem => {
            let config = OemConfig {
                sizes: sizes.clone(),
                train: train.clone(),
            };
            train_oem(
                &trajectories,
                &config,
                &args.out,
                args.resume,
                training_data,
                &mut progress,
            )?
        }
    };
    bar.finish_and_clear();
    let rows: Vec<Vec<String>> = outcome
        .epochs
        .iter()
        .map(|e| {
            vec![
                e.epoch.to_string(),
                format!("{:.4}", e.loss),
                pct(e.train_accuracy),
                format!("{:.0e}", e.lr),
                format!("{:.0}", e.seconds),
                format!("{:.0}", e.texts_per_second),
            ]
        })
        .collect();
    print_table(
        &["epoch", "loss", "train acc", "lr", "seconds", "texts/s"],
        &rows,
    );
    println!(
        "\n{}: {} training texts, vocabulary {}, wall time {:.1} s, throughput {:.0} texts/s{}",
        component.name(),
        outcome.examples,
        outcome.vocab_size,
        outcome.wall_seconds,
        outcome.texts_per_second,
        if outcome.resumed_epochs > 0 {
            format!(" ({} epoch(s) resumed from disk)", outcome.resumed_epochs)
        } else {
            String::new()
        }
    );
    println!("checkpoint: {}", args.out.join(component.name()).display());
    crate::plot::report(&args.out.join(component.name()));
    if let Some(path) = &args.json {
        write_json(
            path,
            &json!({"component": component.name(), "sizes": sizes, "train": train, "outcome": outcome}),
        )?;
    }
    Ok(())
}

/// Runs `eval-pcc` or `eval-oem`.
pub fn eval(component: Component, args: EvalArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let loaded = load_split(&data, &args.split, false)?;
    let scenes: std::collections::BTreeSet<i64> = args.scenes.iter().copied().collect();
    let trajectories = filter_scenes(loaded.trajectories, |s| {
        scenes.is_empty() || scenes.contains(&s)
    });
    let run: &Path = &args.run;
    match component {
        Component::Pcc => {
            let pcc = Pcc::load(run)
                .with_context(|| format!("loading the PCC of run {}", run.display()))?;
            let result = evaluate_pcc(&pcc, &args.split, &trajectories)?;
            println!(
                "PCC on {} ({}): {} instructions, {} annotations",
                args.split, data.source, result.count, result.annotations
            );
            print_table(
                &["metric", "value"],
                &[
                    vec!["instruction accuracy".into(), pct(result.accuracy)],
                    vec![
                        "exact-plan accuracy".into(),
                        pct(result.exact_plan_accuracy),
                    ],
                ],
            );
            print_classes(&result.report, 0);
            print_confusion_matrix(&result.report);
            finish(&args, &trajectories, &result, |t| {
                Ok(evaluate_pcc(&pcc, &args.split, t).map(|r| (r.count, r.accuracy))?)
            })?;
        }
        Component::Oem => {
            let oem = Oem::load(run)
                .with_context(|| format!("loading the OEM of run {}", run.display()))?;
            let result = evaluate_oem(&oem, &args.split, &trajectories)?;
            println!(
                "OEM on {} ({}): {} subtasks (ground-truth cuts), {} left out (target outside the vocabulary)",
                args.split, data.source, result.count, result.left_out
            );
            print_table(
                &["metric", "value"],
                &[vec!["target-class accuracy".into(), pct(result.accuracy)]],
            );
            print_classes(&result.report, 10);
            println!("\nmost frequent confusions (truth -> predicted)");
            let rows: Vec<Vec<String>> = result
                .report
                .top_confusions
                .iter()
                .take(args.show)
                .map(|c| vec![c.truth.clone(), c.predicted.clone(), c.count.to_string()])
                .collect();
            print_table(&["truth", "predicted", "count"], &rows);
            finish(&args, &trajectories, &result, |t| {
                Ok(evaluate_oem(&oem, &args.split, t).map(|r| (r.count, r.accuracy))?)
            })?;
        }
    }
    Ok(())
}

/// The common end of `eval-*`: the per-floor-plan table when asked for, then the JSON report
/// (with `by_scene` rows when there are any).
fn finish(
    args: &EvalArgs,
    trajectories: &[Trajectory],
    result: &impl serde::Serialize,
    score: impl Fn(&[Trajectory]) -> anyhow::Result<(usize, f64)>,
) -> anyhow::Result<()> {
    let by_scene = if args.by_scene {
        per_scene(trajectories, score)?
    } else {
        Vec::new()
    };
    if let Some(path) = &args.json {
        write_json(path, &with_scenes(serde_json::to_value(result)?, &by_scene))?;
    }
    Ok(())
}

/// Scores each floor plan alone and prints the table; returns (scene, count, accuracy) rows.
fn per_scene(
    trajectories: &[Trajectory],
    score: impl Fn(&[Trajectory]) -> anyhow::Result<(usize, f64)>,
) -> anyhow::Result<Vec<(i64, usize, f64)>> {
    let scenes: std::collections::BTreeSet<i64> =
        trajectories.iter().map(|t| t.scene.scene_num).collect();
    let mut rows = Vec::new();
    for scene in scenes {
        let subset: Vec<Trajectory> = trajectories
            .iter()
            .filter(|t| t.scene.scene_num == scene)
            .cloned()
            .collect();
        let (count, accuracy) = score(&subset)?;
        rows.push((scene, count, accuracy));
    }
    println!("\nper floor plan");
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|(s, n, a)| vec![format!("FloorPlan{s}"), n.to_string(), pct(*a)])
        .collect();
    print_table(&["floor plan", "count", "accuracy"], &table);
    Ok(rows)
}

/// The report as JSON, with `by_scene` rows added when there are any.
fn with_scenes(mut report: serde_json::Value, rows: &[(i64, usize, f64)]) -> serde_json::Value {
    if !rows.is_empty() {
        report["by_scene"] = rows
            .iter()
            .map(|(s, n, a)| json!({"scene": s, "count": n, "accuracy": a}))
            .collect();
    }
    report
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
