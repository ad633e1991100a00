//! The learned levels scored alone (`cargo xtask eval-subgoal`, `eval-nav`, and the scores
//! `train-subgoal` and `train-master` print after training on procedural episodes): the
//! policies a name asks for, the masker a name asks for, and ALFRED's subgoal protocol run
//! with them.

use std::path::Path;

use hacr_alfred::Reading;
use hacr_episodes::nav_eval::{eval_nav, NavEvalConfig, NavReport};
use hacr_episodes::nav_jobs::RunMaster;
use hacr_episodes::policies::{
    eval_subgoals, expert_policy, Masking, SubgoalEvalOptions, SubgoalReport,
};
use hacr_episodes::policy_jobs::RunPolicies;
use hacr_episodes::{Progress, Source};
use hacr_interaction_policies::PolicyKind;
use hacr_mask_rcnn_adapter::AnyMasker;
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
    let mut options = SubgoalEvalOptions {
        kinds: scoring.kinds.clone(),
        max_failures: 10,
        annotations: scoring.annotations,
        reading: Reading::Subtasks,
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
