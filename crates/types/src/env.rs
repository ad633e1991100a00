//! The interface between an agent and a world: what a policy may see and do.
//!
//! A policy gets RGB frames and whether its last action failed; it acts with [`Action`]s. What
//! the world knows beyond that (object ids, poses) stays behind each environment's own oracle
//! API, for experts and tests. Masks reach a policy only through an
//! [`ObjectMasker`](crate::ObjectMasker); the ground-truth instances of a view
//! ([`InstanceFrame`]) are in an [`Observation`] only when the environment was asked for them,
//! for the oracle masker of perfect-perception runs.
//!
//! The episode's bookkeeping is the environment's: it counts steps and failed actions against a
//! [`Budget`] (ALFRED's: 1,000 steps, 10 failed actions) with an [`EpisodeBudget`] and says in
//! every [`Step`] whether the episode goes on.

use std::collections::BTreeMap;

use crate::{Action, ActionFailure, Mask, ObjectClass, Pose};

/// An RGB frame as a policy sees it: `size` x `size`, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbFrame {
    /// Width and height in pixels.
    pub size: usize,
    /// Row-major pixels.
    pub pixels: Vec<[u8; 3]>,
}

/// An RGB picture to look at (frames side by side, a masker's miss): `width` x `height`
/// pixels, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Picture {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major pixels.
    pub pixels: Vec<[u8; 3]>,
}

/// Instance id of pixels showing no object (floor, walls, obstacles, nothing).
pub const NO_INSTANCE: u32 = 0;

/// The ground-truth instances of a view: which object instance each pixel shows, and the class
/// of each instance. Instance ids are an environment's own names for its objects ([`NO_INSTANCE`]
/// where no object shows); only their equality means anything to a consumer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceFrame {
    /// Width and height in pixels.
    pub size: usize,
    /// The instance id at each pixel, row-major.
    pub ids: Vec<u32>,
    /// The class of every instance id that shows in `ids`.
    pub classes: BTreeMap<u32, ObjectClass>,
}

impl InstanceFrame {
    /// The class of instance `id`, `None` for [`NO_INSTANCE`] or an id the frame does not show.
    pub fn class_of(&self, id: u32) -> Option<ObjectClass> {
        self.classes.get(&id).copied()
    }

    /// The class index at every pixel (0, background, where no object shows), row-major.
    pub fn pixel_classes(&self) -> Vec<u32> {
        self.ids
            .iter()
            .map(|&id| self.class_of(id).map_or(0, |c| c.index() as u32))
            .collect()
    }

    /// The pixels of instance `id` as a mask, and their number.
    pub fn mask_of(&self, id: u32) -> (Mask, usize) {
        let mut mask = Mask::empty(self.size);
        let mut area = 0;
        for (i, &seen) in self.ids.iter().enumerate() {
            if seen == id {
                mask.set(i / self.size, i % self.size, true);
                area += 1;
            }
        }
        (mask, area)
    }
}

/// A distinct colour for each instance id, for pictures of instance frames and proposals
/// (black for [`NO_INSTANCE`]).
pub fn false_colour(id: u32) -> [u8; 3] {
    if id == NO_INSTANCE {
        return [0, 0, 0];
    }
    let h = crate::fnv1a_64(&id.to_le_bytes());
    [
        (h >> 8) as u8 | 0x40,
        (h >> 16) as u8 | 0x40,
        (h >> 24) as u8 | 0x40,
    ]
}

/// What a policy receives after a reset or a step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Observation {
    /// The egocentric view.
    pub rgb: RgbFrame,
    /// Why the last action failed, if it did (ALFRED counts failed actions against a budget).
    pub failure: Option<ActionFailure>,
    /// The ground-truth instances of the egocentric view, when the environment was asked for
    /// them (the oracle masker reads them); `None` otherwise.
    pub instances: Option<InstanceFrame>,
}

/// One of the five panoramic views, in the order every crate stores them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum View {
    /// The egocentric view.
    Ego,
    /// The view after RotateLeft.
    Left,
    /// The view after RotateRight.
    Right,
    /// The view after LookUp.
    Up,
    /// The view after LookDown.
    Down,
}

impl View {
    /// The five views in their one stored order.
    pub const ALL: [View; 5] = [View::Ego, View::Left, View::Right, View::Up, View::Down];

    /// The view's name (`ego`, `left`, `right`, `up`, `down`).
    pub fn name(self) -> &'static str {
        match self {
            View::Ego => "ego",
            View::Left => "left",
            View::Right => "right",
            View::Up => "up",
            View::Down => "down",
        }
    }

    /// The position of this view in [`View::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The camera pose of this view from the agent's `pose`: a quarter turn left or right, or
    /// the horizon 15 degrees up or down, without moving the agent.
    pub fn pose(self, pose: Pose) -> Pose {
        let turn = |d: i32| Pose {
            rotation: (pose.rotation + d).rem_euclid(360),
            ..pose
        };
        let look = |d: i32| Pose {
            horizon: pose.horizon + d,
            ..pose
        };
        match self {
            View::Ego => pose,
            View::Left => turn(-90),
            View::Right => turn(90),
            View::Up => look(-15),
            View::Down => look(15),
        }
    }
}

/// Something seen in each of the five panoramic views.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Panorama<T> {
    /// The egocentric view.
    pub ego: T,
    /// The view after RotateLeft.
    pub left: T,
    /// The view after RotateRight.
    pub right: T,
    /// The view after LookUp.
    pub up: T,
    /// The view after LookDown.
    pub down: T,
}

impl<T> Panorama<T> {
    /// A panorama whose view `v` is `f(v)`, computed in [`View::ALL`]'s order.
    pub fn from_fn(f: impl FnMut(View) -> T) -> Panorama<T> {
        Panorama::from_array(View::ALL.map(f))
    }

    /// The panorama of views given in [`View::ALL`]'s order.
    pub fn from_array([ego, left, right, up, down]: [T; 5]) -> Panorama<T> {
        Panorama {
            ego,
            left,
            right,
            up,
            down,
        }
    }

    /// The view `view`.
    pub fn get(&self, view: View) -> &T {
        match view {
            View::Ego => &self.ego,
            View::Left => &self.left,
            View::Right => &self.right,
            View::Up => &self.up,
            View::Down => &self.down,
        }
    }

    /// Each view through `f`.
    pub fn map<U>(self, f: impl FnMut(T) -> U) -> Panorama<U> {
        Panorama::from_array(self.into_array().map(f))
    }

    /// The views in [`View::ALL`]'s order.
    pub fn into_array(self) -> [T; 5] {
        [self.ego, self.left, self.right, self.up, self.down]
    }

    /// The views in [`View::ALL`]'s order, by reference.
    pub fn as_array(&self) -> [&T; 5] {
        [&self.ego, &self.left, &self.right, &self.up, &self.down]
    }
}

/// How long an episode may run: ALFRED's evaluation stops after `max_steps` actions reached
/// the environment, or when the `max_failures`-th failed action happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Budget {
    /// Actions (failed ones included, `Stop` not) before the episode is cut off.
    pub max_steps: usize,
    /// Failed actions that end the episode.
    pub max_failures: usize,
}

impl Default for Budget {
    /// ALFRED's leaderboard limits: 1,000 steps, 10 failed actions.
    fn default() -> Budget {
        Budget {
            max_steps: 1000,
            max_failures: 10,
        }
    }
}

/// Whether an episode goes on after a step, and if not, why it ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum EpisodeStatus {
    /// The agent may act again.
    Running,
    /// The agent sent `Stop`.
    Stopped,
    /// The step budget is spent.
    OutOfSteps,
    /// The failure budget is spent.
    TooManyFailures,
}

impl EpisodeStatus {
    /// Whether the episode has ended.
    pub fn is_over(self) -> bool {
        self != EpisodeStatus::Running
    }
}

/// The bookkeeping of one episode against its [`Budget`], in ALFRED's order: `Stop` ends the
/// episode without counting; an action counts one step; a failed one also counts one failure,
/// and the episode ends at the `max_failures`-th failure or when `max_steps` steps are done.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodeBudget {
    budget: Budget,
    steps: usize,
    failures: usize,
    status: EpisodeStatus,
}

impl EpisodeBudget {
    /// A fresh episode under `budget`.
    pub fn new(budget: Budget) -> EpisodeBudget {
        EpisodeBudget {
            budget,
            steps: 0,
            failures: 0,
            status: EpisodeStatus::Running,
        }
    }

    /// Records `Stop`.
    pub fn stop(&mut self) -> EpisodeStatus {
        self.status = EpisodeStatus::Stopped;
        self.status
    }

    /// Records one action that reached the world, failed or not.
    pub fn record(&mut self, failed: bool) -> EpisodeStatus {
        self.steps += 1;
        self.failures += usize::from(failed);
        self.status = if self.failures >= self.budget.max_failures {
            EpisodeStatus::TooManyFailures
        } else if self.steps >= self.budget.max_steps {
            EpisodeStatus::OutOfSteps
        } else {
            EpisodeStatus::Running
        };
        self.status
    }

    /// Where the episode stands.
    pub fn status(&self) -> EpisodeStatus {
        self.status
    }

    /// Actions that reached the world so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Failed actions so far.
    pub fn failures(&self) -> usize {
        self.failures
    }
}

/// What a step returns: the observation after the action, and whether the episode goes on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Step {
    /// What the agent sees now (the failure of the action, if it failed).
    pub observation: Observation,
    /// Whether the episode goes on.
    pub status: EpisodeStatus,
}

/// Satisfied and total goal conditions of an episode's state (ALFRED's `s` and `ts`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GoalProgress {
    /// Conditions met (`s`).
    pub satisfied: usize,
    /// Conditions in the task (`ts`).
    pub total: usize,
}

impl GoalProgress {
    /// Whether every condition is met.
    pub fn success(self) -> bool {
        self.satisfied == self.total
    }
}

/// A world an agent acts in, episode by episode.
pub trait Environment {
    /// What `reset` starts.
    type Episode;
    /// Why an episode could not be started, or why a call came at the wrong time (before a
    /// reset, after the episode ended).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Starts `episode` and returns the first observation.
    fn reset(&mut self, episode: &Self::Episode) -> Result<Observation, Self::Error>;

    /// Performs one action and counts it against the episode's budget. A refused action is a
    /// normal outcome, reported in the observation; `Stop` ends the episode and is no failure.
    fn step(&mut self, action: &Action) -> Result<Step, Self::Error>;

    /// The five panoramic views of the current pose, rendered without moving.
    fn panorama(&mut self) -> Result<Panorama<RgbFrame>, Self::Error>;

    /// Goal conditions met and in total, on the current state.
    fn goal_progress(&self) -> Result<GoalProgress, Self::Error>;
}
