//! The simulator behind the `Environment` trait: policies see RGB frames and failures; experts
//! and tests reach the world through [`SimEnvironment::oracle`].

use hacr_types::{
    Action, Environment, Observation, PddlParams, RgbFrame, TaskDescription, TaskType,
};

use crate::expert::ProceduralEpisode;
use crate::goals::goal_progress;
use crate::render::{panorama, render, Frame};
use crate::world::World;

/// Why an episode could not start.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    /// The episode's start state breaks a world invariant.
    #[error("the episode's start state is inconsistent: {0}")]
    BadStart(String),
}

/// An episode the simulator runs: a start state, the task whose goal conditions judge it, and
/// its language. Procedural episodes and ALFRED replicas ([`crate::Replicas`]) both become one.
#[derive(Debug, Clone, PartialEq)]
pub struct SimEpisode {
    /// The start state.
    pub world: World,
    /// Task type and `pddl_params`; `None` in test splits, whose goals are hidden.
    pub task: Option<(TaskType, PddlParams)>,
    /// The goal and step-by-step instructions of each annotation (ALFRED's human ones for
    /// replicas; none for a procedural episode, whose language comes with its export).
    pub annotations: Vec<TaskDescription>,
}

impl From<&ProceduralEpisode> for SimEpisode {
    fn from(e: &ProceduralEpisode) -> SimEpisode {
        SimEpisode {
            world: e.world.clone(),
            task: Some((e.task.task_type, e.task.params.clone())),
            annotations: Vec::new(),
        }
    }
}

/// A simulator running one episode at a time, rendering `size` x `size` frames.
#[derive(Debug, Clone)]
pub struct SimEnvironment {
    size: usize,
    state: Option<(World, Option<(TaskType, PddlParams)>)>,
}

fn rgb(frame: Frame) -> RgbFrame {
    RgbFrame {
        size: frame.size,
        pixels: frame.rgb,
    }
}

impl SimEnvironment {
    /// An environment rendering frames of `size` pixels (300 is ALFRED's).
    pub fn new(size: usize) -> SimEnvironment {
        SimEnvironment { size, state: None }
    }

    /// The world itself, for experts, tests and the mask oracle; not for policies.
    ///
    /// # Panics
    /// Before the first reset.
    pub fn oracle(&self) -> &World {
        &self
            .state
            .as_ref()
            .expect("reset the environment before asking the oracle")
            .0
    }

    fn world(&self) -> &World {
        self.oracle()
    }

    fn observe(&self, failure: Option<String>) -> Observation {
        let world = self.world();
        Observation {
            rgb: rgb(render(world, world.agent.pose, self.size, &world.palette())),
            failure,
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
        self.state = Some((episode.world.clone(), episode.task.clone()));
        Ok(self.observe(None))
    }

    fn step(&mut self, action: &Action) -> Observation {
        let (world, _) = self
            .state
            .as_mut()
            .expect("reset the environment before stepping");
        let failure = world.step(action).err().map(|f| f.to_string());
        self.observe(failure)
    }

    fn panorama(&self) -> [RgbFrame; 5] {
        panorama(self.world(), self.size).map(rgb)
    }

    fn goal_progress(&self) -> (usize, usize) {
        let (world, task) = self.state.as_ref().expect("reset the environment first");
        task.as_ref().map_or((0, 0), |(task_type, params)| {
            let p = goal_progress(world, *task_type, params);
            (p.satisfied, p.total)
        })
    }
}
