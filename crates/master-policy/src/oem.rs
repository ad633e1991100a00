//! The object encoding module: training, loading and evaluation.

use std::collections::BTreeMap;
use std::path::Path;

use hacr_alfred::{oem_examples, Trajectory};
use hacr_language::{
    fast_preset, standard_preset, ClassificationReport, ClassifierTraining, LanguageError,
    LoadedClassifier, ModelSizes, Progress, TrainConfig, TrainOutcome,
};
use hacr_types::{ObjectClass, ObjectVocab};
use serde::{Deserialize, Serialize};

/// Component name: folder `<run>/oem/` and tensor prefix `oem.`.
pub const COMPONENT: &str = "oem";

/// Errors of the OEM.
#[derive(Debug, thiserror::Error)]
pub enum OemError {
    /// From the language crate (tensors, files, checkpoints).
    #[error(transparent)]
    Language(#[from] LanguageError),
}

/// Network sizes and training settings of an OEM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OemConfig {
    /// Encoder and head sizes.
    pub sizes: ModelSizes,
    /// Optimisation.
    pub train: TrainConfig,
}

impl OemConfig {
    /// The paper's OEM: embedding 100, BiLSTM 512 per direction, a two-layer perceptron
    /// (1024 -> 512 -> 119), Adam 1e-3, batch 64, 4 epochs, the last at a tenth of the rate.
    pub fn paper() -> OemConfig {
        OemConfig {
            sizes: ModelSizes::paper(vec![512]),
            train: TrainConfig::paper(4, 128),
        }
    }

    /// The default with real data: the paper's embedding and head, a BiLSTM of 128 per direction
    /// (the size of the reference in the issue tracker's acceptance notes), 4 epochs with the last
    /// at a tenth of the rate, and word dropout 0.25. It trains in minutes on 2 cores. Word
    /// dropout was chosen on train floor plans held out of training (never on valid_seen): on the
    /// eight held-out plans of docs/results/language.md it raised accuracy from 87.3% to 88.4%
    /// (seed 1) and 87.5% (seed 2).
    pub fn standard() -> OemConfig {
        let mut config = OemConfig::paper();
        standard_preset(&mut config.sizes, &mut config.train);
        config.train.word_dropout = 0.25;
        config
    }

    /// A small network for tests and the no-download quick start (hidden 32).
    pub fn fast() -> OemConfig {
        let mut config = OemConfig::paper();
        fast_preset(&mut config.sizes, &mut config.train);
        config.sizes.head_hidden = vec![64];
        config
    }
}

/// The OEM's training texts and labels (object class indices), and how many subtasks were left
/// out because their target is outside the vocabulary.
pub fn oem_training_texts(trajectories: &[Trajectory]) -> (Vec<String>, Vec<u32>, usize) {
    let (examples, left_out) = oem_examples(trajectories);
    let (texts, labels) = examples
        .into_iter()
        .map(|e| (e.text, e.label.index() as u32))
        .unzip();
    (texts, labels, left_out)
}

fn class_names() -> Vec<String> {
    ObjectVocab.names().iter().map(|n| n.to_string()).collect()
}

/// Trains an OEM on `trajectories` into `<run>/oem/`.
pub fn train_oem(
    trajectories: &[Trajectory],
    config: &OemConfig,
    run: &Path,
    resume: bool,
    training_data: BTreeMap<String, serde_json::Value>,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainOutcome, OemError> {
    let (texts, labels, _) = oem_training_texts(trajectories);
    let training = ClassifierTraining {
        component: COMPONENT,
        class_names: class_names(),
        sizes: &config.sizes,
        train: &config.train,
    };
    Ok(training.run_in(run, &texts, &labels, resume, training_data, progress)?)
}

/// A trained OEM.
#[derive(Debug)]
pub struct Oem {
    classifier: LoadedClassifier,
}

impl Oem {
    /// Loads `<run>/oem/`, checking its manifest, vocabulary and tensors.
    pub fn load(run: &Path) -> Result<Oem, OemError> {
        let classifier = LoadedClassifier::load_component(run, COMPONENT, &class_names())?;
        Ok(Oem { classifier })
    }

    /// The target class of each subtask text.
    pub fn predict(&self, subtasks: &[String]) -> Result<Vec<ObjectClass>, OemError> {
        Ok(self
            .classifier
            .predict(subtasks)?
            .into_iter()
            .map(|(c, _)| ObjectClass::from_index(c as usize).unwrap_or(ObjectClass::BACKGROUND))
            .collect())
    }
}

/// What `cargo xtask eval-oem` reports.
#[derive(Debug, Clone, Serialize)]
pub struct OemEvaluation {
    /// The split scored.
    pub split: String,
    /// Subtasks scored (ground-truth cuts).
    pub count: usize,
    /// Fraction whose target class is right.
    pub accuracy: f64,
    /// Subtasks whose target class is outside the vocabulary, not scored.
    pub left_out: usize,
    /// Per-class precision and recall, confusion matrix and the most frequent confusion pairs.
    pub report: ClassificationReport,
}

/// Scores an OEM on the subtasks of `trajectories`, cut at the ground-truth GotoLocations.
pub fn evaluate_oem(
    oem: &Oem,
    split: &str,
    trajectories: &[Trajectory],
) -> Result<OemEvaluation, OemError> {
    let (texts, labels, left_out) = oem_training_texts(trajectories);
    let predictions: Vec<u32> = oem
        .predict(&texts)?
        .into_iter()
        .map(|c| c.index() as u32)
        .collect();
    let report = ClassificationReport::new(&labels, &predictions, &class_names());
    Ok(OemEvaluation {
        split: split.to_string(),
        count: report.count,
        accuracy: report.accuracy,
        left_out,
        report,
    })
}
