//! The interface between an agent and a world: what a policy may see and do.
//!
//! A policy gets RGB frames and whether its last action failed; it acts with [`Action`]s. What
//! the world knows beyond that (object ids, poses, instance masks) stays behind each
//! environment's own oracle API, for experts and tests; masks reach a policy only through an
//! [`ObjectMasker`](crate::ObjectMasker).

use crate::Action;

/// An RGB frame as a policy sees it: `size` x `size`, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbFrame {
    /// Width and height in pixels.
    pub size: usize,
    /// Row-major pixels.
    pub pixels: Vec<[u8; 3]>,
}

/// What a policy receives after a reset or a step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Observation {
    /// The egocentric view.
    pub rgb: RgbFrame,
    /// Why the last action failed, if it did (ALFRED counts failed actions against a budget).
    pub failure: Option<String>,
}

/// A world an agent acts in, episode by episode.
pub trait Environment {
    /// What `reset` starts.
    type Episode;
    /// Why an episode could not be started.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Starts `episode` and returns the first observation.
    fn reset(&mut self, episode: &Self::Episode) -> Result<Observation, Self::Error>;

    /// Performs one action. A refused action is a normal outcome, reported in the observation.
    fn step(&mut self, action: &Action) -> Observation;

    /// The five panoramic views of the current pose (ego, RotateLeft, RotateRight, LookUp,
    /// LookDown), rendered without moving.
    fn panorama(&self) -> [RgbFrame; 5];

    /// Goal conditions met and in total, on the current state.
    fn goal_progress(&self) -> (usize, usize);
}
