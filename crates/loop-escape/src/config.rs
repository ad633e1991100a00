//! The configuration of the loop escape module, its similarity rule and its validation error.

use std::fmt;

/// When two observations count as the same observation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Similarity {
    /// Same when equal: `a == b` for [`LoopDetector::new`](crate::LoopDetector::new), or a
    /// distance of exactly `0.0` for the constructors that take a distance.
    #[default]
    Exact,
    /// Same when the distance between them is at most `tolerance` (inclusive). Needs a distance:
    /// [`LoopDetector::with_distance`](crate::LoopDetector::with_distance) or
    /// [`LoopDetector::with_metric`](crate::LoopDetector::with_metric).
    Distance {
        /// The largest distance that still counts as the same; finite and non-negative.
        tolerance: f64,
    },
}

/// The settings of a [`LoopDetector`](crate::LoopDetector).
///
/// The defaults are those of the HACR paper and its public code: a window of 10 observations,
/// checks from 20 stored observations on, exact comparison, and escapes that avoid the looping
/// action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopEscapeConfig {
    /// `W`: how many of the latest observations must repeat an earlier run. At least 1.
    pub window: usize,
    /// No check is made while fewer observations than this are stored. At least `2 * window`,
    /// the fewest observations in which two runs of `window` observations fit without overlap,
    /// so that a value below it is rejected rather than silently meaning `2 * window`.
    pub min_history: usize,
    /// The most observations kept; the oldest are dropped beyond it. `None` keeps the whole
    /// episode. When set it must be at least `min_history`, and only earlier runs still in
    /// memory can be matched.
    pub max_history: Option<usize>,
    /// How observations are compared.
    pub similarity: Similarity,
    /// Whether an escape avoids the action taken at the end of the matched earlier run.
    pub exclude_loop_action: bool,
    /// Seed of the escape draws. See [`episode_seed`](crate::episode_seed) for one seed per
    /// episode.
    pub rng_seed: u64,
}

impl Default for LoopEscapeConfig {
    fn default() -> Self {
        Self::with_window(10)
    }
}

impl LoopEscapeConfig {
    /// The default configuration with window `window` and `min_history` of `2 * window`.
    pub fn with_window(window: usize) -> Self {
        Self {
            window,
            min_history: window.saturating_mul(2),
            max_history: None,
            similarity: Similarity::Exact,
            exclude_loop_action: true,
            rng_seed: 0,
        }
    }

    /// Checks every field, returning the first problem found.
    ///
    /// # Errors
    ///
    /// [`ConfigError::ZeroWindow`], [`ConfigError::MinHistoryTooSmall`] (below `2 * window`),
    /// [`ConfigError::MaxHistoryTooSmall`] (below `min_history`) or
    /// [`ConfigError::InvalidTolerance`] (negative, infinite or `NaN`), in that order.
    ///
    /// ```
    /// use hacr_loop_escape::{ConfigError, LoopEscapeConfig};
    ///
    /// assert!(LoopEscapeConfig::default().validate().is_ok());
    /// let bad = LoopEscapeConfig { min_history: 19, ..LoopEscapeConfig::default() };
    /// assert_eq!(bad.validate(), Err(ConfigError::MinHistoryTooSmall { min_history: 19, window: 10 }));
    /// ```
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.window == 0 {
            return Err(ConfigError::ZeroWindow);
        }
        if self.min_history < self.window.saturating_mul(2) {
            return Err(ConfigError::MinHistoryTooSmall {
                min_history: self.min_history,
                window: self.window,
            });
        }
        if let Some(max_history) = self.max_history {
            if max_history < self.min_history {
                return Err(ConfigError::MaxHistoryTooSmall {
                    max_history,
                    min_history: self.min_history,
                });
            }
        }
        if let Similarity::Distance { tolerance } = self.similarity {
            if !(tolerance.is_finite() && tolerance >= 0.0) {
                return Err(ConfigError::InvalidTolerance { tolerance });
            }
        }
        Ok(())
    }
}

/// A configuration that a [`LoopDetector`](crate::LoopDetector) cannot run with.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// `window` is 0, which would make every step a deadlock.
    ZeroWindow,
    /// `min_history` is below `2 * window`.
    MinHistoryTooSmall {
        /// The configured `min_history`.
        min_history: usize,
        /// The configured `window`.
        window: usize,
    },
    /// `max_history` is below `min_history`, so no check would ever run.
    MaxHistoryTooSmall {
        /// The configured `max_history`.
        max_history: usize,
        /// The configured `min_history`.
        min_history: usize,
    },
    /// The similarity tolerance is negative, infinite or `NaN`.
    InvalidTolerance {
        /// The configured tolerance.
        tolerance: f64,
    },
    /// The similarity is a distance tolerance, but the detector was built without a distance.
    DistanceUnavailable,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ZeroWindow => write!(f, "window must be at least 1"),
            Self::MinHistoryTooSmall {
                min_history,
                window,
            } => write!(
                f,
                "min_history ({min_history}) must be at least 2 * window ({})",
                window.saturating_mul(2)
            ),
            Self::MaxHistoryTooSmall {
                max_history,
                min_history,
            } => write!(
                f,
                "max_history ({max_history}) must be at least min_history ({min_history})"
            ),
            Self::InvalidTolerance { tolerance } => write!(
                f,
                "similarity tolerance ({tolerance}) must be finite and non-negative"
            ),
            Self::DistanceUnavailable => write!(
                f,
                "similarity is a distance tolerance but the detector has no distance; \
                 build it with LoopDetector::with_distance or LoopDetector::with_metric"
            ),
        }
    }
}

impl std::error::Error for ConfigError {}
