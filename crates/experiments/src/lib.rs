//! The experiments built on hacr's agent (hacr-orchestrator runs and scores the agent itself).
//!
//! - [`train_levels`]: every level of the agent trained into one run folder, stage by stage,
//!   each stage resumable and recorded in `RUN/train-agent.json` ([`AgentRecipe::alfred`]:
//!   ALFRED's train split; [`AgentRecipe::tiny`]: procedural episodes in seconds).
//! - [`quickstart`]: every level trained small on procedural episodes, then the whole agent
//!   scored closed-loop on another series (no download).
//! - [`run_ablations`]: the paper's ablations built on the quickstart's agent, per seed, with
//!   mean and spread.
//! - [`epoch_curves`]: subgoal SR and task SR against epoch.
//!
//! ```no_run
//! use hacr_episodes::Silent;
//! use hacr_experiments::{quickstart, QuickstartConfig};
//!
//! let report = quickstart("runs/quickstart".as_ref(), &QuickstartConfig::tiny(), &Silent)?;
//! println!("{}", report.outcome.report.table());
//! # Ok::<(), hacr_orchestrator::OrchestratorError>(())
//! ```

mod ablations;
mod agent_eval;
mod bench;
mod curves;
mod features;
mod language;
mod level_eval;
mod quickstart;
mod recipe;
mod summaries;
mod train_agent;

pub use ablations::{
    agrees, choose_variants, run_ablations, variant_dir, variants, AblationJob, AblationReport,
    AblationRow, Change, Expect, SeedFigures, Variant, NOT_BUILT,
};
pub use agent_eval::{
    eval_folder, eval_gate, prepare_eval, write_gifs, AgentEval, AgentEvalOutcome, PreparedEval,
};
pub use bench::{
    policies_json, policies_summary, policies_table, time_steps, KernelTimes, SimTimings,
    StepTarget, StepTimings,
};
pub use curves::{
    epoch_curves, plateau, CurveJob, CurveReport, SubgoalPoint, TaskPoint, CURVES_META_FILE,
};
pub use features::{build_features, cache_encoder, FeatureJob, FeaturesBuilt};
pub use language::{
    language_data, score_language, train_language, LanguageKind, LanguageLevel, LanguageOverrides,
    LanguageScores, LanguageTrained,
};
pub use level_eval::{
    covered, policy_kinds, score_master, score_master_procedural, score_subgoals,
    score_subgoals_procedural, subgoal_kinds, MasterScores, MasterScoring, ScoredPolicies,
    SubgoalScoring,
};
pub use quickstart::{
    evaluate_agent, master_training, policy_training, quickstart, quickstart_agent, train_agent,
    train_master_level, train_policy_level, LevelTrained, QuickstartConfig, QuickstartReport,
};
pub use train_agent::{
    train_agent as train_levels, AgentData, AgentManifest, AgentRecipe, AgentReport, DaggerStage,
    EncoderStage, GateStage, LanguagePreset, LevelStage, MaskerStage, PoliciesStage, StageRecord,
    StageRow, AGENT_FORMAT, AGENT_MANIFEST, DAGGER_FEATURES, MASTER_FEATURES,
};
