//! The master policy of HACR (hacr-model.md §5–7): the object encoding module (OEM, paper
//! §3.2.2, Eq. 2), which maps the language of a subtask (a GotoLocation instruction and the
//! interaction instructions up to the next GotoLocation) to the class of the object the agent
//! must reach over the one shared 119-class [`hacr_types::ObjectVocab`], and the navigation
//! policy, which grounds the subtask's language in five views of frozen features and walks
//! until it asks for MANIPULATE.
//!
//! The types that matter:
//! - [`OemConfig`], [`train_oem`], [`Oem`], [`evaluate_oem`]: the OEM.
//! - [`NavConfig`] (preset, views, sizes, monitors), [`NavNet`]: the navigation network;
//!   [`NavModel`] trains it from [`NavEpisode`]s and [`StateFeatures`] resumably into
//!   `<run>/master/` and loads it back checked.
//! - [`Navigator`] (reset per episode, a decision per step, the executed action fed back) with
//!   [`LearnedNavigator`], which acts on the weights detached from autograd
//!   ([`NavNet::detached`]).
//!
//! ```no_run
//! use hacr_master_policy::Oem;
//!
//! let oem = Oem::load(std::path::Path::new("runs/a"))?;
//! let class = oem.predict(&["Walk to the sink. Rinse the mug in the sink.".to_string()])?;
//! println!("{}", class[0].name());
//! # Ok::<(), hacr_master_policy::OemError>(())
//! ```

mod nav_bench;
mod nav_config;
mod nav_error;
mod nav_net;
mod nav_train;
mod navigator;
mod oem;

pub use nav_bench::{MasterStepBench, MasterStepShape};
pub use nav_config::{
    CellKernel, NavAction, NavConfig, NavPreset, NavSizes, ObjectSource, SubgoalTarget, Views,
    MANIPULATE_INDEX, NAV_PREVIOUS_ROWS, NAV_START_INDEX, NAV_STOP_INDEX,
};
pub use nav_error::NavError;
pub use nav_net::{NavNet, NavOutput, NavState};
pub use nav_train::{
    step_inputs, trains_stop, MemoryFeatures, NavEpisode, NavEpoch, NavModel, NavStep,
    NavTrainConfig, StateFeatures, StepInput, NAV_COMPONENT, NAV_VOCAB_FILE,
};
pub use navigator::{LearnedNavigator, NavDecision, Navigator};
pub use oem::{
    evaluate_oem, oem_training_texts, train_oem, Oem, OemConfig, OemError, OemEvaluation, COMPONENT,
};
