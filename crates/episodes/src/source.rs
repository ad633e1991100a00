//! Where expert episodes come from, and the walk through one episode state by state.

use std::ops::ControlFlow;
use std::sync::Arc;

use hacr_alfred::Trajectory;
use hacr_sim::{
    procedural_episode, render, replay_with, run_expert, Frame, ObjectHandle, ReplayStep, Replicas,
    SimEpisode, World,
};
use hacr_types::{
    Action, InteractionTarget, LowAction, ObjectClass, Observation, Panorama, Pose, RgbFrame,
    SubgoalKind, TaskDescription, TaskType, View, FRAME_SIZE,
};

use crate::EpisodeError;

/// The expert episodes of one source: ALFRED's recorded experts of a split replayed in their
/// rebuilt floor plans, or the expert planner in a series of procedural episodes.
#[derive(Debug, Clone)]
pub enum Source {
    /// The trajectories of a split of the replicas.
    Replicas {
        /// The replicas (floor plans rebuilt from every split under the root).
        replicas: Arc<Replicas>,
        /// The split walked.
        split: String,
        /// Floor plans whose trajectories are left out of [`Source::spread`] and
        /// [`Source::first`] (a held-out stand-in for unseen rooms), sorted.
        excluded_scenes: Vec<i64>,
    },
    /// Episodes `0, 1, ...` of a procedural series, solved by the expert planner.
    Procedural {
        /// The series.
        seed: u64,
    },
}

/// Annotations of template language per procedural episode (as many as ALFRED's typical three).
pub const PROCEDURAL_ANNOTATIONS: usize = 3;

/// An episode's identity and language.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// The episode's index in its source.
    pub index: usize,
    /// A name for it: the trajectory key, or `procedural-<series>-<index>`.
    pub key: String,
    /// The task type, when known.
    pub task_type: Option<TaskType>,
}

/// What an interaction state's action is aimed at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interaction {
    /// The class of the target the expert names.
    pub class: ObjectClass,
    /// The object the expert aims at: for a replay, the object of the class under (or
    /// nearest) the recorded point; `None` when no instance of the class shows.
    pub target: Option<ObjectHandle>,
}

/// One state of an expert episode: the world as the expert saw it before its action (or after
/// its last one), and what the expert did from it. Frames are rendered on request.
#[derive(Debug, Clone, Copy)]
pub struct State<'a> {
    /// The episode.
    pub episode: &'a EpisodeInfo,
    /// The index of the action taken from this state (the number of actions at the final
    /// state).
    pub step: usize,
    /// The index of the subgoal the action belongs to (one invocation of a policy); at the
    /// final state, the plan's length.
    pub subgoal: usize,
    /// The subgoal's type (`NoOp` at the final state).
    pub subgoal_kind: SubgoalKind,
    /// The action taken from this state; `None` at the final state.
    pub action: Option<LowAction>,
    /// For an interaction with a usable record, its target.
    pub interaction: Option<Interaction>,
    /// The class of the next interaction's target at or after this state (for a navigation
    /// state, the object the OEM is asked for); `None` after the last interaction.
    pub next_target: Option<ObjectClass>,
    /// The world.
    pub world: &'a World,
}

impl State<'_> {
    /// The agent's pose.
    pub fn pose(&self) -> Pose {
        self.world.agent.pose
    }

    /// Whether the action taken from this state is a navigation action.
    pub fn navigating(&self) -> bool {
        self.action.is_some_and(LowAction::is_navigation)
    }

    /// The 300x300 ego view: RGB, depth and instance ids, rendered now.
    pub fn frame(&self) -> Frame {
        self.view(View::Ego)
    }

    /// The 300x300 frame of one panoramic view, rendered now.
    pub fn view(&self, view: View) -> Frame {
        let world = self.world;
        render(
            world,
            view.pose(world.agent.pose),
            FRAME_SIZE,
            &world.palette(),
        )
    }

    /// The five 300x300 panoramic views, rendered now.
    pub fn panorama(&self) -> Panorama<Frame> {
        hacr_sim::panorama(self.world, FRAME_SIZE)
    }

    /// The RGB of one view at `side` pixels square (the side an encoder reads,
    /// `Backbone::view_side`), rendered now.
    pub fn rgb_view(&self, view: View, side: usize) -> RgbFrame {
        let world = self.world;
        hacr_sim::render_rgb(world, view.pose(world.agent.pose), side, &world.palette())
    }

    /// The RGB of the five panoramic views at `side` pixels square, rendered now.
    pub fn rgb_panorama(&self, side: usize) -> Panorama<RgbFrame> {
        hacr_sim::panorama_rgb(self.world, side)
    }

    /// Whether the expert's action from this state succeeds, tried on a copy of the world (a
    /// replay keeps a failed step and goes on; sample builders leave such steps out), and why
    /// not. The final state has no action and succeeds.
    pub fn try_action(&self) -> Result<(), String> {
        let Some(action) = self.action else {
            return Ok(());
        };
        let mut world = self.world.clone();
        let attempt = if action.is_navigation() {
            Action::plain(action)
        } else {
            let aim = self
                .interaction
                .ok_or("the record names no usable target".to_string())?;
            let target = aim
                .target
                .ok_or_else(|| format!("no {} in view", aim.class.name()))?;
            Action::on_object(action, world.object(target).id.clone())
        };
        world.step(&attempt).map_err(|e| e.to_string())
    }

    /// The ego view as an observation with its ground-truth instances (what an environment
    /// asked for instances gives), from one render.
    pub fn observation(&self) -> Observation {
        let frame = self.frame();
        Observation {
            instances: Some(frame.instance_frame(self.world)),
            rgb: frame.into_rgb_frame(),
            failure: None,
        }
    }
}

/// Why a walk stopped: the episode could not be walked, or the visitor gave up.
#[derive(Debug, thiserror::Error)]
pub enum WalkError<E> {
    /// The episode cannot be walked (no room for a procedural task, the expert failed, ...).
    #[error(transparent)]
    Episode(#[from] EpisodeError),
    /// The visitor returned an error; the walk stopped there.
    #[error("{0}")]
    Visit(E),
}

impl WalkError<std::convert::Infallible> {
    /// The walk error of a visitor that cannot fail, as a walk error of any visitor's type.
    pub fn widen<E>(self) -> WalkError<E> {
        match self {
            WalkError::Episode(e) => WalkError::Episode(e),
            WalkError::Visit(never) => match never {},
        }
    }
}

/// An episode that could not be walked, and why: listed and counted by every command, never
/// dropped in silence.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Skipped {
    /// The episode's key.
    pub key: String,
    /// Why.
    pub reason: String,
}

/// How many episodes could not be walked and the first ten with their reasons, one line each
/// (empty when none was skipped): the lines every report's summary starts with.
pub fn skipped_lines(skipped: &[Skipped]) -> String {
    if skipped.is_empty() {
        return String::new();
    }
    let mut out = format!(
        "{} episode(s) could not be walked and are left out:\n",
        skipped.len()
    );
    for s in skipped.iter().take(10) {
        out += &format!("  {}: {}\n", s.key, s.reason);
    }
    if skipped.len() > 10 {
        out += &format!(
            "  ... {} more (the JSON lists them all)\n",
            skipped.len() - 10
        );
    }
    out
}

/// The line saying which epoch a resumed training continued after (empty when it started
/// afresh).
pub fn resumed_line(resumed: usize, epochs: usize) -> String {
    match resumed {
        0 => String::new(),
        n => format!("resumed after epoch {} of {epochs}\n", n - 1),
    }
}

/// For each action and the final state: the class of the next interaction's target at or
/// after it.
fn next_targets(targets: &[Option<ObjectClass>]) -> Vec<Option<ObjectClass>> {
    let mut out = vec![None; targets.len() + 1];
    for i in (0..targets.len()).rev() {
        out[i] = targets[i].or(out[i + 1]);
    }
    out
}

impl Source {
    /// The trajectories of `split` of `replicas`; an unknown split is refused, naming those
    /// there are.
    pub fn replicas(replicas: Arc<Replicas>, split: &str) -> Result<Source, EpisodeError> {
        replicas.trajectories(split)?;
        Ok(Source::Replicas {
            replicas,
            split: split.to_string(),
            excluded_scenes: Vec::new(),
        })
    }

    /// The procedural series `seed`.
    pub fn procedural(seed: u64) -> Source {
        Source::Procedural { seed }
    }

    /// The same kind of source for another split (for a procedural source, the series `seed`).
    pub fn other_split(&self, split: &str, seed: u64) -> Result<Source, EpisodeError> {
        match self {
            Source::Replicas { replicas, .. } => Source::replicas(Arc::clone(replicas), split),
            Source::Procedural { .. } => Ok(Source::procedural(seed)),
        }
    }

    /// Whether the episodes are ALFRED's.
    pub fn is_alfred(&self) -> bool {
        matches!(self, Source::Replicas { .. })
    }

    /// The split walked (`None` for a procedural series).
    pub fn split(&self) -> Option<&str> {
        match self {
            Source::Replicas { split, .. } => Some(split),
            Source::Procedural { .. } => None,
        }
    }

    /// The procedural series (`None` for ALFRED's episodes).
    pub fn series(&self) -> Option<u64> {
        match self {
            Source::Replicas { .. } => None,
            Source::Procedural { seed } => Some(*seed),
        }
    }

    /// The split, or `procedural series <seed>`: which episodes these are, for telling an
    /// evaluation's episodes from another's.
    pub fn name(&self) -> String {
        match self {
            Source::Replicas { split, .. } => split.clone(),
            Source::Procedural { seed } => format!("procedural series {seed}"),
        }
    }

    /// Episodes available; `None` for a procedural series, which is as long as asked.
    pub fn count(&self) -> Option<usize> {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => Some(replicas.trajectories(split).map_or(0, <[_]>::len)),
            Source::Procedural { .. } => None,
        }
    }

    /// The name of episode `k`: the trajectory key, or `procedural-<series>-<k>`.
    pub fn key(&self, k: usize) -> String {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => replicas
                .trajectories(split)
                .ok()
                .and_then(|all| all.get(k))
                .map_or_else(|| format!("{split}#{k}"), |t| t.key.clone()),
            Source::Procedural { seed } => format!("procedural-{seed}-{k}"),
        }
    }

    /// The ALFRED floor plan (scene number) of episode `k`; `None` for a procedural episode.
    pub fn scene(&self, k: usize) -> Option<i64> {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => replicas
                .trajectories(split)
                .ok()
                .and_then(|all| all.get(k))
                .map(|t| t.scene.scene_num),
            Source::Procedural { .. } => None,
        }
    }

    /// `episodes` without those of the floor plans `scenes` (a procedural episode has none).
    pub fn excluding_scenes(&self, episodes: Vec<usize>, scenes: &[i64]) -> Vec<usize> {
        episodes
            .into_iter()
            .filter(|&k| self.scene(k).is_none_or(|s| !scenes.contains(&s)))
            .collect()
    }

    /// The first `limit` (all for `None`) episodes of the floor plans `scenes`, in order.
    pub fn of_scenes(&self, scenes: &[i64], limit: Option<usize>) -> Vec<usize> {
        (0..self.count().unwrap_or(0))
            .filter(|&k| self.scene(k).is_some_and(|s| scenes.contains(&s)))
            .take(limit.unwrap_or(usize::MAX))
            .collect()
    }

    /// A description for reports and manifests (`trajectories of train`, `procedural
    /// episodes of series 1`).
    pub fn describe(&self) -> String {
        match self {
            Source::Replicas {
                split,
                excluded_scenes,
                ..
            } if !excluded_scenes.is_empty() => {
                let scenes: Vec<String> = excluded_scenes.iter().map(i64::to_string).collect();
                format!(
                    "trajectories of {split} without floor plans {}",
                    scenes.join(", ")
                )
            }
            Source::Replicas { split, .. } => format!("trajectories of {split}"),
            Source::Procedural { seed } => format!("procedural episodes of series {seed}"),
        }
    }

    /// `n` episodes spread evenly over the source (all of them for 0, which a procedural
    /// series refuses), so every floor plan and task type is represented.
    pub fn spread(&self, n: usize) -> Result<Vec<usize>, EpisodeError> {
        match (n, self.count()) {
            (0, None) => Err(EpisodeError::AllOfProcedural),
            (n, None) => Ok((0..n).collect()),
            (n, Some(all)) => Ok(spread_over(&self.kept((0..all).collect()), n)),
        }
    }

    /// `limit` episodes spread evenly over the trajectories of the floor plans `scenes` (all of
    /// them for `None`), or over the whole source as [`Source::spread_or`] without `scenes`.
    pub fn spread_over_scenes(
        &self,
        limit: Option<usize>,
        scenes: &[i64],
        default: usize,
    ) -> Result<Vec<usize>, EpisodeError> {
        match scenes.is_empty() {
            true => self.spread_or(limit, default),
            false => Ok(spread_over(
                &self.of_scenes(scenes, None),
                limit.unwrap_or(0),
            )),
        }
    }

    /// `limit` episodes spread evenly over the source (all of a split for `None`); a procedural
    /// series gives its first `limit` (its first `default` for `None`).
    pub fn spread_or(
        &self,
        limit: Option<usize>,
        default: usize,
    ) -> Result<Vec<usize>, EpisodeError> {
        let all = if self.is_alfred() { 0 } else { default };
        self.spread(limit.unwrap_or(all))
    }

    /// The same source with the trajectories of the floor plans `scenes` left out of
    /// [`Source::spread`] and [`Source::first`] (and named by [`Source::describe`]); a
    /// procedural source has no floor plans and is unchanged.
    pub fn without_scenes(self, scenes: &[i64]) -> Source {
        match self {
            Source::Replicas {
                replicas,
                split,
                mut excluded_scenes,
            } => {
                excluded_scenes.extend_from_slice(scenes);
                excluded_scenes.sort_unstable();
                excluded_scenes.dedup();
                Source::Replicas {
                    replicas,
                    split,
                    excluded_scenes,
                }
            }
            procedural => procedural,
        }
    }

    /// `episodes` without those of the floor plans the source leaves out.
    pub fn kept(&self, episodes: Vec<usize>) -> Vec<usize> {
        match self {
            Source::Replicas {
                excluded_scenes, ..
            } if !excluded_scenes.is_empty() => self.excluding_scenes(episodes, excluded_scenes),
            _ => episodes,
        }
    }

    /// The first `limit` episodes (all of a split without one; `default` of a procedural series
    /// without one).
    pub fn first(&self, limit: Option<usize>, default: usize) -> Vec<usize> {
        match (limit, self.count()) {
            (limit, Some(all)) => {
                let mut kept = self.kept((0..all).collect());
                kept.truncate(limit.unwrap_or(usize::MAX));
                kept
            }
            (Some(n), None) => (0..n).collect(),
            (None, None) => (0..default).collect(),
        }
    }

    /// The step-by-step instruction each annotation of episode `k` gives each subgoal, indexed
    /// `[annotation][subgoal]`; `None` where an annotation has no instruction of its own for a
    /// subgoal (ALFRED's last subgoal merged into the one before). A procedural episode has
    /// [`PROCEDURAL_ANNOTATIONS`] annotations of template language.
    pub fn instructions(&self, k: usize) -> Result<Vec<Vec<Option<String>>>, EpisodeError> {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => {
                let t = self.trajectory(replicas, split, k)?;
                Ok(t.annotations
                    .iter()
                    .map(|a| {
                        let mut out = vec![None; t.subgoals.len()];
                        for (i, &subgoal) in a.subgoal_of.iter().enumerate() {
                            if let (Some(slot), Some(text)) =
                                (out.get_mut(subgoal), a.text.instructions.get(i))
                            {
                                *slot = Some(text.clone());
                            }
                        }
                        out
                    })
                    .collect())
            }
            Source::Procedural { seed } => {
                let episode = self.procedural_episode(*seed, k)?;
                Ok(episode
                    .annotations
                    .iter()
                    .map(|a| a.instructions.iter().cloned().map(Some).collect())
                    .collect())
            }
        }
    }

    /// Trajectory `k` of `split` of `replicas`.
    fn trajectory<'r>(
        &self,
        replicas: &'r Replicas,
        split: &str,
        k: usize,
    ) -> Result<&'r Trajectory, EpisodeError> {
        let all = replicas.trajectories(split)?;
        all.get(k).ok_or_else(|| EpisodeError::NoEpisode {
            key: self.key(k),
            reason: format!("the split has {} trajectories", all.len()),
        })
    }

    /// Procedural episode `k` of series `seed`, with its annotations.
    fn procedural_episode(&self, seed: u64, k: usize) -> Result<SimEpisode, EpisodeError> {
        SimEpisode::procedural(seed, k, PROCEDURAL_ANNOTATIONS).map_err(|e| {
            EpisodeError::NoEpisode {
                key: self.key(k),
                reason: e.to_string(),
            }
        })
    }

    /// Each annotation's goal sentence and step-by-step instructions for episode `k`, in
    /// annotation order (what the flat baseline reads, concatenated).
    pub fn descriptions(&self, k: usize) -> Result<Vec<TaskDescription>, EpisodeError> {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => {
                let t = self.trajectory(replicas, split, k)?;
                Ok(t.annotations.iter().map(|a| a.text.clone()).collect())
            }
            Source::Procedural { seed } => {
                let episode = self.procedural_episode(*seed, k)?;
                Ok(episode.annotations)
            }
        }
    }

    /// Each annotation's goal sentence for episode `k`, in annotation order.
    pub fn goals(&self, k: usize) -> Result<Vec<String>, EpisodeError> {
        Ok(self.descriptions(k)?.into_iter().map(|d| d.goal).collect())
    }

    /// Walks episode `k`, calling `visit` at every state the expert acts from and at the final
    /// one. A visit that fails stops the walk with its error. Returns the number of states
    /// visited.
    pub fn walk<E>(
        &self,
        k: usize,
        mut visit: impl FnMut(&State<'_>) -> Result<(), E>,
    ) -> Result<usize, WalkError<E>> {
        match self {
            Source::Replicas {
                replicas, split, ..
            } => walk_replica(replicas, split, k, &self.key(k), &mut visit),
            Source::Procedural { seed } => walk_procedural(*seed, k, &mut visit),
        }
    }
}

/// Replays trajectory `k` of `split`, visiting each state.
fn walk_replica<E>(
    replicas: &Replicas,
    split: &str,
    k: usize,
    key: &str,
    visit: &mut impl FnMut(&State<'_>) -> Result<(), E>,
) -> Result<usize, WalkError<E>> {
    let all = replicas.trajectories(split).map_err(EpisodeError::from)?;
    let t = all.get(k).ok_or_else(|| EpisodeError::NoEpisode {
        key: key.to_string(),
        reason: format!("the split has {} trajectories", all.len()),
    })?;
    let plan = replicas
        .plan(t.scene.scene_num)
        .ok_or_else(|| EpisodeError::NoEpisode {
            key: key.to_string(),
            reason: format!("no floor plan {} was rebuilt", t.scene.scene_num),
        })?;
    let info = EpisodeInfo {
        index: k,
        key: t.key.clone(),
        task_type: t.task_type,
    };
    let targets: Vec<Option<ObjectClass>> = t
        .low_actions
        .iter()
        .map(|s| {
            s.target_id()
                .filter(|_| !s.action.is_navigation())
                .and_then(|id| ObjectClass::from_object_id(id).ok())
        })
        .collect();
    let next = next_targets(&targets);
    let mut failed = None;
    let mut visited = 0;
    let final_subgoal = t.subgoals.len().saturating_sub(1);
    replay_with(plan, t, t.low_actions.len(), |world, replayed| {
        let (step, interaction) = match replayed {
            ReplayStep::Navigate { step, .. } | ReplayStep::Unaimable { step, .. } => (step, None),
            ReplayStep::Interact {
                step, class, aimed, ..
            } => (
                step,
                Some(Interaction {
                    class,
                    target: aimed,
                }),
            ),
            ReplayStep::End { steps } => (steps, None),
        };
        let recorded = t.low_actions.get(step);
        let subgoal = recorded.map_or(final_subgoal, |s| s.high_idx);
        let state = State {
            episode: &info,
            step,
            subgoal,
            subgoal_kind: t
                .subgoals
                .get(subgoal)
                .map_or(SubgoalKind::NoOp, |s| s.kind),
            action: recorded.map(|s| s.action),
            interaction,
            next_target: next[step],
            world,
        };
        visited += 1;
        match visit(&state) {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                failed = Some(e);
                ControlFlow::Break(())
            }
        }
    });
    match failed {
        Some(e) => Err(WalkError::Visit(e)),
        None => Ok(visited),
    }
}

/// Runs the expert planner on procedural episode `k` of series `seed`, visiting each state.
fn walk_procedural<E>(
    seed: u64,
    k: usize,
    visit: &mut impl FnMut(&State<'_>) -> Result<(), E>,
) -> Result<usize, WalkError<E>> {
    let key = format!("procedural-{seed}-{k}");
    let episode = procedural_episode(seed, k).ok_or_else(|| EpisodeError::NoEpisode {
        key: key.clone(),
        reason: "no room of the series could host the task".into(),
    })?;
    let mut planned = episode.world.clone();
    let expert = run_expert(&mut planned, &episode.task).map_err(|e| EpisodeError::NoEpisode {
        key: key.clone(),
        reason: format!("the expert failed: {e}"),
    })?;
    let info = EpisodeInfo {
        index: k,
        key,
        task_type: Some(episode.task.task_type),
    };
    let mut world = episode.world;
    let aims: Vec<Option<Interaction>> = expert
        .actions
        .iter()
        .map(|(_, a)| match &a.target {
            Some(InteractionTarget::ObjectId(id)) => {
                let target = world.find(id);
                let class = target
                    .map(|h| world.object(h).class)
                    .or_else(|| ObjectClass::from_object_id(id).ok())?;
                Some(Interaction { class, target })
            }
            _ => None,
        })
        .collect();
    // The class of every aimed object, found in the start world or not (a slice exists only
    // once its object is cut, so the start world cannot find it).
    let targets: Vec<Option<ObjectClass>> = aims.iter().map(|a| a.map(|a| a.class)).collect();
    let next = next_targets(&targets);
    let plan = &episode.task.plan;
    for (step, (subgoal, action)) in expert.actions.iter().enumerate() {
        let state = State {
            episode: &info,
            step,
            subgoal: *subgoal,
            subgoal_kind: plan.get(*subgoal).map_or(SubgoalKind::NoOp, |s| s.kind()),
            action: Some(action.kind),
            // An object made during the episode (a slice) is found in the world it exists in.
            interaction: aims[step].map(|aim| Interaction {
                target: aim.target.or_else(|| match &action.target {
                    Some(InteractionTarget::ObjectId(id)) => world.find(id),
                    _ => None,
                }),
                ..aim
            }),
            next_target: next[step],
            world: &world,
        };
        visit(&state).map_err(WalkError::Visit)?;
        // The expert's actions succeed on the world they were planned on.
        let _ = world.step(action);
    }
    let steps = expert.actions.len();
    let state = State {
        episode: &info,
        step: steps,
        subgoal: plan.len(),
        subgoal_kind: SubgoalKind::NoOp,
        action: None,
        interaction: None,
        next_target: None,
        world: &world,
    };
    visit(&state).map_err(WalkError::Visit)?;
    Ok(steps + 1)
}

/// `n` of `pool` spread evenly (all of it for 0).
pub fn spread_over(pool: &[usize], n: usize) -> Vec<usize> {
    let take = if n == 0 {
        pool.len()
    } else {
        n.min(pool.len())
    };
    (0..take).map(|j| pool[j * pool.len() / take]).collect()
}
