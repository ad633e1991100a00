//! Deadlock (loop) detection over an observation history, with a seeded random escape: the
//! loop escape module (LEM) of the HACR paper (§3.2.4, Eq. 3), as a crate without dependencies.
//!
//! An embodied agent that navigates by a learned policy can get stuck repeating the same few
//! moves, e.g. turning on the spot or bumping into a wall. The module keeps a memory of the
//! agent's observations, notices when the latest ones repeat an earlier stretch, and then takes
//! a random navigation action instead of the proposed one, avoiding the action that kept the
//! loop going. Nothing here knows about tensors or simulators: the observation type `O` and the
//! action type `A` are the caller's own.
//!
//! # The rule
//!
//! Steps are numbered `0, 1, 2, ...` from the first observation after construction or
//! [`LoopDetector::reset`]; one observation `v_t` is pushed per navigation step `t`, with the
//! action `a_t` executed at that step. Let `W` be [`LoopEscapeConfig::window`] (10 by default)
//! and `n = t + 1` the number of observations stored after step `t`. Step `t` is a deadlock when
//!
//! 1. `n >= min_history` ([`LoopEscapeConfig::min_history`], `2W` by default and never less),
//!    and
//! 2. there is an end step `e` with `W - 1 <= e <= t - W` such that `v_{e-k}` is the same as
//!    `v_{t-k}` for every `k` in `0..W`,
//!
//! that is, the latest run `v_{t-W+1..=t}` repeats the earlier run `v_{e-W+1..=e}`, and the two
//! runs do not overlap. This is the paper's Eq. 3, `v_{t'+w} = v_{t-W+w}` for `w = 1..=W`, with
//! `t' = e - W`. Candidates are tried from `e = t - W` down to `e = W - 1` and the first match
//! is reported as a [`Deadlock`] with `step = t`, `matched_end = e` and `loop_action = a_e`; so
//! a loop of period `p` is reported with the smallest multiple of `p` that is at least `W` as
//! its [`period`](Deadlock::period) `t - e`. "The same" is `==` or a distance within a
//! tolerance ([`Similarity`]).
//!
//! On a deadlock, [`LoopDetector::escape`] draws an action uniformly from the caller's escape
//! set, leaving out `a_e` ([`LoopEscapeConfig::exclude_loop_action`]); if that leaves nothing,
//! it draws from the whole set. The draw replaces `a_t` in the history, so the history always
//! holds executed actions. The draws come from a SplitMix64 stream seeded by
//! [`LoopEscapeConfig::rng_seed`]: the same seed and calls give the same escapes, and
//! [`episode_seed`] derives one seed per episode.
//!
//! With [`LoopEscapeConfig::max_history`] set, only the latest `max_history` observations are
//! kept and `e` ranges over those still stored; step numbers keep counting.
//!
//! # Example
//!
//! A grid robot from another project, with its own observation and action types, whose policy
//! keeps turning left on the spot. Its headings repeat with period 4, so with `W = 10` the first
//! deadlock is at step 21, matching the run that ended at step 9 (a period of 12).
//!
//! ```
//! use hacr_loop_escape::{LoopDetector, LoopEscapeConfig};
//!
//! #[derive(Debug, Clone, Copy, PartialEq)]
//! struct GridObs {
//!     x: i32,
//!     y: i32,
//!     heading: u8,
//! }
//!
//! #[derive(Debug, Clone, Copy, PartialEq)]
//! enum Nav {
//!     MoveAhead,
//!     RotateLeft,
//!     RotateRight,
//! }
//!
//! impl GridObs {
//!     fn after(self, action: Nav) -> GridObs {
//!         let (dx, dy) = [(0, 1), (-1, 0), (0, -1), (1, 0)][usize::from(self.heading)];
//!         match action {
//!             Nav::MoveAhead => GridObs { x: self.x + dx, y: self.y + dy, ..self },
//!             Nav::RotateLeft => GridObs { heading: (self.heading + 1) % 4, ..self },
//!             Nav::RotateRight => GridObs { heading: (self.heading + 3) % 4, ..self },
//!         }
//!     }
//! }
//!
//! let escapes = [Nav::MoveAhead, Nav::RotateLeft, Nav::RotateRight];
//! let config = LoopEscapeConfig { rng_seed: 42, ..LoopEscapeConfig::default() };
//! let mut lem = LoopDetector::new(config)?;
//!
//! let mut robot = GridObs { x: 0, y: 0, heading: 0 };
//! let mut escaped = None;
//! for _ in 0..100 {
//!     // The stuck policy always proposes `RotateLeft`.
//!     let decision = lem.step(robot, Nav::RotateLeft, &escapes);
//!     robot = robot.after(decision.action);
//!     if let Some(deadlock) = decision.deadlock {
//!         escaped = Some((deadlock, decision.action));
//!         break;
//!     }
//! }
//!
//! let (deadlock, action) = escaped.expect("the spin is detected");
//! assert_eq!((deadlock.step, deadlock.matched_end, deadlock.period()), (21, 9, 12));
//! assert_eq!(deadlock.loop_action, Nav::RotateLeft);
//! assert_ne!(action, Nav::RotateLeft);
//! assert_eq!(lem.action_at(21), Some(action));
//! assert_eq!(lem.stats().detections, 1);
//! # Ok::<(), hacr_loop_escape::ConfigError>(())
//! ```
//!
//! Feature vectors compared within a tolerance use [`LoopDetector::with_metric`] (Euclidean
//! distance, [`ObservationDistance`]) or [`LoopDetector::with_distance`] (any closure):
//!
//! ```
//! use hacr_loop_escape::{LoopDetector, LoopEscapeConfig, Similarity};
//!
//! let config = LoopEscapeConfig {
//!     similarity: Similarity::Distance { tolerance: 0.1 },
//!     ..LoopEscapeConfig::with_window(3)
//! };
//! let mut lem = LoopDetector::<Vec<f32>, u8>::with_metric(config)?;
//! let mut found = None;
//! for t in 0..8 {
//!     // Stuck in front of a wall: the same view, up to a little sensor noise.
//!     let noise = if t % 2 == 0 { 0.01 } else { -0.01 };
//!     found = found.or(lem.push(vec![0.5 + noise, 0.25], 0));
//! }
//! assert_eq!(found.map(|d| d.step), Some(5));
//! # Ok::<(), hacr_loop_escape::ConfigError>(())
//! ```

mod config;
mod detector;
mod distance;
mod obstruction;
mod rng;

pub use crate::{
    config::{ConfigError, LoopEscapeConfig, Similarity},
    detector::{Deadlock, Decision, LoopDetector, Stats},
    distance::ObservationDistance,
    obstruction::evade_obstruction,
    rng::episode_seed,
};
