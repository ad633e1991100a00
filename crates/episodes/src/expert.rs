//! The experts themselves: how faithfully ALFRED's recorded experts replay in the rebuilt floor
//! plans, how the expert planner does in procedural episodes, and procedural episodes written as
//! an ALFRED root.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use hacr_sim::{
    export_episode, goal_progress, procedural_episode, run_expert, write_episodes, EpisodeResult,
    Metrics, Replicas,
};
use hacr_types::{percent, Table, TaskType};

use crate::{EpisodeError, Progress};

/// Replayed episodes, goal-satisfied ones, interactions and hits.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ReplayTally {
    /// Episodes replayed.
    pub episodes: usize,
    /// Episodes ending with every goal condition met.
    pub satisfied: usize,
    /// Recorded interactions.
    pub interactions: usize,
    /// Interactions whose target was found and whose action succeeded.
    pub hits: usize,
}

impl ReplayTally {
    fn add(&mut self, r: &hacr_sim::Replay) {
        self.episodes += 1;
        self.satisfied += usize::from(r.goal_satisfied());
        self.interactions += r.interactions;
        self.hits += r.hits;
    }

    /// The share of episodes ending with every goal condition met.
    pub fn goal_satisfied_rate(&self) -> f64 {
        share(self.satisfied, self.episodes)
    }

    /// The share of interactions that hit.
    pub fn interaction_hit_rate(&self) -> f64 {
        share(self.hits, self.interactions)
    }
}

fn share(a: usize, b: usize) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// One step of a replay that did not do what the expert's did, or an episode whose goal is not
/// met after a clean replay (`action` is then `end`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReplayFailureRecord {
    /// The trajectory's task id.
    pub task_id: String,
    /// Its key.
    pub key: String,
    /// The step.
    pub step: usize,
    /// ALFRED's name of the recorded action.
    pub action: String,
    /// Why, in words.
    pub reason: String,
}

/// How a split's recorded experts replay in their rebuilt floor plans.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    /// The split replayed.
    pub split: String,
    /// Every episode.
    pub total: ReplayTally,
    /// By ALFRED's task type name.
    pub per_type: BTreeMap<String, ReplayTally>,
    /// Every failed step, in order.
    pub failures: Vec<ReplayFailureRecord>,
    /// Failed steps by reason, object ids left out.
    pub reasons: BTreeMap<String, usize>,
    /// Floor plans rebuilt.
    pub floor_plans: usize,
    /// Where their free cells come from ([`Replicas::free_cells_line`]).
    pub free_cells: String,
    /// Splits they were rebuilt from.
    pub splits: usize,
    /// Seconds the replays took.
    pub wall_s: f64,
}

impl ReplayReport {
    /// The goal-satisfied and hit rates per task type and overall.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "task type",
            "episodes",
            "goal satisfied",
            "interactions hit",
        ]);
        let rows = self.per_type.iter().map(|(n, t)| (n.as_str(), t));
        for (name, t) in rows.chain([("all", &self.total)]) {
            let rates = [t.goal_satisfied_rate(), t.interaction_hit_rate()].map(percent);
            table.row(
                [
                    vec![name.to_string(), t.episodes.to_string()],
                    rates.to_vec(),
                ]
                .concat(),
            );
        }
        table
    }

    /// What `replay` prints: the figures per task type, the failed steps by reason and the
    /// first `show` of them, and the interactions.
    pub fn summary(&self, show: usize) -> String {
        let t = &self.total;
        let mut out = format!(
            "replay of {} ({} episodes, {} floor plans from {} split(s))\n{}\n{}",
            self.split,
            t.episodes,
            self.floor_plans,
            self.splits,
            self.free_cells,
            self.table()
        );
        if !self.reasons.is_empty() {
            out += &format!("\nfailed steps by reason:\n{}", self.reason_table());
            out += &format!("first {} failures:\n", show.min(self.failures.len()));
            for f in self.failures.iter().take(show) {
                out += &format!("  {} step {} {}: {}\n", f.key, f.step, f.action, f.reason);
            }
        }
        out + &format!("\n{} interactions, {} hit\n", t.interactions, t.hits)
    }

    /// The failed steps by reason, the most frequent first.
    pub fn reason_table(&self) -> Table {
        let mut by_count: Vec<_> = self.reasons.iter().collect();
        by_count.sort_by(|a, b| b.1.cmp(a.1));
        let mut table = Table::new(&["reason", "steps"]);
        for (reason, n) in by_count {
            table.row([reason.clone(), n.to_string()]);
        }
        table
    }

    /// The report as JSON: the figures overall and per task type, and every failure.
    pub fn to_json(&self) -> serde_json::Value {
        let figures = |t: &ReplayTally| {
            json!({
                "episodes": t.episodes,
                "goal_satisfied_rate": t.goal_satisfied_rate(),
                "interactions": t.interactions,
                "interaction_hit_rate": t.interaction_hit_rate(),
            })
        };
        let mut out = figures(&self.total);
        out["split"] = json!(self.split);
        out["per_task_type"] = self
            .per_type
            .iter()
            .map(|(n, t)| (n.clone(), figures(t)))
            .collect();
        out["failures"] = json!(self.failures);
        out["free_cells"] = json!(self.free_cells);
        out["wall_s"] = json!(self.wall_s);
        out
    }
}

impl ExpertReport {
    /// SR and GC per task type and overall.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&["task type", "episodes", "SR", "GC"]);
        let per_type = self.per_task_type();
        let overall = self.overall();
        let rows = per_type.iter().map(|(t, m)| (t.alfred_name(), m));
        for (name, m) in rows.chain([("all", &overall)]) {
            let rates = [m.success_rate, m.goal_condition_rate].map(percent);
            table.row(
                [
                    vec![name.to_string(), m.episodes.to_string()],
                    rates.to_vec(),
                ]
                .concat(),
            );
        }
        table
    }

    /// What `expert` prints for the series `seed`: the actions and time, SR and GC per task
    /// type, and the first 30 failures.
    pub fn summary(&self, seed: u64) -> String {
        let mut out = format!(
            "expert on {} procedural episodes (seed {seed}): {} actions, {:.1} s\n{}",
            self.results.len(),
            self.actions,
            self.wall_s,
            self.table()
        );
        if !self.failures.is_empty() {
            out += &format!("\nfailures ({}):\n", self.failures.len());
            for f in self.failures.iter().take(30) {
                out += &format!("  episode {} ({}): {}\n", f.episode, f.task_type, f.reason);
            }
        }
        out
    }

    /// The report as JSON: SR and GC overall and per task type, the failures, the actions.
    pub fn to_json(&self) -> serde_json::Value {
        let figures = |m: &Metrics| json!({"episodes": m.episodes, "success_rate": m.success_rate, "goal_condition_rate": m.goal_condition_rate});
        let mut out = figures(&self.overall());
        out["per_task_type"] = self
            .per_task_type()
            .iter()
            .map(|(t, m)| (t.alfred_name(), figures(m)))
            .collect();
        out["failures"] = json!(self.failures);
        out["actions"] = json!(self.actions);
        out["wall_s"] = json!(self.wall_s);
        out
    }
}

/// A failure reason without its object ids, for counting.
pub fn reason_kind(reason: &str) -> String {
    reason
        .split_whitespace()
        .map(|w| if w.contains('|') { "<id>" } else { w })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Replays `limit` trajectories (all without) of `split`, spread evenly over it (sorted by key),
/// in parallel and tallies them by task type, with every failed step and its reason.
pub fn replay_split(
    replicas: &Replicas,
    split: &str,
    limit: Option<usize>,
    progress: &dyn Progress,
) -> Result<ReplayReport, EpisodeError> {
    let started = Instant::now();
    let all = replicas.trajectories(split)?;
    let chosen = crate::spread_over(&(0..all.len()).collect::<Vec<_>>(), limit.unwrap_or(0));
    let trajectories: Vec<_> = chosen.into_iter().map(|k| &all[k]).collect();
    progress.phase(&format!("replaying {split}"), trajectories.len() as u64);
    let results: Vec<Option<hacr_sim::Replay>> = trajectories
        .par_iter()
        .map(|t| {
            let r = replicas
                .plan(t.scene.scene_num)
                .map(|plan| hacr_sim::replay(plan, t).0);
            progress.advance(1);
            r
        })
        .collect();
    let mut report = ReplayReport {
        split: split.to_string(),
        total: ReplayTally::default(),
        per_type: BTreeMap::new(),
        failures: Vec::new(),
        reasons: BTreeMap::new(),
        floor_plans: replicas.plan_count(),
        free_cells: replicas.free_cells_line(),
        splits: replicas.splits().count(),
        wall_s: 0.0,
    };
    for (t, r) in trajectories.iter().zip(&results) {
        let record = |step: usize, action: &str, reason: String| ReplayFailureRecord {
            task_id: t.task_id.clone(),
            key: t.key.clone(),
            step,
            action: action.to_string(),
            reason,
        };
        let Some(r) = r else {
            report
                .failures
                .push(record(0, "start", "no floor plan was rebuilt".into()));
            *report.reasons.entry("no floor plan".into()).or_default() += 1;
            continue;
        };
        report.total.add(r);
        let name = t.task_type.map_or("unknown", |k| k.alfred_name());
        report.per_type.entry(name.to_string()).or_default().add(r);
        for f in &r.failures {
            report
                .failures
                .push(record(f.step, f.action.alfred_name(), f.reason.clone()));
            *report.reasons.entry(reason_kind(&f.reason)).or_default() += 1;
        }
        if !r.goal_satisfied() && r.failures.is_empty() {
            let goal = r.goal.map_or("no task type".to_string(), |g| {
                format!("{} of {} goal conditions", g.satisfied, g.total)
            });
            let reason = format!("every step ran but only {goal} hold");
            report
                .failures
                .push(record(t.low_actions.len(), "end", reason));
            *report
                .reasons
                .entry("goal not met after a clean replay".into())
                .or_default() += 1;
        }
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}

/// Why one procedural episode did not end with every goal condition met.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ExpertFailure {
    /// The episode's index in the series.
    pub episode: usize,
    /// Its task type.
    pub task_type: String,
    /// Why, in words.
    pub reason: String,
}

/// The expert planner's own scores on a procedural series.
#[derive(Debug, Clone)]
pub struct ExpertReport {
    /// Every episode's outcome (an episode without a room, or whose expert failed, counts as a
    /// failure).
    pub results: Vec<EpisodeResult>,
    /// The episodes that did not succeed, and why.
    pub failures: Vec<ExpertFailure>,
    /// Actions the expert took.
    pub actions: usize,
    /// Seconds it took.
    pub wall_s: f64,
}

impl ExpertReport {
    /// SR, GC and the path-weighted figures over every episode.
    pub fn overall(&self) -> Metrics {
        Metrics::of(&self.results)
    }

    /// The same per task type.
    pub fn per_task_type(&self) -> BTreeMap<TaskType, Metrics> {
        Metrics::per_task_type(&self.results)
    }
}

/// Runs the expert planner on episodes `0..episodes` of the procedural series `seed` and scores
/// its trajectories by the goal conditions.
pub fn expert_series(seed: u64, episodes: usize, progress: &dyn Progress) -> ExpertReport {
    progress.phase("expert", episodes as u64);
    let started = Instant::now();
    let mut report = ExpertReport {
        results: Vec::new(),
        failures: Vec::new(),
        actions: 0,
        wall_s: 0.0,
    };
    for index in 0..episodes {
        progress.advance(1);
        let failure = |task_type: TaskType, reason: String| ExpertFailure {
            episode: index,
            task_type: task_type.alfred_name().to_string(),
            reason,
        };
        let Some(episode) = procedural_episode(seed, index) else {
            let task_type = TaskType::ALL[index % TaskType::ALL.len()];
            report
                .failures
                .push(failure(task_type, "no room could host the task".into()));
            report.results.push(EpisodeResult {
                task_type,
                satisfied: 0,
                total: 1,
                expert_steps: 0,
                steps: 0,
            });
            continue;
        };
        let mut world = episode.world.clone();
        let task_type = episode.task.task_type;
        let result = match run_expert(&mut world, &episode.task) {
            Ok(t) => {
                report.actions += t.actions.len();
                if !t.success {
                    let reason =
                        format!("goal conditions {}/{} after the plan", t.satisfied, t.total);
                    report.failures.push(failure(task_type, reason));
                }
                EpisodeResult {
                    task_type,
                    satisfied: t.satisfied,
                    total: t.total,
                    expert_steps: t.actions.len(),
                    steps: t.actions.len(),
                }
            }
            Err(e) => {
                let total = goal_progress(&world, task_type, &episode.task.params).total;
                let reason = format!("{e} (room {:?})", episode.room);
                report.failures.push(failure(task_type, reason));
                EpisodeResult {
                    task_type,
                    satisfied: 0,
                    total,
                    expert_steps: 1,
                    steps: 1,
                }
            }
        };
        report.results.push(result);
    }
    report.wall_s = started.elapsed().as_secs_f64();
    report
}

/// What writing a procedural ALFRED root did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeneratedRoot {
    /// Episodes written to `train`.
    pub train: usize,
    /// Episodes written to `valid_seen`.
    pub valid_seen: usize,
    /// The episodes left out, and why.
    pub skipped: Vec<String>,
}

impl GeneratedRoot {
    /// What `gen-procedural` prints: the episodes written under `out` and those left out.
    pub fn summary(&self, out: &Path) -> String {
        let (train, valid) = (self.train, self.valid_seen);
        let mut text = format!(
            "wrote {} episodes under {} ({train} train, {valid} valid_seen); {} skipped\n",
            train + valid,
            out.display(),
            self.skipped.len()
        );
        self.skipped
            .iter()
            .for_each(|s| text += &format!("  skipped {s}\n"));
        text
    }
}

/// Writes the expert's solved episodes `0..episodes` of the series `seed`, with `annotations`
/// annotations of template language each, as an ALFRED root under `out` (every tenth episode
/// in `valid_seen`); an episode the expert does not solve is left out and listed.
pub fn write_procedural_root(
    out: &Path,
    seed: u64,
    episodes: usize,
    annotations: usize,
    progress: &dyn Progress,
) -> Result<GeneratedRoot, EpisodeError> {
    if annotations == 0 {
        return Err(EpisodeError::Invalid(
            "--annotations must be at least 1".into(),
        ));
    }
    progress.phase("gen-procedural", episodes as u64);
    let mut exported = Vec::new();
    let mut skipped = Vec::new();
    for index in 0..episodes {
        progress.advance(1);
        let Some(episode) = procedural_episode(seed, index) else {
            skipped.push(format!("episode {index}: no room could host the task"));
            continue;
        };
        let mut world = episode.world.clone();
        match run_expert(&mut world, &episode.task) {
            Ok(t) if t.success => {
                exported.push(export_episode(&episode, &t, seed, index, annotations))
            }
            Ok(t) => skipped.push(format!(
                "episode {index}: goal conditions {}/{}",
                t.satisfied, t.total
            )),
            Err(e) => skipped.push(format!("episode {index}: {e}")),
        }
    }
    write_episodes(out, &exported).map_err(|e| EpisodeError::Write {
        path: out.to_path_buf(),
        message: e.to_string(),
    })?;
    let valid_seen = exported.iter().filter(|e| e.split == "valid_seen").count();
    Ok(GeneratedRoot {
        train: exported.len() - valid_seen,
        valid_seen,
        skipped,
    })
}
