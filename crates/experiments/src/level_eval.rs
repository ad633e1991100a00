//! The learned levels scored alone (`cargo xtask eval-subgoal`, `eval-nav`, and the scores
//! `train-subgoal` and `train-master` print after training on procedural episodes): the
//! policies a name asks for, the masker a name asks for, and ALFRED's subgoal protocol run
//! with them.

use std::path::Path;

use hacr_alfred::Reading;
use hacr_episodes::nav_eval::{eval_nav, NavEvalConfig, NavReport};
use hacr_episodes::nav_jobs::{master_run, RunMaster};
use hacr_episodes::perturb::Start;
use hacr_episodes::policies::{
    eval_subgoals, expert_policy, Masking, SubgoalEvalOptions, SubgoalReport,
};
use hacr_episodes::policy_jobs::RunPolicies;
use hacr_episodes::{skipped_lines, Progress, Source};
use hacr_interaction_policies::PolicyKind;
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_master_policy::Oem;
use hacr_orchestrator::OrchestratorError;
use hacr_types::SubgoalKind;

/// The policies `name` asks for (a type, `all` seven or `flat`), or the shared one.
pub fn policy_kinds(name: &str, shared: bool) -> Result<Vec<PolicyKind>, OrchestratorError> {
    if shared {
        return Ok(vec![PolicyKind::Shared]);
    }
    if name == "all" {
        return Ok(PolicyKind::seven());
    }
    match PolicyKind::parse(name) {
        Some(k @ (PolicyKind::One(_) | PolicyKind::Flat)) => Ok(vec![k]),
        _ => Err(OrchestratorError::Config(format!(
            "unknown subgoal type {name:?}: give pickup, put, cool, heat, clean, slice, toggle, all or flat"
        ))),
    }
}

/// The subgoal types an evaluation of `name` scores (`flat` acts whole episodes: refused).
pub fn subgoal_kinds(name: &str) -> Result<Vec<SubgoalKind>, OrchestratorError> {
    let kinds: Vec<SubgoalKind> = policy_kinds(name, false)?
        .into_iter()
        .filter_map(|k| match k {
            PolicyKind::One(k) => Some(k),
            PolicyKind::Shared | PolicyKind::Flat => None,
        })
        .collect();
    if kinds.is_empty() {
        return Err(OrchestratorError::Config(
            "the flat policy acts whole episodes, not subgoals: score it with `cargo xtask eval --flat RUN`".into(),
        ));
    }
    Ok(kinds)
}

/// The interaction types `kinds` cover, in order.
pub fn covered(kinds: &[PolicyKind]) -> Vec<SubgoalKind> {
    SubgoalKind::INTERACTIONS
        .into_iter()
        .filter(|k| kinds.iter().any(|p| p.covers(*k)))
        .collect()
}

/// Which policies a subgoal evaluation runs.
#[derive(Debug, Clone, Copy)]
pub enum ScoredPolicies<'a> {
    /// The run's trained policies (the shared one with `shared`).
    Run {
        /// The run folder holding `subgoal-<type>`.
        run: &'a Path,
        /// Score `subgoal-shared`.
        shared: bool,
    },
    /// The expert's own runs: the ceiling the replicas and the masker allow.
    Expert,
}

/// A subgoal evaluation: which policies, which types, which masks, which episodes.
#[derive(Debug, Clone)]
pub struct SubgoalScoring<'a> {
    /// The policies.
    pub policies: ScoredPolicies<'a>,
    /// The subgoal types scored.
    pub kinds: Vec<SubgoalKind>,
    /// `target` (the subgoal's own instance of the predicted class), or a masker
    /// `AnyMasker::parse` reads (`oracle`, `learned:RUN`, `external:CMD`).
    pub masker: &'a str,
    /// The episodes.
    pub episodes: Vec<usize>,
    /// Annotations per subgoal (all for `None`, as ALFRED).
    pub annotations: Option<usize>,
    /// Where each subgoal starts.
    pub start: Start,
}

/// The masking `mode` names, with its name for the report.
fn masking(mode: &str) -> Result<(Masking<AnyMasker>, String), OrchestratorError> {
    if mode == "target" {
        let name = "target (the subgoal's own instance of the predicted class)";
        return Ok((Masking::Target, name.into()));
    }
    let failed = |e: &dyn std::fmt::Display| {
        OrchestratorError::Config(format!("loading the masker {mode:?}: {e}"))
    };
    match AnyMasker::parse(mode).map_err(|e| failed(&e))? {
        Some((masker, name)) => Ok((Masking::Masker(masker), name)),
        None => Err(OrchestratorError::Config(format!(
            "unknown --masker {mode:?}: give target, oracle, learned:RUN or external:CMD"
        ))),
    }
}

/// Scores policies by ALFRED's subgoal protocol: the expert's prefix replayed, then the policy
/// until the subgoal's condition holds, STOP, its cap or 10 failures.
pub fn score_subgoals(
    source: &Source,
    scoring: &SubgoalScoring<'_>,
    progress: &dyn Progress,
) -> Result<SubgoalReport, OrchestratorError> {
    let (masking, name) = masking(scoring.masker)?;
    let name = match scoring.start {
        Start::Expert => name,
        start => format!("{name}; starts {}", start.describe()),
    };
    let mut options = SubgoalEvalOptions {
        kinds: scoring.kinds.clone(),
        max_failures: 10,
        annotations: scoring.annotations,
        reading: Reading::Subtasks,
        start: scoring.start,
    };
    let episodes = &scoring.episodes;
    Ok(match scoring.policies {
        ScoredPolicies::Run { run, shared } => {
            let loaded = RunPolicies::load(run, &scoring.kinds, shared, None)?;
            options.reading = loaded.reading;
            let factory = loaded.factory();
            eval_subgoals(
                source, episodes, &options, &factory, &masking, &name, progress,
            )?
        }
        ScoredPolicies::Expert => {
            let name = format!("{name}; the expert's own runs");
            let expert = &expert_policy;
            eval_subgoals(
                source, episodes, &options, expert, &masking, &name, progress,
            )?
        }
    })
}

/// A master scored by ALFRED's GotoLocation protocol (`cargo xtask eval-nav`).
#[derive(Debug, Clone)]
pub struct MasterScoring<'a> {
    /// The run folder holding `master/`.
    pub run: &'a Path,
    /// A run folder whose OEM gives the master its classes (the ground truth's without one).
    pub oem: Option<&'a Path>,
    /// Trajectories scored, spread over the split (or over `scenes`' trajectories; all for
    /// `None`); procedural episodes: the first `limit` (30 for `None`).
    pub limit: Option<usize>,
    /// The first `first` trajectories of the split instead (the episodes `--limit` chose before
    /// it spread them; the figures measured then are rebuilt with it).
    pub first: Option<usize>,
    /// Only the trajectories of these floor plans (all for none).
    pub scenes: Vec<i64>,
    /// The protocol's settings; the reading is the master's own.
    pub config: NavEvalConfig,
}

/// A master's GotoLocation figures with the settings they were scored under.
#[derive(Debug, Clone)]
pub struct MasterScores {
    /// The figures.
    pub report: NavReport,
    /// The master, the objects, the modules and the cases counted apart, in one line.
    pub settings: String,
    /// For a run with DAgger rounds, the teacher-forced master of the same run scored on the
    /// same GotoLocations (the gain of DAgger).
    pub teacher_forced: Option<NavReport>,
}

impl MasterScores {
    /// What `eval-nav` prints: the settings and the table (and the teacher-forced master's).
    pub fn summary(&self) -> String {
        let skipped = skipped_lines(&self.report.skipped);
        let mut out = format!("{skipped}{}\n{}", self.settings, self.report.table());
        if let Some(tf) = &self.teacher_forced {
            out += &format!(
                "\nthe teacher-forced master of the same run, on the same GotoLocations:\n{}",
                tf.table()
            );
        }
        out
    }

    /// The report's JSON, with `"teacher_forced"` beside it for a run with DAgger rounds.
    pub fn to_json(&self) -> serde_json::Value {
        let mut json = self.report.to_json();
        if let Some(tf) = &self.teacher_forced {
            json["teacher_forced"] = tf.to_json();
        }
        json
    }
}

/// Scores the master `scoring` names by ALFRED's GotoLocation protocol: the expert's prefix
/// replayed, then the master until MANIPULATE, its step cap or 10 failures.
pub fn score_master(
    source: &Source,
    scoring: &MasterScoring<'_>,
    progress: &dyn Progress,
) -> Result<MasterScores, OrchestratorError> {
    let episodes = match scoring.first {
        Some(n) => source.first(Some(n), n),
        None => source.spread_over_scenes(scoring.limit, &scoring.scenes, 30)?,
    };
    let chosen = master_run(scoring.run);
    let master = RunMaster::load(&chosen)?;
    let oem = match scoring.oem {
        Some(run) => Some(Oem::load(run).map_err(|e| OrchestratorError::Level {
            path: run.to_path_buf(),
            message: format!("loading the OEM: {e}"),
        })?),
        None => None,
    };
    let config = NavEvalConfig {
        reading: master.reading,
        ..scoring.config.clone()
    };
    let score = |master: &RunMaster| {
        let config = NavEvalConfig {
            reading: master.reading,
            ..scoring.config.clone()
        };
        let factory = master.factory();
        eval_nav(
            source,
            &episodes,
            &*factory,
            &master.encoder,
            oem.as_ref(),
            &config,
            progress,
        )
    };
    let report = score(&master)?;
    let teacher_forced = match chosen.as_path() == scoring.run {
        true => None,
        false => Some(score(&RunMaster::load(scoring.run)?)?),
    };
    let on_off = |on: bool| if on { "on" } else { "off" };
    let objects = scoring.oem.map_or("the ground truth".into(), |r| {
        format!("the OEM in {}", r.display())
    });
    let evasion = config
        .obstruction_threshold
        .map_or("off".into(), |t| format!("below {t}"));
    let settings = format!(
        "master {} ({} views, {}); objects from {objects}; loop escape {}, obstruction evasion {evasion}, gate {}; {} GotoLocations counted apart (the expert's prefix failed)",
        chosen.display(),
        master.model.config().views.name(),
        master.record.describe(),
        on_off(config.lem.is_some()),
        if config.gate { "on (a perfect detector)" } else { "off" },
        report.apart.len()
    );
    Ok(MasterScores {
        report,
        settings,
        teacher_forced,
    })
}

/// The master in `run` scored by ALFRED's GotoLocation protocol, with the default settings, on
/// the first `episodes` procedural episodes of `series` (the score `train-master` prints after
/// training without ALFRED).
pub fn score_master_procedural(
    run: &Path,
    series: u64,
    episodes: usize,
    progress: &dyn Progress,
) -> Result<NavReport, OrchestratorError> {
    let source = Source::procedural(series);
    let master = RunMaster::load(run)?;
    let config = NavEvalConfig::default();
    let (factory, encoder) = (master.factory(), &master.encoder);
    let episodes = source.spread(episodes)?;
    Ok(eval_nav(
        &source, &episodes, &*factory, encoder, None, &config, progress,
    )?)
}

/// The policies of `kinds` in `run` (the shared one with `shared`) scored by ALFRED's subgoal
/// protocol with target masks on the first `episodes` procedural episodes of `series` (the
/// score `train-subgoal` prints after training without ALFRED).
pub fn score_subgoals_procedural(
    (run, shared): (&Path, bool),
    kinds: &[PolicyKind],
    series: u64,
    episodes: usize,
    progress: &dyn Progress,
) -> Result<SubgoalReport, OrchestratorError> {
    let scoring = SubgoalScoring {
        policies: ScoredPolicies::Run { run, shared },
        kinds: covered(kinds),
        masker: "target",
        episodes: (0..episodes).collect(),
        annotations: None,
        start: Start::Expert,
    };
    score_subgoals(&Source::procedural(series), &scoring, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(name: &str, shared: bool, expected: Option<Vec<PolicyKind>>) {
        assert_eq!(policy_kinds(name, shared).ok(), expected);
    }

    #[test]
    fn all_names_the_seven_policies() {
        check("all", false, Some(PolicyKind::seven()));
    }

    #[test]
    fn a_type_names_its_policy_and_shared_overrides_it() {
        check(
            "pickup",
            false,
            Some(vec![PolicyKind::One(SubgoalKind::Pickup)]),
        );
        check("pickup", true, Some(vec![PolicyKind::Shared]));
    }

    #[test]
    fn flat_trains_but_is_not_scored_by_subgoals() {
        check("flat", false, Some(vec![PolicyKind::Flat]));
        assert!(subgoal_kinds("flat").is_err());
        assert_eq!(covered(&[PolicyKind::Flat]), Vec::<SubgoalKind>::new());
    }

    #[test]
    fn an_unknown_type_is_refused() {
        check("fly", false, None);
    }
}
