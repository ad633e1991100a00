//! The policy composition controller (PCC) of HACR (paper §3.1, Eq. 1): each step-by-step
//! instruction, read alone, is classified into one of the 8 subgoal types
//! (GotoLocation and the 7 interactions); the predicted sequence decides which policy runs.
//!
//! The types that matter:
//! - [`PccConfig`]: network sizes and training settings (presets [`PccConfig::paper`],
//!   [`PccConfig::fast`]).
//! - [`train_pcc`]: trains from validated trajectories into `<run>/pcc/`, resumably.
//! - [`Pcc`]: a trained PCC loaded from a run; [`evaluate_pcc`] scores it on a split.
//!
//! ```no_run
//! use hacr_pcc::{evaluate_pcc, Pcc};
//!
//! let pcc = Pcc::load(std::path::Path::new("runs/a"))?;
//! let kinds = pcc.classify(&["Walk to the fridge.".to_string(), "Open the fridge.".to_string()])?;
//! println!("{kinds:?}");
//! # Ok::<(), hacr_pcc::PccError>(())
//! ```
//!
//! This crate knows nothing of vision or the simulator.

mod bench;
mod eval;
mod train;

pub use bench::StepBench;
pub use eval::{evaluate_pcc, PccEvaluation};
pub use train::{pcc_training_texts, train_pcc, Pcc, PccConfig, PccError, COMPONENT};
