//! Curves against epoch (hacr-model.md §15): the seven interaction policies' subgoal SR after
//! each of their epochs (the paper's Fig. 6, a plateau by about two epochs) and the whole
//! agent's task SR after each of the master's epochs (Fig. 4a, the hierarchical agent's
//! convergence). The full agent is trained as the quickstart trains it; the master and the
//! policies are trained once more with each finished epoch's checkpoint kept
//! (`hacr_episodes::snapshots`; training is deterministic, so the last epoch is the full
//! agent's level), and every kept epoch is scored: the policies by ALFRED's subgoal protocol
//! (expert prefix, then the policy, the subgoal's own instances as masks), the agent
//! closed-loop with that epoch's master and the full agent's other levels. Every score is kept
//! on disk, so a rerun reuses it and a killed run resumes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::json;

use hacr_episodes::policies::{eval_subgoals, Masking, SubgoalEvalOptions};
use hacr_episodes::policy_jobs::{EncoderRecord, RunPolicies};
use hacr_episodes::snapshots::epoch_run;
use hacr_episodes::{Progress, Source};
use hacr_mask_rcnn_adapter::OracleMasker;
use hacr_types::{SubgoalKind, Table};

use crate::quickstart::{
    evaluate_agent, master_training, policy_training, quickstart_agent, train_agent,
    train_master_level, train_policy_level,
};
use crate::QuickstartConfig;
use hacr_orchestrator::{LevelRuns, OrchestratorError};

/// What a curve run trains and scores.
#[derive(Debug, Clone)]
pub struct CurveJob {
    /// The run folder: `RUN/full` the full agent, `RUN/master-epochs/epoch-<n>` and
    /// `RUN/policy-epochs/epoch-<n>` the kept epochs, `RUN/task-curve` and
    /// `RUN/subgoal-curve` the curves (`epochs.json` and `curves.svg`).
    pub run: PathBuf,
    /// The full agent's sizes and seed (its epochs are the curves' length).
    pub base: QuickstartConfig,
}

/// The whole agent after one of the master's epochs.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TaskPoint {
    /// The master's epoch, from 1.
    pub epoch: usize,
    /// Success rate.
    pub sr: f64,
    /// Goal-condition rate.
    pub gc: f64,
    /// Episodes scored.
    pub episodes: usize,
}

/// The interaction policies after one of their epochs.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SubgoalPoint {
    /// The policies' epoch, from 1.
    pub epoch: usize,
    /// Subgoal SR per subgoal type.
    pub per_type: BTreeMap<String, f64>,
    /// Invocations evaluated per subgoal type.
    pub evals: BTreeMap<String, usize>,
    /// The mean of the types' SR.
    pub mean_sr: f64,
}

/// What a curve run found.
#[derive(Debug, Clone, Serialize)]
pub struct CurveReport {
    /// The full agent's sizes.
    pub base: QuickstartConfig,
    /// Task SR per master epoch.
    pub task: Vec<TaskPoint>,
    /// Subgoal SR per policy epoch.
    pub subgoal: Vec<SubgoalPoint>,
    /// The first master epoch whose SR is within one point of the best (the paper: about
    /// epoch 25 of the full-size master).
    pub task_plateau: Option<usize>,
    /// The first policy epoch whose mean subgoal SR is within one point of the best (the
    /// paper: about two epochs).
    pub subgoal_plateau: Option<usize>,
    /// The charts written.
    pub charts: Vec<PathBuf>,
}

/// The first of `values` (epochs from 1) within one point (0.01) of their best.
pub fn plateau(values: &[f64]) -> Option<usize> {
    let best = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    values.iter().position(|&v| v >= best - 0.01).map(|i| i + 1)
}

impl CurveReport {
    /// The human tables: task SR per master epoch, then subgoal SR per policy epoch.
    pub fn tables(&self) -> (Table, Table) {
        let mut task = Table::new(&["master epoch", "SR", "GC", "episodes"]);
        for p in &self.task {
            task.row(vec![
                p.epoch.to_string(),
                format!("{:.2}", 100.0 * p.sr),
                format!("{:.2}", 100.0 * p.gc),
                p.episodes.to_string(),
            ]);
        }
        let types: Vec<String> = self
            .subgoal
            .first()
            .map(|p| p.per_type.keys().cloned().collect())
            .unwrap_or_default();
        let mut header = vec!["policy epoch".to_string()];
        header.extend(types.iter().cloned());
        header.push("mean".into());
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        let mut subgoal = Table::new(&header);
        for p in &self.subgoal {
            let mut row = vec![p.epoch.to_string()];
            row.extend(
                types
                    .iter()
                    .map(|t| format!("{:.2}", 100.0 * p.per_type.get(t).copied().unwrap_or(0.0))),
            );
            row.push(format!("{:.2}", 100.0 * p.mean_sr));
            subgoal.row(row);
        }
        (task, subgoal)
    }
}

impl CurveReport {
    /// What `curves` prints: both tables, the plateaus beside the paper's, and the charts.
    pub fn summary(&self) -> String {
        let (task, subgoal) = self.tables();
        let epoch = |e: Option<usize>| e.map_or("-".to_string(), |e| e.to_string());
        let mut out = format!(
            "Task SR against the master's epoch (Fig. 4a):\n{task}\nSubgoal SR against the policies' epoch (Fig. 6; expert prefix, then the policy):\n{subgoal}\nplateau (first epoch within one point of the best): master {} (paper, full size: about epoch 25), policies {} (paper: about 2)\n",
            epoch(self.task_plateau),
            epoch(self.subgoal_plateau)
        );
        self.charts
            .iter()
            .for_each(|c| out += &format!("chart: {}\n", c.display()));
        out
    }
}

/// The file under a curve run that records the full agent's sizes.
pub const CURVES_META_FILE: &str = "curves.meta.json";

fn write_error(path: &Path) -> impl Fn(String) -> OrchestratorError + '_ {
    move |message| OrchestratorError::Episodes {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads the point kept at `path`, if it is there.
fn kept<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, OrchestratorError> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path).map_err(|e| write_error(path)(e.to_string()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| write_error(path)(format!("a kept curve point: {e}")))
}

/// Writes `value` to `path` through a temporary name.
fn keep(path: &Path, value: &impl Serialize) -> Result<(), OrchestratorError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value).expect("points serialise");
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| write_error(path)(e.to_string()))
}

/// Writes one curve's `epochs.json` (the format `hacr_nn::curves` draws, one panel per
/// figure) into `dir` and draws it.
fn chart(
    dir: &Path,
    epochs: Vec<serde_json::Map<String, serde_json::Value>>,
) -> Result<Option<PathBuf>, OrchestratorError> {
    std::fs::create_dir_all(dir).map_err(|e| write_error(dir)(e.to_string()))?;
    keep(
        &dir.join(hacr_nn::curves::EPOCHS_FILE),
        &json!({ "epochs": epochs }),
    )?;
    hacr_nn::curves::write_curves(dir).map_err(|e| write_error(dir)(e.to_string()))
}

/// The master trained once more with each epoch kept, and the whole agent (the other levels
/// from `full`) scored with each: a kept point is not scored again.
fn task_curve(
    job: &CurveJob,
    config: &QuickstartConfig,
    full: &Path,
    encoder: &EncoderRecord,
    progress: &dyn Progress,
) -> Result<Vec<TaskPoint>, OrchestratorError> {
    let master_epochs = job.run.join("master-epochs");
    let mut master = master_training(config, encoder.clone());
    master.snapshots = Some(master_epochs.clone());
    train_master_level(&job.run.join("master-curve"), config, &master, progress)?;
    let agent = quickstart_agent(config);
    let mut task = Vec::new();
    for epoch in 1..=config.master_epochs {
        let path = job.run.join(format!("task-epoch-{epoch}.json"));
        let point = match kept::<TaskPoint>(&path)? {
            Some(p) => p,
            None => {
                let runs = LevelRuns {
                    master: Some(epoch_run(&master_epochs, epoch)),
                    ..LevelRuns::all_in(full)
                };
                let dir = job.run.join(format!("eval-master-epoch-{epoch}"));
                let (outcome, _) = evaluate_agent(&runs, None, &agent, config, &dir, progress)?;
                let r = &outcome.report.overall;
                let p = TaskPoint {
                    epoch,
                    sr: r.sr,
                    gc: r.gc,
                    episodes: r.episodes,
                };
                keep(&path, &p)?;
                p
            }
        };
        task.push(point);
    }

    Ok(task)
}

/// The policies trained once more with each epoch kept, and ALFRED's subgoal protocol on each
/// (expert prefix, then the policy, target masks): a kept point is not scored again.
fn subgoal_curve(
    job: &CurveJob,
    config: &QuickstartConfig,
    encoder: EncoderRecord,
    progress: &dyn Progress,
) -> Result<Vec<SubgoalPoint>, OrchestratorError> {
    let policy_epochs = job.run.join("policy-epochs");
    let mut policies = policy_training(config, encoder);
    policies.snapshots = Some(policy_epochs.clone());
    train_policy_level(&job.run.join("policies-curve"), config, &policies, progress)?;
    let eval_source = Source::procedural(config.eval_series());
    let episodes: Vec<usize> = (0..config.eval_episodes).collect();
    let options = SubgoalEvalOptions {
        kinds: SubgoalKind::INTERACTIONS.to_vec(),
        max_failures: 10,
        annotations: None,
        reading: hacr_alfred::Reading::Subtasks,
        start: hacr_episodes::perturb::Start::Expert,
    };
    let mut subgoal = Vec::new();
    for epoch in 1..=config.policy_epochs {
        let path = job.run.join(format!("subgoal-epoch-{epoch}.json"));
        let point = match kept::<SubgoalPoint>(&path)? {
            Some(p) => p,
            None => {
                let run = epoch_run(&policy_epochs, epoch);
                let loaded = RunPolicies::load(&run, &SubgoalKind::INTERACTIONS, false, None)
                    .map_err(|e| OrchestratorError::Level {
                        path: run.clone(),
                        message: format!("the policies of epoch {epoch}: {e}"),
                    })?;
                let factory = loaded.factory();
                let report = eval_subgoals(
                    &eval_source,
                    &episodes,
                    &options,
                    &factory,
                    &Masking::<OracleMasker>::Target,
                    "target",
                    progress,
                )?;
                let p = SubgoalPoint {
                    epoch,
                    per_type: report
                        .per_type
                        .iter()
                        .map(|(k, f)| (k.clone(), f.sr))
                        .collect(),
                    evals: report
                        .per_type
                        .iter()
                        .map(|(k, f)| (k.clone(), f.evals))
                        .collect(),
                    mean_sr: report.mean_sr,
                };
                keep(&path, &p)?;
                p
            }
        };
        subgoal.push(point);
    }

    Ok(subgoal)
}

/// Draws the task curve and the subgoal curve into `run/task-curve` and `run/subgoal-curve`.
fn curve_charts(
    run: &Path,
    task: &[TaskPoint],
    subgoal: &[SubgoalPoint],
) -> Result<Vec<PathBuf>, OrchestratorError> {
    let mut charts = Vec::new();
    let task_records = task
        .iter()
        .map(|p| {
            let mut m = serde_json::Map::new();
            m.insert("epoch".into(), json!(p.epoch));
            m.insert("task SR".into(), json!(p.sr));
            m.insert("task GC".into(), json!(p.gc));
            m
        })
        .collect();
    charts.extend(chart(&run.join("task-curve"), task_records)?);
    let subgoal_records = subgoal
        .iter()
        .map(|p| {
            let mut m = serde_json::Map::new();
            m.insert("epoch".into(), json!(p.epoch));
            for (kind, sr) in &p.per_type {
                m.insert(format!("{kind} SR"), json!(sr));
            }
            m.insert("mean SR".into(), json!(p.mean_sr));
            m
        })
        .collect();
    charts.extend(chart(&run.join("subgoal-curve"), subgoal_records)?);
    Ok(charts)
}

/// Trains what is missing, scores every kept epoch that has no score yet, and draws both
/// curves.
pub fn epoch_curves(
    job: &CurveJob,
    progress: &dyn Progress,
) -> Result<CurveReport, OrchestratorError> {
    crate::ablations::check_base(&job.run, &job.base, CURVES_META_FILE)?;
    let config = QuickstartConfig {
        resume: true,
        masker_epochs: 0,
        ..job.base.clone()
    };
    let full = job.run.join("full");
    train_agent(&full, &config, false, progress)?;
    let encoder = EncoderRecord::compact(&full)?;

    let task = task_curve(job, &config, &full, &encoder, progress)?;
    let subgoal = subgoal_curve(job, &config, encoder, progress)?;
    let charts = curve_charts(&job.run, &task, &subgoal)?;
    Ok(CurveReport {
        base: QuickstartConfig {
            masker_epochs: 0,
            ..job.base.clone()
        },
        task_plateau: plateau(&task.iter().map(|p| p.sr).collect::<Vec<_>>()),
        subgoal_plateau: plateau(&subgoal.iter().map(|p| p.mean_sr).collect::<Vec<_>>()),
        task,
        subgoal,
        charts,
    })
}
