//! Reading ALFRED: trajectory trees, split files, validation and per-level examples.
//!
//! The types that matter:
//! - [`AlfredRoot`]: a folder with `json_2.1.0/` and optionally `splits/oct21.json`;
//!   [`AlfredRoot::load_split`] reads a split in parallel and returns [`SplitData`].
//! - [`Trajectory`]: one validated `traj_data.json` (plan with a final NoOp, aligned annotations).
//! - [`Problem`]: one problem in one file, naming the field; broken files are reported and skipped
//!   unless [`LoadOptions::strict`] is set.
//! - [`pcc_examples`], [`oem_examples`], [`segments`]: examples for each level; [`subtasks`]: the
//!   one rule that cuts a plan's instructions into subtasks, for training and inference;
//!   [`Reading`]: what the master and the policies read of them (the language ablations).
//! - [`scores_by_scene`]: a score per floor plan, the stand-in for unseen rooms.
//!
//! ```no_run
//! use hacr_alfred::{pcc_examples, AlfredRoot, LoadOptions};
//!
//! let root = AlfredRoot::open("../shared/alfred")?;
//! let data = root.load_split("valid_seen", LoadOptions::default())?;
//! for problem in &data.problems {
//!     eprintln!("{problem}");
//! }
//! let examples = pcc_examples(&data.trajectories);
//! println!("{} instructions", examples.len());
//! # Ok::<(), hacr_alfred::AlfredError>(())
//! ```
//!
//! This crate knows nothing of models or rendering.

mod examples;
mod load;
mod problem;
mod raw;
mod reading;
mod scenes;
mod stats;
mod synthetic;
pub mod templates;
mod trajectory;

pub use examples::{
    oem_examples, pcc_examples, segments, subtasks, OemExample, PccExample, Segment, Source,
    Subtask,
};
pub use load::{read_trajectory, AlfredRoot, LoadOptions, SplitData, SplitEntry};
pub use problem::{AlfredError, Problem};
pub use reading::{Reading, BLANK_TEXT};
pub use scenes::{off_scenes, on_scenes, scores_by_scene, SceneScore};
pub use stats::{RootReport, SplitFileReport, SplitStats};
pub use synthetic::{
    generate as generate_synthetic, write_root as write_synthetic_root, SyntheticConfig,
    SyntheticTrajectory,
};
pub use trajectory::{Annotation, InitPose, LowStep, ObjectPose, Scene, Subgoal, Trajectory};
