//! Configuration defaults and validation errors.

use hacr_loop_escape::{ConfigError, LoopDetector, LoopEscapeConfig, Similarity};

/// Validates `config`, builds an equality detector and a metric detector from it, and returns
/// the validation result with its message, checking that the constructors agree with it.
fn check(config: LoopEscapeConfig) -> Result<(), (ConfigError, String)> {
    // Errors are compared by their messages, because a `NaN` tolerance is not equal to itself.
    let validated = config.validate();
    let expected = validated.map_err(|error| error.to_string());
    let metric = LoopDetector::<Vec<f32>, u8>::with_metric(config).map(|_| ());
    assert_eq!(metric.map_err(|error| error.to_string()), expected);
    let closure = LoopDetector::<f64, u8>::with_distance(config, |a, b| (a - b).abs()).map(|_| ());
    assert_eq!(closure.map_err(|error| error.to_string()), expected);
    validated.map_err(|error| (error, error.to_string()))
}

/// The default configuration with window 10.
fn base() -> LoopEscapeConfig {
    LoopEscapeConfig::default()
}

#[test]
fn the_defaults_are_the_papers() {
    let config = base();
    assert_eq!(config.window, 10);
    assert_eq!(config.min_history, 20);
    assert_eq!(config.max_history, None);
    assert_eq!(config.similarity, Similarity::Exact);
    assert!(config.exclude_loop_action);
    assert_eq!(config.rng_seed, 0);
    assert_eq!(check(config), Ok(()));
}

#[test]
fn with_window_sets_min_history_to_twice_the_window() {
    let config = LoopEscapeConfig::with_window(3);
    assert_eq!((config.window, config.min_history), (3, 6));
    assert_eq!(check(config), Ok(()));
}

#[test]
fn a_zero_window_is_rejected() {
    let (error, message) = check(LoopEscapeConfig {
        window: 0,
        min_history: 0,
        ..base()
    })
    .unwrap_err();
    assert_eq!(error, ConfigError::ZeroWindow);
    assert_eq!(message, "window must be at least 1");
}

#[test]
fn min_history_below_twice_the_window_is_rejected() {
    let (error, message) = check(LoopEscapeConfig {
        min_history: 19,
        ..base()
    })
    .unwrap_err();
    assert_eq!(
        error,
        ConfigError::MinHistoryTooSmall {
            min_history: 19,
            window: 10
        }
    );
    assert_eq!(message, "min_history (19) must be at least 2 * window (20)");
}

#[test]
fn a_huge_window_cannot_overflow_the_min_history_check() {
    let (error, _) = check(LoopEscapeConfig {
        window: usize::MAX,
        min_history: usize::MAX - 1,
        ..base()
    })
    .unwrap_err();
    assert!(matches!(error, ConfigError::MinHistoryTooSmall { .. }));
}

#[test]
fn max_history_below_min_history_is_rejected() {
    let (error, message) = check(LoopEscapeConfig {
        max_history: Some(19),
        ..base()
    })
    .unwrap_err();
    assert_eq!(
        error,
        ConfigError::MaxHistoryTooSmall {
            max_history: 19,
            min_history: 20
        }
    );
    assert_eq!(
        message,
        "max_history (19) must be at least min_history (20)"
    );
}

#[test]
fn the_boundary_values_are_accepted() {
    assert_eq!(
        check(LoopEscapeConfig {
            min_history: 20,
            max_history: Some(20),
            ..base()
        }),
        Ok(())
    );
    assert_eq!(
        check(LoopEscapeConfig {
            window: 1,
            min_history: 2,
            ..base()
        }),
        Ok(())
    );
    assert_eq!(
        check(LoopEscapeConfig {
            similarity: Similarity::Distance { tolerance: 0.0 },
            ..base()
        }),
        Ok(())
    );
}

#[test]
fn negative_nan_and_infinite_tolerances_are_rejected() {
    for tolerance in [-0.1, f64::NAN, f64::INFINITY] {
        let config = LoopEscapeConfig {
            similarity: Similarity::Distance { tolerance },
            ..base()
        };
        let (error, message) = check(config).unwrap_err();
        assert!(
            matches!(error, ConfigError::InvalidTolerance { .. }),
            "{tolerance}"
        );
        assert!(message.starts_with("similarity tolerance ("), "{message}");
        assert!(
            message.ends_with("must be finite and non-negative"),
            "{message}"
        );
    }
}

#[test]
fn an_equality_detector_rejects_a_distance_similarity() {
    let config = LoopEscapeConfig {
        similarity: Similarity::Distance { tolerance: 0.5 },
        ..base()
    };
    assert_eq!(check(config), Ok(()));
    let error = LoopDetector::<u32, u8>::new(config).unwrap_err();
    assert_eq!(error, ConfigError::DistanceUnavailable);
    assert!(error
        .to_string()
        .starts_with("similarity is a distance tolerance"));
}

#[test]
fn the_equality_constructor_validates_too() {
    let error = LoopDetector::<u32, u8>::new(LoopEscapeConfig {
        window: 0,
        ..base()
    })
    .unwrap_err();
    assert_eq!(error, ConfigError::ZeroWindow);
}

#[test]
fn errors_are_std_errors_with_lowercase_messages() {
    let errors = [
        ConfigError::ZeroWindow,
        ConfigError::MinHistoryTooSmall {
            min_history: 1,
            window: 1,
        },
        ConfigError::MaxHistoryTooSmall {
            max_history: 1,
            min_history: 2,
        },
        ConfigError::InvalidTolerance { tolerance: -1.0 },
        ConfigError::DistanceUnavailable,
    ];
    for error in errors {
        let boxed: Box<dyn std::error::Error> = Box::new(error);
        let message = boxed.to_string();
        assert!(
            message.starts_with(|c: char| c.is_ascii_lowercase()),
            "{message}"
        );
        assert!(!message.ends_with('.'), "{message}");
    }
}
