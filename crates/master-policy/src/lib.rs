//! The master policy of HACR. This version holds its object encoding module (OEM, paper
//! §3.2.2, Eq. 2): the language of a subtask (a GotoLocation instruction and the interaction
//! instructions up to the next GotoLocation) is mapped to the class of the object the agent must
//! reach, over the one shared 119-class [`hacr_types::ObjectVocab`]. The navigation LSTM, the
//! VL-Ground filters and the progress monitors are not built yet.
//!
//! The types that matter:
//! - [`OemConfig`]: sizes and training settings (a two-layer perceptron head, as in the paper).
//! - [`train_oem`]: trains from validated trajectories into `<run>/oem/`, resumably.
//! - [`Oem`]: a trained OEM; [`evaluate_oem`] scores it on a split.
//!
//! ```no_run
//! use hacr_master_policy::Oem;
//!
//! let oem = Oem::load(std::path::Path::new("runs/a"))?;
//! let class = oem.predict(&["Walk to the sink. Rinse the mug in the sink.".to_string()])?;
//! println!("{}", class[0].name());
//! # Ok::<(), hacr_master_policy::OemError>(())
//! ```

mod oem;

pub use oem::{
    evaluate_oem, oem_training_texts, train_oem, Oem, OemConfig, OemError, OemEvaluation, COMPONENT,
};
