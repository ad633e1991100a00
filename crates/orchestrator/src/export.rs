//! ALFRED's leaderboard format (the ALFRED repository's `models/eval/leaderboard.py`, as
//! `alfred-facts.md` §4.2 restates it): every episode's actions as the THOR calls that reached
//! the simulator, `{"tests_seen": [{task_id: [api_action, ...]}], "tests_unseen": [...]}`, so a
//! user with AI2-THOR 2.1.0 can replay hacr's episodes in the real simulator; and a replay of
//! such a file in the replicas, which scores it.

use std::path::Path;

use serde::Serialize;
use serde_json::{json, Value};

use hacr_episodes::{Source, PROCEDURAL_ANNOTATIONS};
use hacr_sim::SimEpisode;
use hacr_types::{Action, Environment, LowAction};

use crate::record::EpisodeRecord;
use crate::OrchestratorError;

/// The THOR call of one recorded action, or `None` for an interaction whose mask matched no
/// object (ALFRED sends nothing then).
fn api_call(a: &crate::ApiAction) -> Option<Value> {
    let navigation = [
        "MoveAhead",
        "RotateLeft",
        "RotateRight",
        "LookUp",
        "LookDown",
    ];
    if navigation.contains(&a.action.as_str()) {
        return Some(json!({"action": a.action, "forceAction": true}));
    }
    let id = a.object_id.as_ref()?;
    Some(match a.action.as_str() {
        "OpenObject" => json!({"action": "OpenObject", "objectId": id, "moveMagnitude": 1.0}),
        "CloseObject" => json!({"action": "CloseObject", "objectId": id, "forceAction": true}),
        "PutObject" => json!({
            "action": "PutObject",
            "objectId": a.held.clone().unwrap_or_default(),
            "receptacleObjectId": id,
            "forceAction": true,
            "placeStationary": true,
        }),
        other => json!({"action": other, "objectId": id}),
    })
}

/// The leaderboard file of `records`: one entry per episode, in `tests_unseen` when `split`
/// names an unseen fold and in `tests_seen` otherwise.
pub fn actseqs(records: &[EpisodeRecord], split: Option<&str>) -> Value {
    let entries: Vec<Value> = records
        .iter()
        .map(|r| {
            let calls: Vec<Value> = r.api_actions.iter().filter_map(api_call).collect();
            json!({ r.task_id.clone(): calls })
        })
        .collect();
    let unseen = split.is_some_and(|s| s.contains("unseen"));
    if unseen {
        json!({"tests_seen": [], "tests_unseen": entries})
    } else {
        json!({"tests_seen": entries, "tests_unseen": []})
    }
}

/// One replayed entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayedEntry {
    /// The task id.
    pub task_id: String,
    /// Calls replayed.
    pub calls: usize,
    /// Calls the replica refused.
    pub failed: usize,
    /// Goal conditions met at the end, and in all.
    pub satisfied: usize,
    /// Goal conditions of the task.
    pub total: usize,
}

impl ReplayedEntry {
    /// Whether every goal condition holds after the replay.
    pub fn success(&self) -> bool {
        self.total > 0 && self.satisfied == self.total
    }

    /// What `replay-actseqs` prints for `entries` replayed in `source` (its description): SR,
    /// GC and the refused calls, in one line.
    pub fn summary(entries: &[ReplayedEntry], source: &str) -> String {
        let successes = entries.iter().filter(|e| e.success()).count();
        let satisfied: usize = entries.iter().map(|e| e.satisfied).sum();
        let total: usize = entries.iter().map(|e| e.total).sum();
        format!(
            "{} entries replayed in {source}: SR {:.2}% ({successes}), GC {:.2}%, {} refused calls\n",
            entries.len(),
            100.0 * successes as f64 / entries.len().max(1) as f64,
            100.0 * satisfied as f64 / total.max(1) as f64,
            entries.iter().map(|e| e.failed).sum::<usize>()
        )
    }
}

/// The episode `task_id` names in `source`: a task id of the split, or `trial_P<series>_<k>`
/// of a procedural series.
fn episode_of(source: &Source, task_id: &str) -> Result<SimEpisode, OrchestratorError> {
    match source {
        Source::Replicas {
            replicas, split, ..
        } => Ok(replicas
            .episode(split, task_id)
            .map_err(hacr_episodes::EpisodeError::from)?),
        Source::Procedural { .. } => {
            let parsed = task_id
                .strip_prefix("trial_P")
                .and_then(|rest| rest.split_once('_'))
                .and_then(|(s, k)| Some((s.parse::<u64>().ok()?, k.parse::<usize>().ok()?)));
            let (seed, k) = parsed.ok_or_else(|| {
                OrchestratorError::Config(format!(
                    "{task_id:?} is no procedural task id (trial_P<series>_<index>)"
                ))
            })?;
            SimEpisode::procedural(seed, k, PROCEDURAL_ANNOTATIONS)
                .map_err(|e| OrchestratorError::Config(format!("{task_id}: {e}")))
        }
    }
}

fn bad(message: String) -> OrchestratorError {
    OrchestratorError::Config(format!("leaderboard file: {message}"))
}

/// The simulator's action for one THOR call.
fn action_of(call: &Value) -> Result<Action, OrchestratorError> {
    let name = call
        .get("action")
        .and_then(Value::as_str)
        .ok_or_else(|| bad(format!("a call without \"action\": {call}")))?;
    let kind = match name {
        "MoveAhead" => LowAction::MoveAhead,
        "RotateLeft" => LowAction::RotateLeft,
        "RotateRight" => LowAction::RotateRight,
        "LookUp" => LowAction::LookUp,
        "LookDown" => LowAction::LookDown,
        other => LowAction::ALL
            .iter()
            .copied()
            .find(|k| k.alfred_name() == other)
            .ok_or_else(|| bad(format!("unknown action {other:?}")))?,
    };
    if kind.is_navigation() {
        return Ok(Action::plain(kind));
    }
    let field = if kind == LowAction::Put {
        "receptacleObjectId"
    } else {
        "objectId"
    };
    let id = call
        .get(field)
        .and_then(Value::as_str)
        .ok_or_else(|| bad(format!("{name} without \"{field}\": {call}")))?;
    Ok(Action::on_object(kind, id))
}

/// Reads the leaderboard file at `path` and replays it with [`replay_actseqs`]; a file that
/// cannot be read, parsed or replayed is an error naming it.
pub fn replay_actseqs_file(
    source: &Source,
    path: &Path,
) -> Result<Vec<ReplayedEntry>, OrchestratorError> {
    let failed = |message: String| OrchestratorError::Episodes {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| failed(format!("cannot read: {e}")))?;
    let file: Value = serde_json::from_str(&text).map_err(|e| failed(format!("not JSON: {e}")))?;
    replay_actseqs(source, &file).map_err(|e| failed(format!("replaying: {e}")))
}

/// Replays every entry of a leaderboard file (`tests_seen` and `tests_unseen`) in the episodes
/// of `source` and scores each by the goal conditions.
pub fn replay_actseqs(
    source: &Source,
    file: &Value,
) -> Result<Vec<ReplayedEntry>, OrchestratorError> {
    let mut out = Vec::new();
    for fold in ["tests_seen", "tests_unseen"] {
        let Some(entries) = file.get(fold) else {
            return Err(bad(format!("no \"{fold}\" list")));
        };
        let entries = entries
            .as_array()
            .ok_or_else(|| bad(format!("\"{fold}\" is not a list")))?;
        for entry in entries {
            let map = entry
                .as_object()
                .filter(|m| m.len() == 1)
                .ok_or_else(|| bad(format!("an entry of {fold} is not {{task_id: [...]}}")))?;
            let (task_id, calls) = map.iter().next().expect("one key");
            let calls = calls
                .as_array()
                .ok_or_else(|| bad(format!("{task_id}: the calls are not a list")))?;
            let episode = episode_of(source, task_id)?;
            let mut env = hacr_sim::SimEnvironment::new(hacr_types::FRAME_SIZE).with_budget(
                hacr_types::Budget {
                    max_steps: usize::MAX,
                    max_failures: usize::MAX,
                },
            );
            env.reset(&episode)
                .map_err(|e| bad(format!("{task_id}: {e}")))?;
            let mut failed = 0;
            for call in calls {
                let step = env
                    .step(&action_of(call)?)
                    .map_err(|e| bad(format!("{task_id}: {e}")))?;
                failed += usize::from(step.observation.failure.is_some());
            }
            let goal = env
                .goal_progress()
                .map_err(|e| bad(format!("{task_id}: {e}")))?;
            out.push(ReplayedEntry {
                task_id: task_id.clone(),
                calls: calls.len(),
                failed,
                satisfied: goal.satisfied,
                total: goal.total,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leaderboard_file_is_read_and_its_errors_name_it() {
        let dir = tempfile::tempdir().unwrap();
        let (source, path) = (Source::procedural(1), dir.path().join("actseqs.json"));
        std::fs::write(&path, r#"{"tests_seen": [], "tests_unseen": []}"#).unwrap();
        assert!(replay_actseqs_file(&source, &path).unwrap().is_empty());
        std::fs::write(&path, "{").unwrap();
        let err = replay_actseqs_file(&source, &path).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("{}: not JSON", path.display())),
            "{err}"
        );
        std::fs::write(&path, r#"{"tests_seen": []}"#).unwrap();
        let err = replay_actseqs_file(&source, &path).unwrap_err().to_string();
        assert!(
            err.ends_with(r#"replaying: leaderboard file: no "tests_unseen" list"#),
            "{err}"
        );
    }
}
