//! The MANIPULATE gate's threshold on a learned masker's score, fixed or chosen on the gate's
//! own events of another split's evaluation (issue 38: never on the split it is scored on).
//!
//! With a learned masker every gate records a [`GateScore`]: the masker's presence score for the
//! subtask's object ([`hacr_types::ObjectMasker::presence`]; none when it has no candidate) and
//! whether the simulator's frame shows one. [`GateCalibration::choose`] takes the highest
//! threshold that still passes [`GATE_RECALL`] of the gates where the object shows;
//! [`GateThreshold::resolve`] reads them from an episodes file and refuses a file of the split
//! the agent is about to be scored on.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::eval::{meta_file, read_episodes, read_meta};
use crate::OrchestratorError;

/// One gate of an episode run with a learned masker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GateScore {
    /// The masker's presence score for the subtask's object; `None` when it had no candidate.
    pub presence: Option<f32>,
    /// Whether the simulator's frame shows an instance of the object.
    pub shows: bool,
}

/// Whether a gate with the masker's presence score `score` passes at threshold `min` (a
/// threshold of 0 or below passes any candidate).
pub fn gate_passes(score: Option<f32>, min: f32) -> bool {
    score.is_some_and(|s| s > min || min <= 0.0)
}

/// The share of the gates where the object shows that a chosen threshold still passes: on 150
/// train trajectories of runs/agent the threshold of the best SR among 0, 0.02, 0.1 and 0.3
/// (0.02) passed 95.3% of them, where the one of the fewest wrong answers (0.42) passed 66%
/// (docs/results/agent.md); a false turn-back costs more than a false pass.
pub const GATE_RECALL: f64 = 0.95;

/// The threshold chosen on the gate events of an evaluation, and what it gives there.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GateCalibration {
    /// The split the events come from.
    pub split: String,
    /// Gate events.
    pub events: usize,
    /// The threshold chosen.
    pub threshold: f32,
    /// Passes where the object did not show, at the threshold.
    pub false_positive: usize,
    /// Turned-back gates where it showed, at the threshold.
    pub false_negative: usize,
    /// The same two at threshold 0 (any instance passes).
    pub at_zero: (usize, usize),
}

impl GateCalibration {
    /// The highest threshold over `events` of `split` that still passes at least
    /// [`GATE_RECALL`] of the gates where the object shows. The thresholds tried are 0 (any
    /// candidate passes) and the midpoints between consecutive distinct scores of those gates
    /// (a masker's scores span orders of magnitude, so no fixed grid fits). The events are best
    /// recorded at threshold 0: a turned-back gate is asked again, so a higher one repeats the
    /// gates it turns back.
    pub fn choose(split: &str, events: &[GateScore]) -> Result<GateCalibration, OrchestratorError> {
        if events.is_empty() {
            return Err(OrchestratorError::Config(format!(
                "no gate events of a learned masker on {split} to choose the gate's threshold on"
            )));
        }
        let sorted = |shows: bool| {
            let mut s: Vec<f32> = events
                .iter()
                .filter(|e| e.shows == shows)
                .filter_map(|e| e.presence)
                .collect();
            s.sort_by(f32::total_cmp);
            s
        };
        let (absent, shown) = (sorted(false), sorted(true));
        let unscored_shown = events
            .iter()
            .filter(|e| e.shows && e.presence.is_none())
            .count();
        // Passing is a score above the threshold (any score at 0 or below).
        let errors = |min: f32| {
            let above = |s: &[f32]| match min <= 0.0 {
                true => s.len(),
                false => s.len() - s.partition_point(|&v| v <= min),
            };
            (above(&absent), unscored_shown + shown.len() - above(&shown))
        };
        let allowed =
            ((1.0 - GATE_RECALL) * (shown.len() + unscored_shown) as f64).floor() as usize;
        let mut distinct = shown.clone();
        distinct.dedup();
        let threshold = distinct
            .windows(2)
            .map(|pair| (pair[0] + pair[1]) / 2.0)
            .take_while(|&min| errors(min).1 <= allowed)
            .last()
            .filter(|&min| min > 0.0)
            .unwrap_or(0.0);
        let (false_positive, false_negative) = errors(threshold);
        Ok(GateCalibration {
            split: split.to_string(),
            events: events.len(),
            threshold,
            false_positive,
            false_negative,
            at_zero: errors(0.0),
        })
    }

    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "gate threshold {:.3e} chosen on {} gate events of {}: {} false passes and {} false \
             turn-backs (at 0: {} and {})",
            self.threshold,
            self.events,
            self.split,
            self.false_positive,
            self.false_negative,
            self.at_zero.0,
            self.at_zero.1
        )
    }
}

/// The gate's threshold as `eval --gate-min-score` takes it: a number, or
/// `calibrated:FILE`, chosen on the gate events of the episodes file FILE (an evaluation with a
/// learned masker of another split than the one scored, its `.meta.json` beside it).
#[derive(Debug, Clone, PartialEq)]
pub enum GateThreshold {
    /// This threshold.
    Fixed(f32),
    /// Chosen on this episodes file's gate events.
    Calibrated(PathBuf),
}

impl FromStr for GateThreshold {
    type Err = String;

    fn from_str(s: &str) -> Result<GateThreshold, String> {
        if let Some(path) = s.strip_prefix("calibrated:") {
            return Ok(GateThreshold::Calibrated(PathBuf::from(path)));
        }
        s.parse::<f32>()
            .map(GateThreshold::Fixed)
            .map_err(|_| format!("gate threshold {s:?}: give a number or calibrated:EPISODES_FILE"))
    }
}

impl GateThreshold {
    /// The threshold for an evaluation of the episodes `scored` (a split, or `procedural
    /// series N`: [`hacr_episodes::Source::name`]), with the calibration it came from. A
    /// calibration file of `scored` itself is refused, naming it (and a procedural file that
    /// did not keep its series).
    pub fn resolve(
        &self,
        scored: &str,
    ) -> Result<(f32, Option<GateCalibration>), OrchestratorError> {
        match self {
            GateThreshold::Fixed(min) => Ok((*min, None)),
            GateThreshold::Calibrated(path) => {
                let calibration = calibrate_on(path, scored)?;
                Ok((calibration.threshold, Some(calibration)))
            }
        }
    }
}

/// The episodes file of a run's own gate events, inside the run folder: train-agent's gate
/// stage writes it, running the agent with its own masker on train trajectories.
pub const RUN_GATE_EPISODES: &str = "gate/episodes.jsonl";

/// The threshold of a run's own gate events ([`RUN_GATE_EPISODES`]) for an evaluation of the
/// episodes `scored` with the run's masker, and a line saying where it came from. `None` (the
/// preset's threshold stands) when the run has no such file, when its events are of `scored`
/// itself, or when it holds no gate event.
pub fn run_calibration(
    run: &Path,
    scored: &str,
) -> Result<(Option<GateCalibration>, String), OrchestratorError> {
    let path = run.join(RUN_GATE_EPISODES);
    let preset = |why: String| Ok((None, format!("{why}: the preset's gate threshold is used")));
    let Some(meta) = read_meta(&path)? else {
        return preset(format!("{} has no gate events of its own", run.display()));
    };
    let of = match other_episodes(&meta, scored) {
        Ok(of) => of,
        Err(name) => {
            let why = format!(
                "{}'s gate events are of {name}, the episodes scored",
                path.display()
            );
            return preset(why);
        }
    };
    let events = gate_events(&path)?;
    if events.is_empty() {
        return preset(format!("{} holds no gate event", path.display()));
    }
    let calibration = GateCalibration::choose(&of, &events)?;
    let line = format!("the run's own {}", calibration.summary());
    Ok((Some(calibration), line))
}

/// Which episodes the events of `meta` are of, or, as the error, their name when they may be
/// the episodes `scored` (the same split or series, or a procedural series not kept).
fn other_episodes(meta: &crate::EvalMeta, scored: &str) -> Result<String, String> {
    match meta.episodes() {
        Some(of) if of != scored => Ok(of),
        of => Err(of.unwrap_or_else(|| "procedural episodes of no recorded series".into())),
    }
}

/// The calibration on the episodes file `path`, refused when its episodes are `scored`.
fn calibrate_on(path: &Path, scored: &str) -> Result<GateCalibration, OrchestratorError> {
    let meta = read_meta(path)?.ok_or_else(|| OrchestratorError::Episodes {
        path: meta_file(path),
        message: "missing: it names the split the gate events come from".into(),
    })?;
    let of = other_episodes(&meta, scored);
    if let Err(name) = &of {
        return Err(OrchestratorError::Episodes {
            path: path.to_path_buf(),
            message: format!(
                "its gate events are of {name}, the episodes being scored: choose the gate's \
                 threshold on another split's episodes"
            ),
        });
    }
    let events = gate_events(path)?;
    GateCalibration::choose(&of.unwrap_or_default(), &events)
}

/// The gate events of the episodes file `path`; a file written before gates recorded a
/// presence score is refused, not read as scores of none.
fn gate_events(path: &Path) -> Result<Vec<GateScore>, OrchestratorError> {
    let events: Vec<GateScore> = read_episodes(path, false)?
        .iter()
        .flat_map(|r| r.gate_scores.iter().copied())
        .collect();
    if !events.is_empty() && events.iter().all(|e| e.presence.is_none()) {
        // Files written before the presence score recorded `score` instead, which reads as none.
        return Err(OrchestratorError::Episodes {
            path: path.to_path_buf(),
            message: format!(
                "none of its {} gate events has a presence score: rerun that evaluation with \
                 this version to record them",
                events.len()
            ),
        });
    }
    Ok(events)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(score: Option<f32>, shows: bool) -> GateScore {
        GateScore {
            presence: score,
            shows,
        }
    }

    #[test]
    fn the_highest_threshold_that_keeps_the_recall_is_chosen() {
        // Twenty gates where the object shows, scoring 0.05 to 1.0, and absent ones below 0.3:
        // one of the twenty may be turned back, so the threshold falls between 0.05 and 0.1.
        let mut events: Vec<GateScore> = (1..=20)
            .map(|i| event(Some(i as f32 * 0.05), true))
            .collect();
        events.extend([None, Some(0.02), Some(0.07), Some(0.2)].map(|s| event(s, false)));
        let c = GateCalibration::choose("train", &events).unwrap();
        assert!((c.threshold - 0.075).abs() < 1e-6, "{}", c.threshold);
        assert_eq!((c.false_positive, c.false_negative), (1, 1));
        assert_eq!(c.at_zero, (3, 0));
        // A gate where it shows without a score is a turn-back already: no threshold is left.
        events.push(event(None, true));
        let c = GateCalibration::choose("train", &events).unwrap();
        assert_eq!((c.threshold, c.false_negative), (0.0, 1));
        // Scores far below 0.01 are told apart as well: no fixed grid would.
        let mut tiny: Vec<GateScore> = (1..=20)
            .map(|i| event(Some(i as f32 * 1e-6), true))
            .collect();
        tiny.push(event(Some(1e-8), false));
        let c = GateCalibration::choose("train", &tiny).unwrap();
        assert!(c.threshold > 1e-6 && c.threshold < 2e-6, "{}", c.threshold);
        assert_eq!((c.false_positive, c.false_negative), (0, 1));
        assert!(!gate_passes(None, 0.0) && gate_passes(Some(0.01), 0.0));
        assert!(GateCalibration::choose("train", &[]).is_err());
        assert_eq!(
            "0.4".parse::<GateThreshold>(),
            Ok(GateThreshold::Fixed(0.4))
        );
        assert_eq!(
            "calibrated:a/b.jsonl".parse::<GateThreshold>(),
            Ok(GateThreshold::Calibrated("a/b.jsonl".into()))
        );
        assert!("high".parse::<GateThreshold>().is_err());
    }
}
