//! What the expert knows of an episode: the start state and goal the agent is scored on, the
//! ground-truth plan of each annotation, each GotoLocation's end pose and object, and each
//! interaction subgoal's expert run and condition. The agent reads none of it unless a level is
//! replaced by its oracle; the harness reads it to record the simulator's subgoal outcomes.

use std::collections::BTreeMap;

use hacr_episodes::policies::{subgoal_cases, SubgoalCase};
use hacr_episodes::{Source, WalkError, PROCEDURAL_ANNOTATIONS};
use hacr_sim::SimEpisode;
use hacr_types::{ObjectClass, Pose, SubgoalKind, TaskType};

use crate::OrchestratorError;

/// One GotoLocation of the expert's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct GotoTruth {
    /// Its index in the plan.
    pub subgoal: usize,
    /// The expert's pose when the GotoLocation ends.
    pub end: Pose,
    /// The class of the next interaction's target (`None` when none follows).
    pub object: Option<ObjectClass>,
}

/// The ground truth of one episode.
#[derive(Debug, Clone)]
pub struct EpisodeTruth {
    /// The episode's index in its source.
    pub index: usize,
    /// Its key.
    pub key: String,
    /// Its task type.
    pub task_type: Option<TaskType>,
    /// The episode the simulator runs (start state, goal, language, the expert's plan).
    pub episode: SimEpisode,
    /// Per annotation, the subgoal each instruction describes (an index into the plan).
    pub subgoal_of: Vec<Vec<usize>>,
    /// The expert's plan, subgoal by subgoal (NoOp left out).
    pub subgoals: Vec<SubgoalKind>,
    /// The GotoLocations, in plan order.
    pub gotos: Vec<GotoTruth>,
    /// The interaction subgoals, by plan index, with the expert's run and condition.
    pub interactions: BTreeMap<usize, SubgoalCase>,
    /// The expert's low actions (ALFRED's `L*`).
    pub expert_steps: usize,
}

impl EpisodeTruth {
    /// Walks episode `k` of `source` with the expert.
    pub fn of(source: &Source, k: usize) -> Result<EpisodeTruth, OrchestratorError> {
        let key = source.key(k);
        let (episode, subgoal_of) = episode_of(source, k, &key)?;
        let expert = episode.expert.as_ref().ok_or_else(|| {
            OrchestratorError::Config(format!("episode {key} has no expert plan to score it by"))
        })?;
        let subgoals = expert.subgoals.clone();
        let expert_steps = expert.path_length();
        let (gotos, task_type) = expert_gotos(source, k)?;
        let interactions = subgoal_cases(source, k, &SubgoalKind::INTERACTIONS)
            .map_err(flat)?
            .into_iter()
            .map(|c| (c.subgoal, c))
            .collect();
        Ok(EpisodeTruth {
            index: k,
            key,
            task_type: task_type.or(episode.task.as_ref().map(|t| t.0)),
            episode,
            subgoal_of,
            subgoals,
            gotos,
            interactions,
            expert_steps,
        })
    }

    /// Annotations of the episode.
    pub fn annotations(&self) -> usize {
        self.episode.annotations.len()
    }

    /// The ground-truth label of each instruction of annotation `a`.
    pub fn plan(&self, a: usize) -> Vec<SubgoalKind> {
        self.subgoal_of
            .get(a)
            .map(|of| {
                of.iter()
                    .map(|&s| self.subgoals.get(s).copied().unwrap_or(SubgoalKind::NoOp))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The plan subgoal instruction `i` of annotation `a` describes, when the instruction's
    /// label is `kind` (a predicted plan item that matches the truth).
    pub fn aligned(&self, a: usize, i: usize, kind: SubgoalKind) -> Option<usize> {
        let s = *self.subgoal_of.get(a)?.get(i)?;
        (self.subgoals.get(s) == Some(&kind)).then_some(s)
    }
}

/// Episode `k` (key `key`) of `source` as the simulator runs it, with the subgoal each
/// instruction of each annotation describes.
fn episode_of(
    source: &Source,
    k: usize,
    key: &str,
) -> Result<(SimEpisode, Vec<Vec<usize>>), OrchestratorError> {
    Ok(match source {
        Source::Replicas {
            replicas, split, ..
        } => {
            let episode = replicas
                .episode(split, key)
                .map_err(hacr_episodes::EpisodeError::from)?;
            let t = replicas
                .trajectory(split, key)
                .map_err(hacr_episodes::EpisodeError::from)?;
            let of = t.annotations.iter().map(|a| a.subgoal_of.clone()).collect();
            (episode, of)
        }
        Source::Procedural { seed } => {
            let episode =
                SimEpisode::procedural(*seed, k, PROCEDURAL_ANNOTATIONS).map_err(|e| {
                    hacr_episodes::EpisodeError::NoEpisode {
                        key: key.to_string(),
                        reason: e.to_string(),
                    }
                })?;
            let of = episode
                .annotations
                .iter()
                .map(|a| (0..a.instructions.len()).collect())
                .collect();
            (episode, of)
        }
    })
}

/// The error of an expert walk whose visitor cannot fail.
fn flat(e: WalkError<std::convert::Infallible>) -> OrchestratorError {
    match e {
        WalkError::Episode(e) => OrchestratorError::Source(e),
        WalkError::Visit(never) => match never {},
    }
}

/// The GotoLocations of the expert's walk of episode `k`, each with the pose it ends at, and
/// the task type the walk reports.
fn expert_gotos(
    source: &Source,
    k: usize,
) -> Result<(Vec<GotoTruth>, Option<TaskType>), OrchestratorError> {
    let mut gotos: Vec<GotoTruth> = Vec::new();
    let mut task_type = None;
    let mut open = false;
    source
        .walk(k, |state| {
            task_type = state.episode.task_type;
            // A GotoLocation ends where the next subgoal's first state stands.
            if let Some(last) = gotos.last_mut().filter(|_| open) {
                if state.subgoal != last.subgoal {
                    last.end = state.pose();
                    open = false;
                }
            }
            if state.subgoal_kind == SubgoalKind::Goto
                && state.action.is_some()
                && gotos.last().is_none_or(|g| g.subgoal != state.subgoal)
            {
                gotos.push(GotoTruth {
                    subgoal: state.subgoal,
                    end: state.pose(),
                    object: state.next_target,
                });
                open = true;
            }
            Ok(())
        })
        .map_err(flat)?;
    Ok((gotos, task_type))
}
