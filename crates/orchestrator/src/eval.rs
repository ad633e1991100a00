//! Closed-loop evaluation: every annotation of every episode of a split run by the agent, each
//! finished episode appended to `episodes.jsonl` (so a killed evaluation resumes where it
//! stopped, and shards merge into exactly the result of one run), and ALFRED's figures over
//! all of them (P5: SR is successes over every episode, crashes included).

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use hacr_episodes::{Progress, Source, PROCEDURAL_ANNOTATIONS};
use hacr_sim::Metrics;
use hacr_types::{percent, Table, TaskType};

use crate::agent::{run_episode, Levels};
use crate::record::{EndReason, EpisodeRecord, FirstFailure};
use crate::truth::EpisodeTruth;
use crate::{AgentConfig, OrchestratorError};

/// The episodes file of an evaluation folder (of shard `k` of `n` when sharded).
pub fn episodes_file(dir: &Path, shard: Option<(usize, usize)>) -> PathBuf {
    match shard {
        None => dir.join("episodes.jsonl"),
        Some((k, n)) => dir.join(format!("episodes.shard-{k}-of-{n}.jsonl")),
    }
}

/// What an episodes file was run with, kept beside it (`<file stem>.meta.json`): a resumed
/// run and every merged shard must match it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalMeta {
    /// The split (`None` for procedural episodes).
    pub split: Option<String>,
    /// The procedural series (`None` for ALFRED's, and in files written before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series: Option<u64>,
    /// Episodes the whole evaluation asks for (all shards together).
    pub expected: usize,
    /// How the agent ran.
    pub config: AgentConfig,
}

impl EvalMeta {
    /// The settings of an evaluation of `expected` episodes of `source` run with `config`.
    pub fn of(source: &Source, expected: usize, config: &AgentConfig) -> EvalMeta {
        EvalMeta {
            split: source.split().map(str::to_string),
            series: source.series(),
            expected,
            config: config.clone(),
        }
    }

    /// Whether a file's settings `self` are those of `now`: a procedural file written before
    /// the series was kept is taken for the series of `now`, as it was then.
    pub fn same_as(&self, now: &EvalMeta) -> bool {
        let mut before = self.clone();
        if before.split.is_none() && before.series.is_none() {
            before.series = now.series;
        }
        before == *now
    }

    /// Which episodes these are, as [`Source::name`] says it; `None` for procedural episodes
    /// of a file that did not keep their series.
    pub fn episodes(&self) -> Option<String> {
        match (&self.split, self.series) {
            (Some(split), _) => Some(split.clone()),
            (None, Some(seed)) => Some(format!("procedural series {seed}")),
            (None, None) => None,
        }
    }
}

/// The metadata file beside an episodes file.
pub fn meta_file(episodes: &Path) -> PathBuf {
    episodes.with_extension("meta.json")
}

/// The metadata beside the episodes file `path`; `None` when there is none.
pub(crate) fn read_meta(path: &Path) -> Result<Option<EvalMeta>, OrchestratorError> {
    let meta = meta_file(path);
    match std::fs::read_to_string(&meta) {
        Ok(text) => {
            serde_json::from_str(&text)
                .map(Some)
                .map_err(|e| OrchestratorError::Episodes {
                    path: meta,
                    message: e.to_string(),
                })
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(OrchestratorError::Episodes {
            path: meta,
            message: e.to_string(),
        }),
    }
}

fn write_meta(path: &Path, meta: &EvalMeta) -> Result<(), OrchestratorError> {
    let target = meta_file(path);
    let tmp = target.with_extension("json.tmp");
    let failed = |e: std::io::Error| OrchestratorError::Episodes {
        path: target.clone(),
        message: e.to_string(),
    };
    let text = serde_json::to_string_pretty(meta).expect("the metadata serialises");
    std::fs::write(&tmp, text).map_err(failed)?;
    std::fs::rename(&tmp, &target).map_err(failed)
}

/// What an episodes file holds, against the settings of an evaluation about to use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnFile {
    /// No episodes (no file, or an empty one).
    Nothing,
    /// This many episodes, run with the same settings: the evaluation can continue them.
    Same(usize),
    /// This many episodes, run with other settings (or with none recorded).
    Other(usize),
}

/// What the episodes file at `path` holds against `meta` (a torn last line is not counted).
pub fn on_file(path: &Path, meta: &EvalMeta) -> Result<OnFile, OrchestratorError> {
    let done = read_episodes(path, false)?.len();
    if done == 0 {
        return Ok(OnFile::Nothing);
    }
    Ok(match read_meta(path)? {
        Some(before) if before.same_as(meta) => OnFile::Same(done),
        _ => OnFile::Other(done),
    })
}

/// The episodes of an evaluation and their report.
#[derive(Debug, Clone)]
pub struct EvalOutcome {
    /// Every episode, in item order.
    pub records: Vec<EpisodeRecord>,
    /// The figures.
    pub report: EvalReport,
}

impl EvalOutcome {
    /// The episodes `wanted` names, each by its record id (`<key>#<annotation>`), the id's end
    /// (`trial_T...#0`) or `<index>#<annotation>`; for none named, the first success and the
    /// first failure. An unknown name is an error.
    pub fn chosen(&self, wanted: &[String]) -> Result<Vec<&EpisodeRecord>, OrchestratorError> {
        if wanted.is_empty() {
            let first = |win: bool| self.records.iter().find(|r| r.success() == win);
            return Ok([first(true), first(false)].into_iter().flatten().collect());
        }
        wanted
            .iter()
            .map(|want| {
                self.records
                    .iter()
                    .find(|r| {
                        r.id == *want
                            || r.id.ends_with(want.as_str())
                            || format!("{}#{}", r.index, r.annotation) == *want
                    })
                    .ok_or_else(|| {
                        OrchestratorError::Config(format!("no episode {want:?} in this evaluation"))
                    })
            })
            .collect()
    }
}

/// One episode to run: trajectory `index` of the source, annotation `annotation`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct EvalItem {
    /// The trajectory.
    pub index: usize,
    /// The annotation.
    pub annotation: usize,
}

/// Every annotation of `episodes` of `source` (ALFRED evaluates each annotation as an episode),
/// then only shard `k` of `n` (every `n`-th item from the `k`-th) when given.
pub fn eval_items(
    source: &Source,
    episodes: &[usize],
    shard: Option<(usize, usize)>,
) -> Result<Vec<EvalItem>, OrchestratorError> {
    if let Some((k, n)) = shard {
        if n == 0 || k >= n {
            return Err(OrchestratorError::Config(format!(
                "shard {k}/{n}: give K/N with 0 <= K < N"
            )));
        }
    }
    let mut items = Vec::new();
    for &index in episodes {
        let annotations = match source {
            Source::Replicas {
                replicas, split, ..
            } => replicas
                .trajectories(split)
                .map_err(hacr_episodes::EpisodeError::from)?
                .get(index)
                .map_or(0, |t| t.annotations.len()),
            Source::Procedural { .. } => PROCEDURAL_ANNOTATIONS,
        };
        items.extend((0..annotations).map(|annotation| EvalItem { index, annotation }));
    }
    Ok(match shard {
        None => items,
        Some((k, n)) => items.into_iter().skip(k).step_by(n).collect(),
    })
}

/// An evaluation to run.
#[derive(Debug)]
pub struct EvalJob<'a> {
    /// The episodes' source.
    pub source: &'a Source,
    /// What to run.
    pub items: Vec<EvalItem>,
    /// Episodes of the whole evaluation (more than `items` for a shard).
    pub expected: usize,
    /// The agent's levels.
    pub levels: &'a Levels,
    /// How it runs.
    pub config: &'a AgentConfig,
    /// Where finished episodes are appended.
    pub episodes_file: PathBuf,
    /// Continue a file that already holds episodes (refused otherwise).
    pub resume: bool,
    /// Episodes run at once.
    pub workers: usize,
}

/// The episodes a file already holds; a torn last line (a kill in the middle of a write) is
/// cut off the file.
pub fn read_episodes(path: &Path, repair: bool) -> Result<Vec<EpisodeRecord>, OrchestratorError> {
    let bad = |message: String| OrchestratorError::Episodes {
        path: path.to_path_buf(),
        message,
    };
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(bad(e.to_string())),
    };
    let mut records = Vec::new();
    let mut good_bytes = 0u64;
    let mut reader = BufReader::new(file);
    let mut line = String::new();
    let mut number = 0;
    loop {
        line.clear();
        let n = reader
            .read_line(&mut line)
            .map_err(|e| bad(e.to_string()))?;
        if n == 0 {
            break;
        }
        number += 1;
        let complete = line.ends_with('\n');
        match serde_json::from_str::<EpisodeRecord>(line.trim_end()) {
            Ok(r) if complete => {
                records.push(r);
                good_bytes += n as u64;
            }
            // Only the last line may be torn.
            Ok(_) | Err(_) if !complete => {
                if repair {
                    OpenOptions::new()
                        .write(true)
                        .open(path)
                        .and_then(|f| f.set_len(good_bytes))
                        .map_err(|e| bad(format!("cutting the torn last line: {e}")))?;
                }
                break;
            }
            Err(e) => return Err(bad(format!("line {number}: {e}"))),
            Ok(_) => unreachable!("complete lines are handled above"),
        }
    }
    Ok(records)
}

/// Runs `job`: the items not yet in its episodes file, `workers` at a time, each appended as it
/// finishes; returns every record of the job's items, in item order, and their report.
pub fn run_eval(
    job: &EvalJob<'_>,
    progress: &dyn Progress,
) -> Result<EvalOutcome, OrchestratorError> {
    job.levels
        .check(job.config)
        .map_err(OrchestratorError::Config)?;
    let path = &job.episodes_file;
    let (done, meta) = open_episodes(job)?;
    let todo = episodes_left(job, &done);
    progress.phase(
        "running episodes",
        todo.values().map(Vec::len).sum::<usize>() as u64,
    );
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| OrchestratorError::Episodes {
            path: path.clone(),
            message: e.to_string(),
        })?;
    let file = Mutex::new(file);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(job.workers.max(1))
        .build()
        .map_err(|e| OrchestratorError::Config(format!("worker pool: {e}")))?;
    let todo: Vec<(usize, Vec<usize>)> = todo.into_iter().collect();
    let written: Result<Vec<Vec<EpisodeRecord>>, OrchestratorError> = pool.install(|| {
        todo.par_iter()
            .map(|(index, annotations)| {
                let records = run_trajectory(job, *index, annotations);
                append_records(path, &file, &records, progress)?;
                Ok(records)
            })
            .collect()
    });
    let mut all = done;
    all.extend(written?.into_iter().flatten());
    let wanted: BTreeSet<(usize, usize)> =
        job.items.iter().map(|i| (i.index, i.annotation)).collect();
    all.retain(|r| wanted.contains(&(r.index, r.annotation)));
    all.sort_by_key(|r| (r.index, r.annotation));
    let report = EvalReport::new(&meta, &all);
    Ok(EvalOutcome {
        records: all,
        report,
    })
}

/// The episodes `job`'s file already holds and the settings it is run with: a file that holds
/// episodes is continued only with `resume` and the same settings; the settings are written
/// beside the file.
fn open_episodes(job: &EvalJob<'_>) -> Result<(Vec<EpisodeRecord>, EvalMeta), OrchestratorError> {
    let path = &job.episodes_file;
    let done = read_episodes(path, true)?;
    if !done.is_empty() && !job.resume {
        return Err(OrchestratorError::Episodes {
            path: path.clone(),
            message: format!(
                "already holds {} episodes: pass --resume to continue it, or remove it",
                done.len()
            ),
        });
    }
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| OrchestratorError::Episodes {
            path: parent.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    let meta = EvalMeta::of(job.source, job.expected, job.config);
    match read_meta(path)? {
        Some(before) if !done.is_empty() && !before.same_as(&meta) => {
            return Err(OrchestratorError::Episodes {
                path: meta_file(path),
                message: "the episodes so far were run with other settings (split, episode count or agent configuration): resume with the same ones, or remove the file".into(),
            })
        }
        None if !done.is_empty() => {
            return Err(OrchestratorError::Episodes {
                path: meta_file(path),
                message: "missing: the episodes file's settings are unknown, so it cannot be resumed".into(),
            })
        }
        _ => write_meta(path, &meta)?,
    }
    Ok((done, meta))
}

/// The items of `job` not in `done`, grouped by trajectory so each is walked by the expert
/// once: the annotations left of each trajectory.
fn episodes_left(job: &EvalJob<'_>, done: &[EpisodeRecord]) -> BTreeMap<usize, Vec<usize>> {
    let ids: BTreeSet<(usize, usize)> = done.iter().map(|r| (r.index, r.annotation)).collect();
    let mut todo: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for item in &job.items {
        if !ids.contains(&(item.index, item.annotation)) {
            todo.entry(item.index).or_default().push(item.annotation);
        }
    }
    todo
}

/// Appends `records` to the episodes file at `path`, one JSON line each, flushed, advancing
/// `progress` by one per record.
fn append_records(
    path: &Path,
    file: &Mutex<File>,
    records: &[EpisodeRecord],
    progress: &dyn Progress,
) -> Result<(), OrchestratorError> {
    for r in records {
        let mut line = serde_json::to_string(r).map_err(|e| OrchestratorError::Episodes {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        line.push('\n');
        let mut f = file.lock().expect("no writer panics holding the file");
        f.write_all(line.as_bytes())
            .and_then(|()| f.flush())
            .map_err(|e| OrchestratorError::Episodes {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        progress.advance(1);
    }
    Ok(())
}

/// Every asked annotation of one trajectory; an expert walk that fails makes each of them an
/// `Internal` episode with the reason.
fn run_trajectory(job: &EvalJob<'_>, index: usize, annotations: &[usize]) -> Vec<EpisodeRecord> {
    let started = std::time::Instant::now();
    match EpisodeTruth::of(job.source, index) {
        Ok(truth) => {
            let walked = started.elapsed().as_secs_f64();
            let mut records: Vec<EpisodeRecord> = annotations
                .iter()
                .map(|&a| run_episode(job.levels, job.config, &truth, a))
                .collect();
            if let Some(first) = records.first_mut() {
                first.timing.expert += walked;
            }
            records
        }
        Err(e) => annotations
            .iter()
            .map(|&a| crashed(job.source, index, a, job.config, &e.to_string()))
            .collect(),
    }
}

/// The record of an episode that could not be started.
fn crashed(
    source: &Source,
    index: usize,
    a: usize,
    config: &AgentConfig,
    message: &str,
) -> EpisodeRecord {
    let key = source.key(index);
    let id = format!("{key}#{a}");
    EpisodeRecord {
        seed: hacr_loop_escape::episode_seed(config.seed, hacr_types::fnv1a_64(id.as_bytes())),
        id,
        task_id: key.rsplit('/').next().unwrap_or(&key).to_string(),
        key,
        index,
        annotation: a,
        task_type: None,
        end: EndReason::Internal,
        message: Some(message.to_string()),
        satisfied: 0,
        total: 0,
        expert_steps: 0,
        actions: 0,
        steps: 0,
        failures: 0,
        plan: Vec::new(),
        plan_truth: Vec::new(),
        objects: Vec::new(),
        objects_truth: Vec::new(),
        subtasks_done: 0,
        invocations: Vec::new(),
        manipulates: 0,
        gate_misses: 0,
        loops: 0,
        evasions: 0,
        first_failure: None,
        mask_misses: crate::MaskMisses::default(),
        gate_scores: Vec::new(),
        look_around: config.look_around,
        api_actions: Vec::new(),
        timing: crate::LevelTimes::default(),
    }
}

/// Reads and joins the episodes of several files (shards), each episode once: the files must
/// have been run with the same settings, and the same episode in two files must be recorded
/// identically.
pub fn merge_episodes(files: &[PathBuf]) -> Result<EvalOutcome, OrchestratorError> {
    let mut by_id: BTreeMap<(usize, usize), (EpisodeRecord, PathBuf)> = BTreeMap::new();
    let mut meta: Option<(EvalMeta, PathBuf)> = None;
    for path in files {
        if !path.is_file() {
            return Err(OrchestratorError::Episodes {
                path: path.clone(),
                message: "no such episodes file".into(),
            });
        }
        let theirs = read_meta(path)?.ok_or_else(|| OrchestratorError::Episodes {
            path: meta_file(path),
            message: "missing: the shard's settings are unknown".into(),
        })?;
        match &meta {
            Some((m, first)) if !theirs.same_as(m) => {
                return Err(OrchestratorError::Episodes {
                    path: meta_file(path),
                    message: format!(
                        "run with other settings than {}",
                        meta_file(first).display()
                    ),
                })
            }
            Some(_) => {}
            None => meta = Some((theirs, path.clone())),
        }
        for r in read_episodes(path, false)? {
            let key = (r.index, r.annotation);
            match by_id.get(&key) {
                Some((seen, first)) if *seen != r => {
                    return Err(OrchestratorError::Episodes {
                        path: path.clone(),
                        message: format!(
                            "episode {} differs from its record in {}: the shards were run with different settings",
                            r.id,
                            first.display()
                        ),
                    })
                }
                Some(_) => {}
                None => {
                    by_id.insert(key, (r, path.clone()));
                }
            }
        }
    }
    let (meta, _) =
        meta.ok_or_else(|| OrchestratorError::Config("no episodes file to merge".into()))?;
    let records: Vec<EpisodeRecord> = by_id.into_values().map(|(r, _)| r).collect();
    let report = EvalReport::new(&meta, &records);
    Ok(EvalOutcome { records, report })
}

/// The paper's Table 1 (validation, seen / unseen): SR and GC (%).
pub const PAPER_TABLE1_VALID: [(f64, f64); 2] = [(45.96, 54.55), (19.96, 38.19)];

/// The paper's Table 5: SR (%) per task type, seen and unseen.
pub const PAPER_TABLE5: [(TaskType, f64, f64); 7] = [
    (TaskType::PickAndPlaceSimple, 62.7, 8.0),
    (TaskType::PickCoolThenPlace, 46.0, 31.2),
    (TaskType::PickAndPlaceWithMovableRecep, 24.3, 13.8),
    (TaskType::PickHeatThenPlace, 52.3, 16.9),
    (TaskType::PickCleanThenPlace, 43.7, 38.1),
    (TaskType::LookAtObjInLight, 52.1, 13.9),
    (TaskType::PickTwoObjAndPlace, 39.5, 22.2),
];

/// The figures of one group of episodes.
#[derive(Debug, Clone, Serialize)]
pub struct EvalFigures {
    /// Episodes.
    pub episodes: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate.
    pub sr: f64,
    /// Goal-condition rate (micro-averaged).
    pub gc: f64,
    /// Path-length-weighted SR.
    pub plw_sr: f64,
    /// Path-length-weighted GC.
    pub plw_gc: f64,
}

impl EvalFigures {
    fn of<'a>(records: impl Iterator<Item = &'a EpisodeRecord> + Clone) -> EvalFigures {
        let results: Vec<hacr_sim::EpisodeResult> =
            records.clone().filter_map(EpisodeRecord::result).collect();
        let m = Metrics::of(&results);
        let episodes = records.clone().count();
        let successes = records.filter(|r| r.success()).count();
        EvalFigures {
            episodes,
            successes,
            sr: successes as f64 / episodes.max(1) as f64,
            gc: m.goal_condition_rate,
            // An episode without a task type crashed before its expert was known: it weighs
            // nothing in the path-weighted sums (its L* is 0) and fails in SR.
            plw_sr: m.plw_success_rate,
            plw_gc: m.plw_goal_condition_rate,
        }
    }
}

/// Invocations of one subgoal type.
#[derive(Debug, Clone, Default, Serialize)]
pub struct InvocationFigures {
    /// Invocations.
    pub invocations: usize,
    /// Those that ended with STOP.
    pub stopped: usize,
    /// Those the expert's condition can judge.
    pub judged: usize,
    /// Those whose condition held afterwards.
    pub condition_met: usize,
}

/// The masker's misses of the episodes of one end reason.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MaskMissRow {
    /// Episodes of the end reason.
    pub episodes: usize,
    /// Their misses summed.
    pub events: crate::MaskMisses,
    /// Episodes with at least one of each miss, in [`crate::MaskMisses::NAMES`]' order.
    pub episodes_with: [usize; 6],
}

/// The rows of [`EvalReport::mask_misses`]: per end reason, and `all`.
fn mask_rows(records: &[EpisodeRecord]) -> BTreeMap<String, MaskMissRow> {
    let mut rows: BTreeMap<String, MaskMissRow> = BTreeMap::new();
    for r in records {
        for key in [format!("{:?}", r.end), "all".to_string()] {
            let row = rows.entry(key).or_default();
            row.episodes += 1;
            let m = r.mask_misses;
            row.events.add(&m);
            for (with, count) in row.episodes_with.iter_mut().zip(m.counts()) {
                *with += usize::from(count > 0);
            }
        }
    }
    rows
}

/// An evaluation's report.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The split (`None` for procedural episodes).
    pub split: Option<String>,
    /// Episodes asked for.
    pub expected: usize,
    /// All episodes' figures.
    pub overall: EvalFigures,
    /// Per task type.
    pub per_task_type: BTreeMap<String, EvalFigures>,
    /// End reasons.
    pub end_reasons: BTreeMap<EndReason, usize>,
    /// Interaction invocations per subgoal type.
    pub subgoals: BTreeMap<String, InvocationFigures>,
    /// Failed episodes by their first failure.
    pub first_failures: BTreeMap<String, usize>,
    /// Share of failed episodes whose first failure is the masker's.
    pub mask_first_share: f64,
    /// The masker's misses per end reason (and `all`), against the simulator's instances.
    pub mask_misses: BTreeMap<String, MaskMissRow>,
    /// Mean episode length (actions) of successes and of failures.
    pub mean_length: (f64, f64),
    /// Plans equal to the ground truth.
    pub exact_plans: usize,
    /// Mean loop detections, evasions and gate misses per episode.
    pub per_episode: (f64, f64, f64),
    /// The configuration.
    pub config: AgentConfig,
    /// Seconds per level over every episode (a measurement, left out of [`EvalReport::to_json`]
    /// so that a resumed or merged evaluation reports exactly what one run does).
    pub timing: crate::LevelTimes,
}

impl EvalReport {
    /// The report of `records` of the evaluation `meta` describes.
    pub fn new(meta: &EvalMeta, records: &[EpisodeRecord]) -> EvalReport {
        let (split, expected, config) = (meta.split.clone(), meta.expected, &meta.config);
        let tasks: BTreeSet<String> = records.iter().filter_map(|r| r.task_type.clone()).collect();
        let per_task_type = tasks
            .into_iter()
            .map(|t| {
                let f = EvalFigures::of(
                    records
                        .iter()
                        .filter(|r| r.task_type.as_deref() == Some(t.as_str())),
                );
                (t, f)
            })
            .collect();
        let mut end_reasons = BTreeMap::new();
        let mut subgoals: BTreeMap<String, InvocationFigures> = BTreeMap::new();
        let mut first_failures: BTreeMap<String, usize> = BTreeMap::new();
        let (mut mask_first, mut failed) = (0usize, 0usize);
        let (mut len_ok, mut n_ok, mut len_bad, mut n_bad) = (0usize, 0usize, 0usize, 0usize);
        let (mut loops, mut evasions, mut misses) = (0usize, 0usize, 0usize);
        let mut exact_plans = 0;
        let mut timing = crate::LevelTimes::default();
        for r in records {
            timing = timing.add(&r.timing);
            *end_reasons.entry(r.end).or_default() += 1;
            for inv in &r.invocations {
                let f = subgoals.entry(inv.kind.clone()).or_default();
                f.invocations += 1;
                f.stopped += usize::from(inv.end == crate::InvocationEnd::Stopped);
                if let Some(met) = inv.condition_met {
                    f.judged += 1;
                    f.condition_met += usize::from(met);
                }
            }
            if r.success() {
                len_ok += r.actions;
                n_ok += 1;
            } else {
                len_bad += r.actions;
                n_bad += 1;
                failed += 1;
                let name = r
                    .first_failure
                    .as_ref()
                    .map_or("none".to_string(), |f| format!("{f:?}"));
                *first_failures.entry(name).or_default() += 1;
                mask_first +=
                    usize::from(r.first_failure.as_ref().is_some_and(FirstFailure::is_mask));
            }
            loops += r.loops;
            evasions += r.evasions;
            misses += r.gate_misses;
            exact_plans += usize::from(!r.plan.is_empty() && r.plan == r.plan_truth);
        }
        let n = records.len().max(1) as f64;
        let mean = |s: usize, k: usize| s as f64 / k.max(1) as f64;
        EvalReport {
            split,
            expected,
            overall: EvalFigures::of(records.iter()),
            per_task_type,
            end_reasons,
            subgoals,
            first_failures,
            mask_first_share: mask_first as f64 / failed.max(1) as f64,
            mask_misses: mask_rows(records),
            mean_length: (mean(len_ok, n_ok), mean(len_bad, n_bad)),
            exact_plans,
            per_episode: (loops as f64 / n, evasions as f64 / n, misses as f64 / n),
            config: config.clone(),
            timing,
        }
    }

    /// Seconds per level over every episode, with each level's share.
    pub fn timing_table(&self) -> Table {
        let mut table = Table::new(&["level", "seconds", "share"]);
        let named = self.timing.named();
        let total: f64 = named.iter().map(|(_, s)| s).sum();
        for (name, seconds) in named {
            table.row([
                name.to_string(),
                format!("{seconds:.1}"),
                percent(seconds / total.max(1e-9)),
            ]);
        }
        table
    }

    /// Whether the split is one of unseen rooms (`valid_unseen`, `tests_unseen`): the paper's
    /// unseen figures are then the ones beside.
    pub fn unseen(&self) -> bool {
        self.split.as_deref().is_some_and(|s| s.contains("unseen"))
    }

    /// SR, GC and their path-weighted forms per task type, with the paper's Table 5 beside
    /// (its seen or unseen column, as the split is), and overall with Table 1's.
    pub fn table(&self) -> Table {
        let unseen = self.unseen();
        let column = if unseen {
            "paper SR (unseen)"
        } else {
            "paper SR (seen)"
        };
        let mut table = Table::new(&[
            "task type",
            "episodes",
            "SR",
            "GC",
            "PLW SR",
            "PLW GC",
            column,
        ]);
        let paper: BTreeMap<&str, f64> = PAPER_TABLE5
            .iter()
            .map(|(t, seen, not_seen)| (t.alfred_name(), if unseen { *not_seen } else { *seen }))
            .collect();
        let row = |name: &str, f: &EvalFigures, paper: String| {
            vec![
                name.to_string(),
                f.episodes.to_string(),
                percent(f.sr),
                percent(f.gc),
                percent(f.plw_sr),
                percent(f.plw_gc),
                paper,
            ]
        };
        for (t, f) in &self.per_task_type {
            let p = paper
                .get(t.as_str())
                .map_or("-".into(), |v| format!("{v:.1}"));
            table.row(row(t, f, p));
        }
        table.row(row("all", &self.overall, {
            let (sr, gc) = PAPER_TABLE1_VALID[usize::from(unseen)];
            format!("{sr:.2} (GC {gc:.2})")
        }));
        table
    }

    /// End reasons, with their shares.
    pub fn end_table(&self) -> Table {
        let mut table = Table::new(&["end reason", "episodes", "share"]);
        let n = self.overall.episodes.max(1) as f64;
        for reason in EndReason::ALL {
            let k = self.end_reasons.get(&reason).copied().unwrap_or(0);
            table.row([format!("{reason:?}"), k.to_string(), percent(k as f64 / n)]);
        }
        table
    }

    /// The masker's misses per end reason: events, and in brackets the episodes with one.
    pub fn mask_table(&self) -> Table {
        let mut header = vec!["end reason", "episodes"];
        header.extend(crate::MaskMisses::NAMES);
        let mut table = Table::new(&header);
        for (reason, row) in &self.mask_misses {
            let mut cells = vec![reason.clone(), row.episodes.to_string()];
            for (events, with) in row.events.counts().iter().zip(row.episodes_with) {
                cells.push(format!("{events} ({with})"));
            }
            table.row(cells);
        }
        table
    }

    /// Interaction invocations per subgoal type: STOP rate and the simulator's verdict.
    pub fn subgoal_table(&self) -> Table {
        let mut table = Table::new(&[
            "subgoal",
            "invocations",
            "said STOP",
            "condition met (judged)",
        ]);
        for (kind, f) in &self.subgoals {
            table.row([
                kind.clone(),
                f.invocations.to_string(),
                percent(f.stopped as f64 / f.invocations.max(1) as f64),
                format!(
                    "{} of {}",
                    percent(f.condition_met as f64 / f.judged.max(1) as f64),
                    f.judged
                ),
            ]);
        }
        table
    }

    /// What `eval` and `eval-merge` print: SR and GC per task type, the end reasons, the
    /// subgoals, the one-line figures and a warning when episodes are missing.
    pub fn summary(&self) -> String {
        let (n, (wins, fails), (escapes, evasions, gates)) =
            (self.overall.episodes, self.mean_length, self.per_episode);
        let mut out = format!(
            "{}\n{}\n{}\nthe masker's misses against the simulator's instances (events, episodes with one in brackets):\n{}\nexact plans {} of {n}; failed episodes whose first failure is a mask: {:.2}%; mean length {wins:.1} (successes) / {fails:.1} (failures) actions; per episode {escapes:.2} loop escapes, {evasions:.2} evasions, {gates:.2} gate misses\n",
            self.table(),
            self.end_table(),
            self.subgoal_table(),
            self.mask_table(),
            self.exact_plans,
            100.0 * self.mask_first_share,
        );
        if n != self.expected {
            out += &format!(
                "warning: {n} episodes recorded of {} asked for\n",
                self.expected
            );
        }
        out + "The replicas are not AI2-THOR: the paper's column compares the level, not identity.\n"
    }

    /// `{"split", "episodes", "expected", "sr", "gc", "plw_sr", "plw_gc", "end_reasons",
    /// "per_task_type", "subgoals", "first_failures", "mask_first_share", "mask_misses", "mean_length",
    /// "paper", "config"}`.
    pub fn to_json(&self) -> serde_json::Value {
        let ends: BTreeMap<String, usize> = self
            .end_reasons
            .iter()
            .map(|(k, v)| (format!("{k:?}"), *v))
            .collect();
        let paper5: BTreeMap<&str, (f64, f64)> = PAPER_TABLE5
            .iter()
            .map(|(t, s, u)| (t.alfred_name(), (s / 100.0, u / 100.0)))
            .collect();
        serde_json::json!({
            "split": self.split,
            "episodes": self.overall.episodes,
            "expected": self.expected,
            "sr": self.overall.sr,
            "gc": self.overall.gc,
            "plw_sr": self.overall.plw_sr,
            "plw_gc": self.overall.plw_gc,
            "end_reasons": ends,
            "per_task_type": self.per_task_type,
            "subgoals": self.subgoals,
            "first_failures": self.first_failures,
            "mask_first_share": self.mask_first_share,
            "mask_misses": self.mask_misses,
            "mean_length": {"successes": self.mean_length.0, "failures": self.mean_length.1},
            "exact_plans": self.exact_plans,
            "per_episode": {"loops": self.per_episode.0, "evasions": self.per_episode.1, "gate_misses": self.per_episode.2},
            "paper": {
                "table1_valid": {"seen": {"sr": PAPER_TABLE1_VALID[0].0 / 100.0, "gc": PAPER_TABLE1_VALID[0].1 / 100.0},
                                  "unseen": {"sr": PAPER_TABLE1_VALID[1].0 / 100.0, "gc": PAPER_TABLE1_VALID[1].1 / 100.0}},
                "table5": paper5,
            },
            "config": self.config,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Preset;

    #[test]
    fn a_procedural_file_without_its_series_is_taken_for_the_series_scored() {
        let config = AgentConfig::preset(Preset::Paper);
        let now = EvalMeta::of(&Source::procedural(1001), 3, &config);
        assert_eq!(now.episodes().as_deref(), Some("procedural series 1001"));
        let old = EvalMeta {
            series: None,
            ..now.clone()
        };
        assert!(old.same_as(&now));
        assert_eq!(old.episodes(), None);
        let other = EvalMeta {
            series: Some(7),
            ..now.clone()
        };
        assert!(!other.same_as(&now) && !now.same_as(&other));
    }
}
