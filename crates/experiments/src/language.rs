//! The language levels trained and scored alone (`cargo xtask train-pcc`, `train-oem`,
//! `eval-pcc`, `eval-oem`): one training path for both, its progress reported per epoch, and
//! the tables of both levels' scores (per class, confusions, per floor plan).

use std::collections::BTreeMap;
use std::path::Path;

use hacr_alfred::{scores_by_scene, SceneScore, Trajectory};
use hacr_episodes::Progress;
use hacr_language::{LstmKernel, ModelSizes, TrainConfig};
use hacr_master_policy::{evaluate_oem, train_oem, Oem, OemConfig};
use hacr_orchestrator::OrchestratorError;
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use hacr_types::{percent, Table};
use serde_json::{json, Value};

/// A language level to train, with its sizes and training settings.
#[derive(Debug, Clone)]
pub enum LanguageLevel {
    /// The policy composition controller, into `RUN/pcc`.
    Pcc(PccConfig),
    /// The object encoding module, into `RUN/oem`.
    Oem(OemConfig),
}

/// Changes to a language preset's sizes and training settings (`None` keeps the preset's).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LanguageOverrides {
    /// Passes over the training set.
    pub epochs: Option<usize>,
    /// Texts per optimizer step.
    pub batch: Option<usize>,
    /// Adam's starting learning rate.
    pub lr: Option<f64>,
    /// LSTM hidden size per direction.
    pub hidden: Option<usize>,
    /// Word dropout, in [0, 1).
    pub word_dropout: Option<f64>,
    /// The recurrence kernel.
    pub kernel: LstmKernel,
    /// Seed of the initialisation and the batch order.
    pub seed: u64,
}

impl LanguageOverrides {
    fn apply(
        &self,
        sizes: &mut ModelSizes,
        train: &mut TrainConfig,
    ) -> Result<(), OrchestratorError> {
        train.epochs = self.epochs.unwrap_or(train.epochs);
        train.batch_size = self.batch.unwrap_or(train.batch_size);
        train.adam.lr = self.lr.unwrap_or(train.adam.lr);
        sizes.hidden = self.hidden.unwrap_or(sizes.hidden);
        if let Some(p) = self.word_dropout {
            if !(0.0..1.0).contains(&p) {
                let message = format!("--word-dropout must be in [0, 1), got {p}");
                return Err(OrchestratorError::Config(message));
            }
            train.word_dropout = p;
        }
        (sizes.kernel, train.seed) = (self.kernel, self.seed);
        Ok(())
    }
}

impl LanguageLevel {
    /// The level of `kind` at the sizes and training settings of `preset` (`paper`, `standard`
    /// or `fast`), with `overrides`.
    pub fn preset(
        kind: LanguageKind,
        preset: &str,
        overrides: &LanguageOverrides,
    ) -> Result<LanguageLevel, OrchestratorError> {
        let (pcc, oem) = match preset {
            "paper" => (PccConfig::paper(), OemConfig::paper()),
            "standard" => (PccConfig::standard(), OemConfig::standard()),
            "fast" => (PccConfig::fast(), OemConfig::fast()),
            other => {
                let message = format!("unknown preset {other:?}: give paper, standard or fast");
                return Err(OrchestratorError::Config(message));
            }
        };
        Ok(match kind {
            LanguageKind::Pcc => {
                let PccConfig {
                    mut sizes,
                    mut train,
                } = pcc;
                overrides.apply(&mut sizes, &mut train)?;
                LanguageLevel::Pcc(PccConfig { sizes, train })
            }
            LanguageKind::Oem => {
                let OemConfig {
                    mut sizes,
                    mut train,
                } = oem;
                overrides.apply(&mut sizes, &mut train)?;
                LanguageLevel::Oem(OemConfig { sizes, train })
            }
        })
    }

    /// The component's name and folder: `pcc` or `oem`.
    pub fn name(&self) -> &'static str {
        match self {
            LanguageLevel::Pcc(_) => "pcc",
            LanguageLevel::Oem(_) => "oem",
        }
    }

    fn parts(&self) -> (&ModelSizes, &TrainConfig) {
        match self {
            LanguageLevel::Pcc(c) => (&c.sizes, &c.train),
            LanguageLevel::Oem(c) => (&c.sizes, &c.train),
        }
    }

    /// The line a training opens with: the data, the preset's sizes and the settings.
    pub fn describe(
        &self,
        trajectories: usize,
        root: &str,
        preset: &str,
        threads: usize,
    ) -> String {
        let (sizes, train) = self.parts();
        format!(
            "training {} on {trajectories} trajectories of {root} ({preset} preset: embedding {}, hidden {}, head {:?}; {} epochs, batch {}, lr {}, seed {}; {threads} threads)",
            self.name(), sizes.embedding, sizes.hidden, sizes.head_hidden, train.epochs, train.batch_size, train.adam.lr, train.seed
        )
    }

    /// `{"component", "sizes", "train"}`.
    pub fn to_json(&self) -> Value {
        let (sizes, train) = self.parts();
        json!({"component": self.name(), "sizes": sizes, "train": train})
    }

    /// What `train-pcc` and `train-oem` write as JSON: [`LanguageLevel::to_json`] with the
    /// training's `outcome`.
    pub fn report_json(&self, trained: &LanguageTrained) -> Value {
        let mut json = self.to_json();
        json["outcome"] = trained.outcome.clone();
        json
    }
}

/// What a language level's manifest records of its data: the root, the split, the
/// trajectories, the floor plans left out and the preset.
pub fn language_data(
    root: &str,
    trajectories: usize,
    excluded_scenes: &[i64],
    preset: &str,
) -> BTreeMap<String, Value> {
    BTreeMap::from([
        ("root".to_string(), json!(root)),
        ("split".to_string(), json!("train")),
        ("trajectories".to_string(), json!(trajectories)),
        ("excluded_scenes".to_string(), json!(excluded_scenes)),
        ("preset".to_string(), json!(preset)),
    ])
}

/// What a language level's training did.
#[derive(Debug, Clone)]
pub struct LanguageTrained {
    /// One row per epoch: loss, training accuracy, learning rate, seconds, texts per second.
    pub table: Table,
    /// Training texts.
    pub examples: usize,
    /// Words in the vocabulary.
    pub vocab_size: usize,
    /// Seconds of the whole run.
    pub wall_seconds: f64,
    /// Training texts per second.
    pub texts_per_second: f64,
    /// Epochs read back from disk instead of trained.
    pub resumed_epochs: usize,
    /// The training outcome as JSON.
    pub outcome: Value,
}

fn failed(what: &str, run: &Path) -> impl Fn(&dyn std::fmt::Display) -> OrchestratorError {
    let (what, path) = (what.to_string(), run.to_path_buf());
    move |e| OrchestratorError::Level {
        path: path.clone(),
        message: format!("{what}: {e}"),
    }
}

impl LanguageTrained {
    /// What `train-pcc` and `train-oem` print for the level `name` in `run`: the epochs'
    /// table, the texts, vocabulary, time and throughput, and the checkpoint.
    pub fn summary(&self, name: &str, run: &Path) -> String {
        let resumed = match self.resumed_epochs {
            0 => String::new(),
            n => format!(" ({n} epoch(s) resumed from disk)"),
        };
        format!(
            "{}\n{name}: {} training texts, vocabulary {}, wall time {:.1} s, throughput {:.0} texts/s{resumed}\ncheckpoint: {}\n",
            self.table,
            self.examples,
            self.vocab_size,
            self.wall_seconds,
            self.texts_per_second,
            run.join(name).display()
        )
    }
}

/// Trains `level` on `trajectories` into `run` (continuing its finished epochs with `resume`),
/// one progress phase per epoch with the loss beside it.
pub fn train_language(
    level: &LanguageLevel,
    trajectories: &[Trajectory],
    run: &Path,
    (resume, training_data): (bool, BTreeMap<String, Value>),
    progress: &dyn Progress,
) -> Result<LanguageTrained, OrchestratorError> {
    let (mut epoch, mut done) = (None, 0);
    let mut tick = |(e, step, steps, loss): (usize, usize, usize, f32), epochs: usize| {
        if epoch != Some(e) {
            (epoch, done) = (Some(e), 0);
            progress.phase(&format!("epoch {e}/{epochs}"), steps as u64);
        }
        if step.is_multiple_of(50) || step == steps {
            progress.message(&format!("epoch {e}/{epochs} loss {loss:.4}"));
        }
        progress.advance(step.saturating_sub(done) as u64);
        done = step;
    };
    let outcome = match level {
        LanguageLevel::Pcc(config) => {
            let n = config.train.epochs;
            train_pcc(trajectories, config, run, resume, training_data, &mut |p| {
                tick((p.epoch, p.step, p.steps, p.loss), n)
            })
            .map_err(|e| failed("training the PCC", run)(&e))?
        }
        LanguageLevel::Oem(config) => {
            let n = config.train.epochs;
            train_oem(trajectories, config, run, resume, training_data, &mut |p| {
                tick((p.epoch, p.step, p.steps, p.loss), n)
            })
            .map_err(|e| failed("training the OEM", run)(&e))?
        }
    };
    let mut table = Table::new(&["epoch", "loss", "train acc", "lr", "seconds", "texts/s"]);
    for e in &outcome.epochs {
        table.row([
            e.epoch.to_string(),
            format!("{:.4}", e.loss),
            percent(e.train_accuracy),
            format!("{:.0e}", e.lr),
            format!("{:.0}", e.seconds),
            format!("{:.0}", e.texts_per_second),
        ]);
    }
    Ok(LanguageTrained {
        table,
        examples: outcome.examples,
        vocab_size: outcome.vocab_size,
        wall_seconds: outcome.wall_seconds,
        texts_per_second: outcome.texts_per_second,
        resumed_epochs: outcome.resumed_epochs,
        outcome: serde_json::to_value(&outcome).map_err(|e| failed("the outcome", run)(&e))?,
    })
}

/// Which language level a score is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LanguageKind {
    /// The policy composition controller (`RUN/pcc`).
    Pcc,
    /// The object encoding module (`RUN/oem`).
    Oem,
}

/// A language level's scores on a split.
#[derive(Debug, Clone)]
pub struct LanguageScores {
    /// What was scored, in words (`5570 instructions, 820 annotations`).
    pub counted: String,
    /// The tables, each with its heading (empty for the first).
    pub tables: Vec<(String, Table)>,
    /// The evaluation as JSON (with `by_scene` when asked).
    pub json: Value,
}

impl LanguageScores {
    /// What `eval-pcc` and `eval-oem` print: `title` (the level, the split, the root) with what
    /// was counted, then every table under its heading.
    pub fn summary(&self, title: &str) -> String {
        let mut out = format!("{title}: {}\n", self.counted);
        for (i, (heading, table)) in self.tables.iter().enumerate() {
            out += &match (i, heading.is_empty()) {
                (0, _) => format!("{table}"),
                (_, true) => format!("\n{table}"),
                (_, false) => format!("\n{heading}\n{table}"),
            };
        }
        out
    }
}

/// One row per class with at least `min_support` examples: support, predictions, precision and
/// recall.
fn class_table<'a>(classes: impl Iterator<Item = (&'a str, usize, usize, f64, f64)>) -> Table {
    let mut table = Table::new(&["class", "support", "predicted", "precision", "recall"]);
    for (name, support, predicted, precision, recall) in classes {
        let counts = [name.to_string(), support.to_string(), predicted.to_string()];
        table.row(
            counts
                .into_iter()
                .chain([percent(precision), percent(recall)]),
        );
    }
    table
}

/// A table of one metric per row.
fn metric_table(rows: &[(&str, f64)]) -> Table {
    let mut table = Table::new(&["metric", "value"]);
    rows.iter()
        .for_each(|(m, v)| table.row([m.to_string(), percent(*v)]));
    table
}

/// The floor plans scored alone.
fn scene_table(rows: &[SceneScore]) -> Table {
    let mut table = Table::new(&["floor plan", "count", "accuracy"]);
    for r in rows {
        let scene = format!("FloorPlan{}", r.scene);
        table.row([scene, r.count.to_string(), percent(r.accuracy)]);
    }
    table
}

/// The PCC's tables: its two accuracies, its classes and its confusion matrix.
fn pcc_tables(r: &hacr_pcc::PccEvaluation) -> Vec<(String, Table)> {
    let classes = r.report.classes.iter();
    let short: Vec<String> = (r.report.confusion_classes.iter())
        .map(|c| c.replace("Object", "").replace("Location", ""))
        .collect();
    let mut matrix = Table::new(&[&[String::new()], short.as_slice()].concat());
    for (row, name) in r.report.confusion.iter().zip(&short) {
        matrix.row(std::iter::once(name.clone()).chain(row.iter().map(usize::to_string)));
    }
    let accuracies = [
        ("instruction accuracy", r.accuracy),
        ("exact-plan accuracy", r.exact_plan_accuracy),
    ];
    vec![
        (String::new(), metric_table(&accuracies)),
        (
            String::new(),
            class_table(classes.map(|c| {
                (
                    c.name.as_str(),
                    c.support,
                    c.predicted,
                    c.precision,
                    c.recall,
                )
            })),
        ),
        (
            "confusion matrix (rows: truth, columns: predicted)".into(),
            matrix,
        ),
    ]
}

/// The OEM's tables: its accuracy, its classes with at least 10 examples, its `show` most
/// frequent confusions.
fn oem_tables(r: &hacr_master_policy::OemEvaluation, show: usize) -> Vec<(String, Table)> {
    let classes = r.report.classes.iter().filter(|c| c.support >= 10);
    let mut confusions = Table::new(&["truth", "predicted", "count"]);
    for c in r.report.top_confusions.iter().take(show) {
        confusions.row([c.truth.clone(), c.predicted.clone(), c.count.to_string()]);
    }
    vec![
        (
            String::new(),
            metric_table(&[("target-class accuracy", r.accuracy)]),
        ),
        (
            "classes with at least 10 examples (all are in the JSON)".into(),
            class_table(classes.map(|c| {
                (
                    c.name.as_str(),
                    c.support,
                    c.predicted,
                    c.precision,
                    c.recall,
                )
            })),
        ),
        (
            "most frequent confusions (truth -> predicted)".into(),
            confusions,
        ),
    ]
}

/// Scores the level of `kind` in `run` on `trajectories` of `split`; with `by_scene`, each
/// floor plan alone too (a table, and `by_scene` in the JSON). The OEM shows its `show` most
/// frequent confusions.
pub fn score_language(
    kind: LanguageKind,
    run: &Path,
    (split, trajectories): (&str, &[Trajectory]),
    by_scene: bool,
    show: usize,
) -> Result<LanguageScores, OrchestratorError> {
    let json = |v: Result<Value, serde_json::Error>| v.map_err(|e| failed("the scores", run)(&e));
    let (counted, mut tables, mut value, by_scene) = match kind {
        LanguageKind::Pcc => {
            let pcc = Pcc::load(run).map_err(|e| failed("loading the PCC", run)(&e))?;
            let score = |t: &[Trajectory]| evaluate_pcc(&pcc, split, t);
            let r = score(trajectories).map_err(|e| failed("scoring the PCC", run)(&e))?;
            let rows = match by_scene {
                true => scores_by_scene(trajectories, |t| score(t).map(|r| (r.count, r.accuracy)))
                    .map_err(|e| failed("scoring the PCC", run)(&e))?,
                false => Vec::new(),
            };
            let counted = format!("{} instructions, {} annotations", r.count, r.annotations);
            (
                counted,
                pcc_tables(&r),
                json(serde_json::to_value(&r))?,
                rows,
            )
        }
        LanguageKind::Oem => {
            let oem = Oem::load(run).map_err(|e| failed("loading the OEM", run)(&e))?;
            let score = |t: &[Trajectory]| evaluate_oem(&oem, split, t);
            let r = score(trajectories).map_err(|e| failed("scoring the OEM", run)(&e))?;
            let rows = match by_scene {
                true => scores_by_scene(trajectories, |t| score(t).map(|r| (r.count, r.accuracy)))
                    .map_err(|e| failed("scoring the OEM", run)(&e))?,
                false => Vec::new(),
            };
            let counted = format!(
                "{} subtasks (ground-truth cuts), {} left out (target outside the vocabulary)",
                r.count, r.left_out
            );
            (
                counted,
                oem_tables(&r, show),
                json(serde_json::to_value(&r))?,
                rows,
            )
        }
    };
    if !by_scene.is_empty() {
        tables.push(("per floor plan".into(), scene_table(&by_scene)));
        value["by_scene"] = json(serde_json::to_value(&by_scene))?;
    }
    Ok(LanguageScores {
        counted,
        tables,
        json: value,
    })
}
