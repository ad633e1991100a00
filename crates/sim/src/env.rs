//! The simulator behind the `Environment` trait: policies see RGB frames and typed failures;
//! experts and tests reach the world through [`SimEnvironment::oracle`].

use hacr_types::{
    Action, Budget, Environment, EpisodeBudget, EpisodeStatus, GoalProgress, LowAction,
    Observation, Panorama, PddlParams, RgbFrame, Step, SubgoalKind, TaskDescription, TaskType,
    View,
};

use crate::expert::{procedural_episode, run_expert, ProceduralEpisode};
use crate::export::export_episode;
use crate::goals::goal_progress;
use crate::render::{render, Frame};
use crate::world::World;

/// Why an episode could not start, or why the environment was asked at the wrong time.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    /// The episode's start state breaks a world invariant.
    #[error("the episode's start state is inconsistent: {0}")]
    BadStart(String),
    /// A step, panorama or goal query before the first reset.
    #[error("no episode is running: reset the environment first")]
    NotStarted,
    /// A step after the episode ended.
    #[error("the episode is over ({0:?}): reset the environment for another")]
    EpisodeOver(EpisodeStatus),
}

/// Why a procedural episode could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProceduralError {
    /// No room of the series could host the task.
    #[error("episode {index} of series {seed}: no room could host the task")]
    NoRoom {
        /// The series.
        seed: u64,
        /// The episode's index.
        index: usize,
    },
    /// The expert planner could not solve the task.
    #[error("episode {index} of series {seed}: the expert failed: {reason}")]
    ExpertFailed {
        /// The series.
        seed: u64,
        /// The episode's index.
        index: usize,
        /// Why, in words.
        reason: String,
    },
}

/// What the expert did in an episode: its high-level plan and its low actions, each with the
/// index of the subgoal it belongs to. Its length is the `L*` of ALFRED's path-weighted metrics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExpertPlan {
    /// The subgoal types of the plan, without the final `NoOp`.
    pub subgoals: Vec<SubgoalKind>,
    /// The low actions with the index of their subgoal.
    pub actions: Vec<(usize, LowAction)>,
}

impl ExpertPlan {
    /// The expert's path length: its number of low actions.
    pub fn path_length(&self) -> usize {
        self.actions.len()
    }
}

/// An episode the simulator runs: a start state, the task whose goal conditions judge it, its
/// language and what the expert did. Procedural episodes ([`SimEpisode::procedural`]) and ALFRED
/// replicas ([`crate::Replicas::episode`]) both become one.
#[derive(Debug, Clone, PartialEq)]
pub struct SimEpisode {
    /// ALFRED's `task_id` (`trial_...`; `trial_P<series>_<index>` for a procedural episode).
    pub task_id: String,
    /// The start state.
    pub world: World,
    /// Task type and `pddl_params`; `None` in test splits, whose goals are hidden.
    pub task: Option<(TaskType, PddlParams)>,
    /// The goal and step-by-step instructions of each annotation (ALFRED's human ones for
    /// replicas, template language for procedural episodes).
    pub annotations: Vec<TaskDescription>,
    /// What the expert did; `None` where no expert is known (test splits).
    pub expert: Option<ExpertPlan>,
}

impl SimEpisode {
    /// Episode `index` of the procedural series `seed`, solved by the expert planner, with
    /// `annotations` annotations of template language (those its ALFRED export carries).
    pub fn procedural(
        seed: u64,
        index: usize,
        annotations: usize,
    ) -> Result<SimEpisode, ProceduralError> {
        let episode =
            procedural_episode(seed, index).ok_or(ProceduralError::NoRoom { seed, index })?;
        let failed = |reason: String| ProceduralError::ExpertFailed {
            seed,
            index,
            reason,
        };
        let mut world = episode.world.clone();
        let trajectory =
            run_expert(&mut world, &episode.task).map_err(|e| failed(e.to_string()))?;
        if !trajectory.success {
            return Err(failed(format!(
                "goal conditions {}/{} after the plan",
                trajectory.satisfied, trajectory.total
            )));
        }
        let exported = export_episode(&episode, &trajectory, seed, index, annotations);
        Ok(SimEpisode {
            task_id: exported.task_id,
            world: episode.world.clone(),
            task: Some((episode.task.task_type, episode.task.params.clone())),
            annotations: exported.annotations,
            expert: Some(ExpertPlan {
                subgoals: episode.task.plan.iter().map(|s| s.kind()).collect(),
                actions: trajectory
                    .actions
                    .iter()
                    .map(|(subgoal, a)| (*subgoal, a.kind))
                    .collect(),
            }),
        })
    }
}

impl From<&ProceduralEpisode> for SimEpisode {
    /// The episode of a procedural task without its expert or language (for tests that drive
    /// the environment themselves).
    fn from(e: &ProceduralEpisode) -> SimEpisode {
        SimEpisode {
            task_id: String::new(),
            world: e.world.clone(),
            task: Some((e.task.task_type, e.task.params.clone())),
            annotations: Vec::new(),
            expert: None,
        }
    }
}

/// A simulator running one episode at a time, rendering `size` x `size` frames and counting each
/// episode's steps and failed actions against its [`Budget`].
#[derive(Debug, Clone)]
pub struct SimEnvironment {
    size: usize,
    budget: Budget,
    instances: bool,
    state: Option<Running>,
}

/// The episode being run.
#[derive(Debug, Clone)]
struct Running {
    world: World,
    task: Option<(TaskType, PddlParams)>,
    bookkeeping: EpisodeBudget,
    /// The ego view of the current state, as the last reset or step rendered it.
    ego: Frame,
}

impl SimEnvironment {
    /// An environment rendering frames of `size` pixels (300 is ALFRED's), with ALFRED's budget
    /// and no ground-truth instances in its observations.
    pub fn new(size: usize) -> SimEnvironment {
        SimEnvironment {
            size,
            budget: Budget::default(),
            instances: false,
            state: None,
        }
    }

    /// The same environment with another episode budget, from the next reset on.
    pub fn with_budget(self, budget: Budget) -> SimEnvironment {
        SimEnvironment { budget, ..self }
    }

    /// The same environment adding the ground-truth instances of the ego view to every
    /// observation, for the oracle masker of perfect-perception runs.
    pub fn with_instances(self) -> SimEnvironment {
        SimEnvironment {
            instances: true,
            ..self
        }
    }

    /// The world itself, for experts, tests and diagnostics; not for policies.
    pub fn oracle(&self) -> Result<&World, EnvError> {
        Ok(&self.running()?.world)
    }

    /// Steps and failures of the running episode so far.
    pub fn bookkeeping(&self) -> Result<&EpisodeBudget, EnvError> {
        Ok(&self.running()?.bookkeeping)
    }

    fn running(&self) -> Result<&Running, EnvError> {
        self.state.as_ref().ok_or(EnvError::NotStarted)
    }

    fn render_ego(&self, world: &World) -> Frame {
        render(world, world.agent.pose, self.size, &world.palette())
    }

    fn observe(
        &self,
        running: &Running,
        failure: Option<hacr_types::ActionFailure>,
    ) -> Observation {
        Observation {
            rgb: running.ego.rgb_frame(),
            failure,
            instances: self
                .instances
                .then(|| running.ego.instance_frame(&running.world)),
        }
    }
}

impl Environment for SimEnvironment {
    type Episode = SimEpisode;
    type Error = EnvError;

    fn reset(&mut self, episode: &SimEpisode) -> Result<Observation, EnvError> {
        episode
            .world
            .check_invariants()
            .map_err(EnvError::BadStart)?;
        let running = Running {
            ego: self.render_ego(&episode.world),
            world: episode.world.clone(),
            task: episode.task.clone(),
            bookkeeping: EpisodeBudget::new(self.budget),
        };
        let observation = self.observe(&running, None);
        self.state = Some(running);
        Ok(observation)
    }

    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let mut running = self.state.take().ok_or(EnvError::NotStarted)?;
        let status = running.bookkeeping.status();
        if status.is_over() {
            self.state = Some(running);
            return Err(EnvError::EpisodeOver(status));
        }
        if action.kind == LowAction::Stop {
            let status = running.bookkeeping.stop();
            let observation = self.observe(&running, None);
            self.state = Some(running);
            return Ok(Step {
                observation,
                status,
            });
        }
        let failure = running.world.step(action).err();
        let status = running.bookkeeping.record(failure.is_some());
        // A failed action leaves the world as it was, so its frame is still the current one.
        if failure.is_none() {
            running.ego = self.render_ego(&running.world);
        }
        let observation = self.observe(&running, failure);
        self.state = Some(running);
        Ok(Step {
            observation,
            status,
        })
    }

    fn panorama(&mut self) -> Result<Panorama<RgbFrame>, EnvError> {
        let running = self.running()?;
        let world = &running.world;
        let palette = world.palette();
        Ok(Panorama::from_fn(|view| match view {
            View::Ego => running.ego.rgb_frame(),
            _ => render(world, view.pose(world.agent.pose), self.size, &palette).into_rgb_frame(),
        }))
    }

    fn goal_progress(&self) -> Result<GoalProgress, EnvError> {
        let running = self.running()?;
        Ok(running.task.as_ref().map_or(
            GoalProgress {
                satisfied: 0,
                total: 0,
            },
            |(task_type, params)| goal_progress(&running.world, *task_type, params),
        ))
    }
}
