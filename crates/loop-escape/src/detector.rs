//! The [`LoopDetector`]: the observation memory, the deadlock check and the seeded escape.

use std::collections::VecDeque;
use std::fmt;

use crate::config::{ConfigError, LoopEscapeConfig, Similarity};
use crate::distance::ObservationDistance;
use crate::rng::{episode_seed, SplitMix64};

/// A boxed caller-given distance between two observations.
type BoxedDistance<O> = Box<dyn Fn(&O, &O) -> f64 + Send + Sync>;

/// How the detector decides that two observations are the same.
enum Matcher<O> {
    /// Equality, through `PartialEq::eq`.
    Equal(fn(&O, &O) -> bool),
    /// A distance given as a function pointer, e.g. [`ObservationDistance::distance`].
    Metric {
        distance: fn(&O, &O) -> f64,
        tolerance: f64,
    },
    /// A distance given as a closure.
    Closure {
        distance: BoxedDistance<O>,
        tolerance: f64,
    },
}

impl<O> Matcher<O> {
    /// Whether `a` and `b` count as the same observation; a `NaN` distance never does.
    fn same(&self, a: &O, b: &O) -> bool {
        match self {
            Self::Equal(eq) => eq(a, b),
            Self::Metric {
                distance,
                tolerance,
            } => distance(a, b) <= *tolerance,
            Self::Closure {
                distance,
                tolerance,
            } => distance(a, b) <= *tolerance,
        }
    }

    /// A short name of the comparison, for `Debug`.
    fn describe(&self) -> String {
        match self {
            Self::Equal(_) => "equality".to_string(),
            Self::Metric { tolerance, .. } => format!("distance <= {tolerance} (metric)"),
            Self::Closure { tolerance, .. } => format!("distance <= {tolerance} (closure)"),
        }
    }
}

/// The tolerance that a distance-based detector uses for a similarity rule.
fn tolerance_of(similarity: Similarity) -> f64 {
    match similarity {
        Similarity::Exact => 0.0,
        Similarity::Distance { tolerance } => tolerance,
    }
}

/// A detected deadlock: the latest `window` observations repeat an earlier run.
///
/// Steps are counted from 0 at the first observation after construction or the last reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Deadlock<A> {
    /// `t`: the step of the latest observation, whose run `t - W + 1 ..= t` repeats.
    pub step: usize,
    /// `e`: the last step of the matched earlier run `e - W + 1 ..= e`, with `e <= t - W`.
    pub matched_end: usize,
    /// The action recorded at step `matched_end`, which led on into the loop.
    pub loop_action: A,
}

impl<A> Deadlock<A> {
    /// The loop length seen: `step - matched_end`, at least the window.
    pub fn period(&self) -> usize {
        self.step - self.matched_end
    }
}

/// What [`LoopDetector::step`] decided for one navigation step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Decision<A> {
    /// The action to execute: the escape action on a deadlock, otherwise the proposed one.
    pub action: A,
    /// The deadlock detected at this step, if any.
    pub deadlock: Option<Deadlock<A>>,
}

/// Counters for logging, totalled over the detector's life (resets do not clear them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Stats {
    /// Observations pushed.
    pub observations: u64,
    /// Pushes at which a deadlock was detected.
    pub detections: u64,
    /// Escape actions drawn.
    pub escapes: u64,
    /// Escapes drawn from the full escape set because every entry was the loop action.
    pub fallbacks: u64,
}

/// Deadlock detection over a memory of observations, with a seeded random escape.
///
/// `O` is the caller's observation type and `A` its action type. Push one observation and the
/// action chosen for it at every navigation step; see the [crate documentation](crate) for the
/// exact rule.
pub struct LoopDetector<O, A> {
    /// The validated configuration.
    config: LoopEscapeConfig,
    /// The observation comparison.
    matcher: Matcher<O>,
    /// The stored `(observation, executed action)` pairs, oldest first.
    history: VecDeque<(O, A)>,
    /// The step of `history[0]`; above 0 only once `max_history` has dropped observations.
    first_step: usize,
    /// The escape draws.
    rng: SplitMix64,
    /// Lifetime counters.
    stats: Stats,
}

impl<O, A> fmt::Debug for LoopDetector<O, A> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LoopDetector")
            .field("config", &self.config)
            .field("comparison", &self.matcher.describe())
            .field("stored", &self.history.len())
            .field("steps", &(self.first_step + self.history.len()))
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<O: PartialEq, A: Copy + PartialEq> LoopDetector<O, A> {
    /// A detector comparing observations with `==`.
    ///
    /// # Errors
    ///
    /// The error of [`LoopEscapeConfig::validate`], or [`ConfigError::DistanceUnavailable`] if
    /// the similarity is [`Similarity::Distance`], which needs
    /// [`with_distance`](Self::with_distance) or [`with_metric`](Self::with_metric).
    pub fn new(config: LoopEscapeConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        if let Similarity::Distance { .. } = config.similarity {
            return Err(ConfigError::DistanceUnavailable);
        }
        Ok(Self::build(config, Matcher::Equal(O::eq)))
    }
}

impl<O: ObservationDistance, A: Copy + PartialEq> LoopDetector<O, A> {
    /// A detector comparing observations with their [`ObservationDistance`]: the same when
    /// the distance is at most the tolerance, or exactly `0.0` under [`Similarity::Exact`].
    ///
    /// # Errors
    ///
    /// The error of [`LoopEscapeConfig::validate`].
    pub fn with_metric(config: LoopEscapeConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let tolerance = tolerance_of(config.similarity);
        Ok(Self::build(
            config,
            Matcher::Metric {
                distance: O::distance,
                tolerance,
            },
        ))
    }
}

impl<O, A: Copy + PartialEq> LoopDetector<O, A> {
    /// A detector comparing observations with a caller-given distance: the same when
    /// `distance(a, b)` is at most the tolerance, or exactly `0.0` under [`Similarity::Exact`].
    ///
    /// # Errors
    ///
    /// The error of [`LoopEscapeConfig::validate`].
    pub fn with_distance<F>(config: LoopEscapeConfig, distance: F) -> Result<Self, ConfigError>
    where
        F: Fn(&O, &O) -> f64 + Send + Sync + 'static,
    {
        config.validate()?;
        let tolerance = tolerance_of(config.similarity);
        Ok(Self::build(
            config,
            Matcher::Closure {
                distance: Box::new(distance),
                tolerance,
            },
        ))
    }

    /// Assembles a detector from a validated configuration.
    fn build(config: LoopEscapeConfig, matcher: Matcher<O>) -> Self {
        Self {
            config,
            matcher,
            history: VecDeque::new(),
            first_step: 0,
            rng: SplitMix64::new(config.rng_seed),
            stats: Stats::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &LoopEscapeConfig {
        &self.config
    }

    /// The lifetime counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// How many observations are stored now (at most `max_history`).
    pub fn len(&self) -> usize {
        self.history.len()
    }

    /// Whether no observation is stored.
    pub fn is_empty(&self) -> bool {
        self.history.is_empty()
    }

    /// How many observations were pushed since construction or the last reset; the next push
    /// is step `steps()`.
    pub fn steps(&self) -> usize {
        self.first_step + self.history.len()
    }

    /// The observation stored for `step`, if it is still in memory.
    pub fn observation_at(&self, step: usize) -> Option<&O> {
        self.slot(step).map(|(observation, _)| observation)
    }

    /// The action recorded for `step` (the executed one after an escape), if still in memory.
    pub fn action_at(&self, step: usize) -> Option<A> {
        self.slot(step).map(|&(_, action)| action)
    }

    /// The stored pair of `step`, if still in memory.
    fn slot(&self, step: usize) -> Option<&(O, A)> {
        step.checked_sub(self.first_step)
            .and_then(|index| self.history.get(index))
    }

    /// Records the observation of the next step and the action chosen for it, then checks for
    /// a deadlock and returns it.
    ///
    /// Record the action you intend to execute; if it is replaced by [`escape`](Self::escape),
    /// the history is updated to the escape action. Beyond `max_history` the oldest observation
    /// is dropped first.
    pub fn push(&mut self, observation: O, action: A) -> Option<Deadlock<A>> {
        if self.config.max_history == Some(self.history.len()) {
            self.history.pop_front();
            self.first_step += 1;
        }
        self.history.push_back((observation, action));
        self.stats.observations += 1;
        let deadlock = self.check();
        if deadlock.is_some() {
            self.stats.detections += 1;
        }
        deadlock
    }

    /// Whether the latest step is a deadlock, without changing anything (not even the counters).
    ///
    /// Of several matching earlier runs, the newest (largest `matched_end`) is reported.
    pub fn check(&self) -> Option<Deadlock<A>> {
        let stored = self.history.len();
        let window = self.config.window;
        if stored == 0 || stored < self.config.min_history {
            return None;
        }
        // Indices here are into `history`; `min_history >= 2 * window` makes the range
        // `window - 1 ..= last - window` non-empty.
        let last = stored - 1;
        (window - 1..=last - window)
            .rev()
            .find(|&end| {
                (0..window).all(|k| {
                    self.matcher
                        .same(&self.history[end - k].0, &self.history[last - k].0)
                })
            })
            .map(|end| Deadlock {
                step: self.first_step + last,
                matched_end: self.first_step + end,
                loop_action: self.history[end].1,
            })
    }

    /// Draws the escape action for `deadlock`, uniformly over the entries of `escape_actions`
    /// that differ from `deadlock.loop_action` (all entries if `exclude_loop_action` is off).
    ///
    /// If every entry equals the loop action, the draw falls back to the whole slice (counted
    /// in [`Stats::fallbacks`]). Returns `None`, drawing nothing, only if `escape_actions` is
    /// empty. The drawn action replaces the recorded action of `deadlock.step` if that step is
    /// still in memory, so the history holds the executed action.
    pub fn escape(&mut self, deadlock: Deadlock<A>, escape_actions: &[A]) -> Option<A> {
        if escape_actions.is_empty() {
            return None;
        }
        let excluded = self
            .config
            .exclude_loop_action
            .then_some(deadlock.loop_action);
        let mut allowed = escape_actions
            .iter()
            .filter(|&&a| Some(a) != excluded)
            .count();
        let excluded = if allowed == 0 {
            self.stats.fallbacks += 1;
            allowed = escape_actions.len();
            None
        } else {
            excluded
        };
        let pick = self.rng.below(allowed);
        let action = escape_actions
            .iter()
            .copied()
            .filter(|&a| Some(a) != excluded)
            .nth(pick)
            .unwrap_or(escape_actions[0]);
        if let Some(index) = deadlock.step.checked_sub(self.first_step) {
            if let Some(slot) = self.history.get_mut(index) {
                slot.1 = action;
            }
        }
        self.stats.escapes += 1;
        Some(action)
    }

    /// One navigation step: [`push`](Self::push) the observation with the proposed action, and
    /// on a deadlock replace the action with an [`escape`](Self::escape) draw.
    ///
    /// The history records the returned `action`. With an empty `escape_actions` a deadlock is
    /// still reported but the proposed action is kept.
    pub fn step(&mut self, observation: O, proposed: A, escape_actions: &[A]) -> Decision<A> {
        let deadlock = self.push(observation, proposed);
        let action = match deadlock {
            Some(found) => self.escape(found, escape_actions).unwrap_or(proposed),
            None => proposed,
        };
        Decision { action, deadlock }
    }

    /// Forgets every stored observation for a new episode; steps count from 0 again.
    ///
    /// The random stream continues and the counters are kept; see
    /// [`begin_episode`](Self::begin_episode) to also reseed.
    pub fn reset(&mut self) {
        self.history.clear();
        self.first_step = 0;
    }

    /// Restarts the escape draws from `seed`, as if the detector had been built with it.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = SplitMix64::new(seed);
    }

    /// [`reset`](Self::reset), then [`reseed`](Self::reseed) with
    /// [`episode_seed`]`(config.rng_seed, episode)`, so each episode replays on its own.
    pub fn begin_episode(&mut self, episode: u64) {
        self.reset();
        self.reseed(episode_seed(self.config.rng_seed, episode));
    }
}
