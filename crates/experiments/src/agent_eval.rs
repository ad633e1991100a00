//! The whole agent scored from run folders (`cargo xtask eval`): the masker a name asks for,
//! the evaluation's folder inside the run, the levels loaded, the episodes run (resumable,
//! shardable), the charts and the GIFs of chosen episodes.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hacr_episodes::{Progress, Source};
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_orchestrator::{
    episodes_file, eval_items, load_levels, on_file, run_calibration, run_eval, write_episode_gif,
    write_plots, AgentConfig, EpisodeRecord, EvalItem, EvalJob, EvalMeta, EvalOutcome,
    GateThreshold, LevelRuns, Levels, OnFile, OrchestratorError,
};

/// An evaluation of the levels in run folders.
#[derive(Debug, Clone)]
pub struct AgentEval {
    /// The run folder the evaluation's folder goes into (`RUN/eval-<split>...`).
    pub run: PathBuf,
    /// Where each level comes from.
    pub levels: LevelRuns,
    /// The masker: `oracle`, `learned` (the run's own), `learned:RUN` or `external:CMD`;
    /// unused when the masks oracle is on.
    pub masker: String,
    /// The episodes (indices into the source); every annotation of each is evaluated.
    pub episodes: Vec<usize>,
    /// Only shard `k` of `n`.
    pub shard: Option<(usize, usize)>,
    /// The episodes file, instead of the one in the evaluation's folder.
    pub episodes_file: Option<PathBuf>,
    /// Continue the evaluation's episodes file and refuse it when it was run with other
    /// settings; without it a file of the same settings is continued anyway and one of other
    /// settings is left alone, the evaluation going to a folder beside it.
    pub resume: bool,
    /// Episodes run at once.
    pub workers: usize,
}

/// An evaluation with its levels loaded and its episodes chosen, ready to run.
#[derive(Debug, Clone)]
pub struct PreparedEval {
    /// The annotations this run (or shard) evaluates.
    pub items: Vec<EvalItem>,
    /// The annotations of every shard.
    pub expected: usize,
    /// The episodes file.
    pub episodes_file: PathBuf,
    /// What became of episodes already on file: continued, or left alone for a folder beside.
    pub note: Option<String>,
    levels: Levels,
    resume: bool,
    workers: usize,
    shard: Option<(usize, usize)>,
    masker: String,
}

/// A finished evaluation.
#[derive(Debug, Clone)]
pub struct AgentEvalOutcome {
    /// The episodes and their report.
    pub outcome: EvalOutcome,
    /// The charts drawn beside the episodes file.
    pub charts: Vec<PathBuf>,
    /// Seconds the episodes took.
    pub wall_s: f64,
}

/// The masker `name` asks for: `learned` is the learned masker of `run` itself.
fn masker_spec(name: &str, run: &Path) -> String {
    match name {
        "learned" => format!("learned:{}", run.display()),
        other => other.to_string(),
    }
}

/// The gate's threshold for an evaluation of the episodes `scored` (`Source::name`) with
/// `masker`, and a line saying where it came from: the one `asked` for (a number, or chosen on
/// an episodes file); else, with the run's own masker, the one chosen on the run's own gate
/// events (train-agent's gate stage); else `None`, the preset's.
pub fn eval_gate(
    asked: Option<&GateThreshold>,
    run: &Path,
    masker: &str,
    scored: &str,
) -> Result<(Option<f32>, Option<String>), OrchestratorError> {
    if let Some(asked) = asked {
        let (min, calibration) = asked.resolve(scored)?;
        return Ok((Some(min), calibration.map(|c| c.summary())));
    }
    if masker != "learned" {
        return Ok((None, None));
    }
    let (calibration, line) = run_calibration(run, scored)?;
    Ok((calibration.map(|c| c.threshold), Some(line)))
}

/// The folder of an evaluation inside the run: `eval-<split>` with the simulator's instances,
/// `eval-<split>-<masker>` with another masker, so both rows of one run are kept side by side.
pub fn eval_folder(masker: &str, split: &str) -> String {
    match masker {
        "oracle" => format!("eval-{split}"),
        "learned" => format!("eval-{split}-learned-masker"),
        other => {
            let name: String = other
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
                .collect();
            format!("eval-{split}-masker-{name}")
        }
    }
}

/// The episodes file of an evaluation into `run/folder` with the settings `meta`, the note
/// saying what became of episodes already there, and whether it continues them. A file of the
/// same settings is continued; one of other settings is left alone and the evaluation goes to
/// the first of `folder-2`, `folder-3`, ... that is empty or holds the same settings, unless
/// `resume` asks to continue the first (which then refuses other settings, naming the file).
fn choose_episodes_file(
    run: &Path,
    folder: &str,
    shard: Option<(usize, usize)>,
    meta: &EvalMeta,
    resume: bool,
) -> Result<(PathBuf, Option<String>, bool), OrchestratorError> {
    let first = episodes_file(&run.join(folder), shard);
    let mut left_alone = None;
    for n in 1usize.. {
        let dir = match n {
            1 => run.join(folder),
            n => run.join(format!("{folder}-{n}")),
        };
        let file = episodes_file(&dir, shard);
        let beside = |what: String| match left_alone {
            Some(k) => format!(
                "{} holds {k} episodes run with other settings and is left alone: {what}",
                first.display()
            ),
            None => what,
        };
        match on_file(&file, meta)? {
            OnFile::Nothing => {
                let note = left_alone
                    .map(|_| beside(format!("this evaluation goes to {}", file.display())));
                return Ok((file, note, resume));
            }
            OnFile::Same(k) => {
                let note = beside(format!(
                    "continuing the {k} episodes already in {} (same settings)",
                    file.display()
                ));
                return Ok((file, Some(note), true));
            }
            OnFile::Other(_) if resume && n == 1 => return Ok((file, None, true)),
            OnFile::Other(k) => {
                left_alone.get_or_insert(k);
            }
        }
    }
    unreachable!("some numbered folder is free")
}

/// Loads the levels and the masker `job` names and chooses its annotations.
pub fn prepare_eval(
    source: &Source,
    job: &AgentEval,
    config: &AgentConfig,
) -> Result<PreparedEval, OrchestratorError> {
    let expected = eval_items(source, &job.episodes, None)?.len();
    let items = eval_items(source, &job.episodes, job.shard)?;
    let masker = if config.oracles.masks {
        None
    } else {
        let spec = masker_spec(&job.masker, &job.run);
        let loaded = AnyMasker::parse(&spec).map_err(|e| {
            OrchestratorError::Config(format!("loading the masker {:?}: {e}", job.masker))
        })?;
        let (masker, _) = loaded.ok_or_else(|| {
            OrchestratorError::Config(format!(
                "unknown --masker {:?}: give oracle, learned, learned:RUN or external:CMD",
                job.masker
            ))
        })?;
        Some(masker)
    };
    let levels = load_levels(&job.levels, masker, config)?;
    let meta = EvalMeta::of(source, expected, config);
    let (file, note, resume) = match &job.episodes_file {
        Some(file) => {
            let same = matches!(on_file(file, &meta)?, OnFile::Same(_));
            (file.clone(), None, job.resume || same)
        }
        None => {
            let split = source.split().unwrap_or("procedural");
            let folder = eval_folder(&job.masker, split);
            choose_episodes_file(&job.run, &folder, job.shard, &meta, job.resume)?
        }
    };
    Ok(PreparedEval {
        items,
        expected,
        episodes_file: file,
        note,
        levels,
        resume,
        workers: job.workers,
        shard: job.shard,
        masker: job.masker.clone(),
    })
}

impl PreparedEval {
    /// The line an evaluation opens with: the episodes, the shard, the rules, the oracles, the
    /// masker and the episodes file.
    pub fn describe(&self, source: &Source, config: &AgentConfig) -> String {
        let shard = self
            .shard
            .map_or("all".into(), |(k, n)| format!("shard {k}/{n}"));
        let masker = match config.oracles.masks {
            true => "target (oracle)",
            false => self.masker.as_str(),
        };
        let note = self
            .note
            .as_ref()
            .map_or(String::new(), |n| format!("\n{n}"));
        format!(
            "{} episodes of {} ({shard}); preset {:?}, oracles {}, masker {masker}, look-around {:?}; episodes in {}{note}",
            self.items.len(),
            source.describe(),
            config.preset,
            config.oracles.describe(),
            config.look_around,
            self.episodes_file.display()
        )
    }

    /// Runs the episodes not yet in the episodes file and draws the charts beside it.
    pub fn run(
        &self,
        source: &Source,
        config: &AgentConfig,
        progress: &dyn Progress,
    ) -> Result<AgentEvalOutcome, OrchestratorError> {
        let job = EvalJob {
            source,
            items: self.items.clone(),
            expected: self.expected,
            levels: &self.levels,
            config,
            episodes_file: self.episodes_file.clone(),
            resume: self.resume,
            workers: self.workers,
        };
        let started = Instant::now();
        let outcome = run_eval(&job, progress)?;
        let wall_s = started.elapsed().as_secs_f64();
        let charts = match self.episodes_file.parent() {
            Some(dir) => write_plots(dir, &outcome.report, &outcome.records)?,
            None => Vec::new(),
        };
        Ok(AgentEvalOutcome {
            outcome,
            charts,
            wall_s,
        })
    }
}

impl AgentEvalOutcome {
    /// What `eval` prints: the report's summary, the time per level, the wall time and the
    /// charts.
    pub fn summary(&self) -> String {
        let n = self.outcome.records.len();
        let charts: Vec<String> = self
            .charts
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        format!(
            "{}\ntime per level (summed over the episodes of this run and earlier ones resumed):\n{}wall time {:.1} s ({:.3} episodes/s over the {n} episodes of this shard)\ncharts: {}\n",
            self.outcome.report.summary(),
            self.outcome.report.timing_table(),
            self.wall_s,
            n as f64 / self.wall_s.max(1e-9),
            charts.join(", ")
        )
    }

    /// The report as JSON, with the time per level (`timing_s`) and the wall time (`wall_s`).
    pub fn to_json(&self) -> serde_json::Value {
        let mut value = self.outcome.report.to_json();
        value["timing_s"] = serde_json::to_value(self.outcome.report.timing).unwrap_or_default();
        value["wall_s"] = serde_json::json!(self.wall_s);
        value
    }
}

/// Draws the episodes `wanted` names (the first success and the first failure when empty) as
/// animated GIFs `<task id>-<annotation>.gif` in `dir`: each record, its file and its frames.
pub fn write_gifs<'a>(
    source: &Source,
    outcome: &'a EvalOutcome,
    dir: &Path,
    wanted: &[String],
    frame_ms: u32,
) -> Result<Vec<(&'a EpisodeRecord, PathBuf, usize)>, OrchestratorError> {
    std::fs::create_dir_all(dir).map_err(|e| OrchestratorError::Episodes {
        path: dir.to_path_buf(),
        message: format!("creating the folder: {e}"),
    })?;
    let mut written = Vec::new();
    for record in outcome.chosen(wanted)? {
        let path = dir.join(format!("{}-{}.gif", record.task_id, record.annotation));
        let frames = write_episode_gif(source, record, &path, frame_ms)?;
        written.push((record, path, frames));
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(masker: &str, expected: &str) {
        assert_eq!(eval_folder(masker, "valid_seen"), expected);
    }

    #[test]
    fn the_oracle_masker_keeps_the_plain_folder() {
        check("oracle", "eval-valid_seen");
    }

    #[test]
    fn the_runs_own_masker_has_a_folder_of_its_own() {
        check("learned", "eval-valid_seen-learned-masker");
    }

    #[test]
    fn another_masker_is_named_in_letters_and_digits() {
        check("learned:runs/m2", "eval-valid_seen-masker-learned-runs-m2");
    }
}
