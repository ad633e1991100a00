//! The whole agent scored from run folders (`cargo xtask eval`): the masker a name asks for,
//! the evaluation's folder inside the run, the levels loaded, the episodes run (resumable,
//! shardable), the charts and the GIFs of chosen episodes.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hacr_episodes::{Progress, Source};
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_orchestrator::{
    episodes_file, eval_items, load_levels, run_eval, write_episode_gif, write_plots, AgentConfig,
    EpisodeRecord, EvalItem, EvalJob, EvalOutcome, LevelRuns, Levels, OrchestratorError,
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
    /// Continue an episodes file that already holds episodes.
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
    levels: Levels,
    resume: bool,
    workers: usize,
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
    let split = source.split().unwrap_or("procedural");
    let folder = job.run.join(eval_folder(&job.masker, split));
    let file = job.episodes_file.clone();
    Ok(PreparedEval {
        items,
        expected,
        episodes_file: file.unwrap_or_else(|| episodes_file(&folder, job.shard)),
        levels,
        resume: job.resume,
        workers: job.workers,
    })
}

impl PreparedEval {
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
