//! The hierarchical agent of hacr, run closed-loop in the simulator and scored the way ALFRED
//! scores it.
//!
//! - [`run_episode`]: one episode of the agent (hacr-model.md §11), readable in one file
//!   (`agent.rs`): the PCC's plan, the OEM's objects, the master with loop escape and
//!   obstruction evasion, the MANIPULATE gate, the interaction policies with the masker,
//!   chaining, the limits. It never fails: every episode ends with one [`EndReason`].
//! - [`AgentConfig`]: the limits, every §14 rule as a named option ([`Preset::Paper`],
//!   [`Preset::McrParity`]), the look-around accounting ([`LookAround`]) and the [`Oracles`]
//!   that replace any level by its ground truth.
//! - [`EpisodeTruth`]: what the expert knows of an episode (the oracles' answers and the
//!   simulator's subgoal verdicts).
//! - [`run_eval`]: every annotation of a split, appended episode by episode to
//!   `episodes.jsonl` (resumable, shardable, [`merge_episodes`]), and [`EvalReport`]: SR, GC,
//!   PLW SR and GC per task type beside the paper's tables, end reasons, subgoal outcomes.
//!
//! The experiments built on the agent (the quickstart, the ablations, the curves against epoch
//! and `train-agent`) are in hacr-experiments: this crate is the agent and its evaluation.
//!
//! ```
//! use hacr_orchestrator::{AgentConfig, Oracles, Preset};
//!
//! let mut config = AgentConfig::preset(Preset::Paper);
//! config.oracles = Oracles::parse("pcc,oem").unwrap();
//! assert_eq!(config.budget.max_steps, 1000);
//! assert_eq!(config.oracles.describe(), "pcc,oem");
//! ```

mod agent;
mod config;
mod error;
mod eval;
mod export;
mod gate;
mod levels;
mod plan;
mod plots;
mod record;
mod truth;
mod video;

pub use agent::{api_name, run_episode, Levels};
pub use config::{
    parse_shard, AgentConfig, HistoryRules, LookAround, Oracles, PccGrammar, Preset, RuleOverrides,
    Setting,
};
pub use error::OrchestratorError;
pub use eval::{
    episodes_file, eval_items, merge_episodes, meta_file, on_file, read_episodes, run_eval,
    EvalFigures, EvalItem, EvalJob, EvalMeta, EvalOutcome, EvalReport, InvocationFigures, OnFile,
    PAPER_TABLE1_VALID, PAPER_TABLE5,
};
pub use export::{actseqs, replay_actseqs, replay_actseqs_file, ReplayedEntry};
pub use gate::{gate_passes, run_calibration, GateCalibration, GateScore, GateThreshold};
pub use gate::{GATE_RECALL, RUN_GATE_EPISODES};
pub use levels::{load_levels, LevelRuns};
pub use plan::{check_plan, constrained_plan};
pub use plots::{length_svg, task_type_svg, write_plots, LENGTH_PLOT, TASK_TYPE_PLOT};
pub use record::{
    ApiAction, EndReason, EpisodeRecord, FirstFailure, InvocationEnd, InvocationRecord, LevelTimes,
    MaskMisses, SMALL_TARGET_PIXELS,
};
pub use truth::{EpisodeTruth, GotoTruth};
pub use video::{draw_text, episode_frames, write_episode_gif};
