//! Training and loading the PCC.

use std::collections::BTreeMap;
use std::path::Path;

use hacr_alfred::{pcc_examples, Trajectory};
use hacr_language::{
    fast_preset, standard_preset, ClassifierTraining, LanguageError, LoadedClassifier, ModelSizes,
    Progress, TrainConfig, TrainOutcome,
};
use hacr_types::SubgoalKind;
use serde::{Deserialize, Serialize};

/// Component name: folder `<run>/pcc/` and tensor prefix `pcc.`.
pub const COMPONENT: &str = "pcc";

/// Errors of the PCC.
#[derive(Debug, thiserror::Error)]
pub enum PccError {
    /// From the language crate (tensors, files, checkpoints).
    #[error(transparent)]
    Language(#[from] LanguageError),
}

/// Network sizes and training settings of a PCC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PccConfig {
    /// Encoder and head sizes.
    pub sizes: ModelSizes,
    /// Optimisation.
    pub train: TrainConfig,
}

impl PccConfig {
    /// The paper's network (embedding 100, BiLSTM 512 per direction, one linear layer `FC_1`)
    /// trained with Adam 1e-3, batch 64, for 3 epochs, the last at a tenth of the rate.
    pub fn paper() -> PccConfig {
        PccConfig {
            sizes: ModelSizes::paper(vec![]),
            train: TrainConfig::paper(3, 64),
        }
    }

    /// The default with real data: the paper's embedding and head, a BiLSTM of 128 per direction
    /// (the size of the reference in the issue tracker's acceptance notes), 4 epochs with the
    /// last at a tenth of the rate. It trains in minutes on 2 cores.
    pub fn standard() -> PccConfig {
        let mut config = PccConfig::paper();
        standard_preset(&mut config.sizes, &mut config.train);
        config
    }

    /// A small network for tests and the no-download quick start (hidden 32).
    pub fn fast() -> PccConfig {
        let mut config = PccConfig::paper();
        fast_preset(&mut config.sizes, &mut config.train);
        config
    }
}

/// The PCC's training texts and labels (subgoal class indices 0..8).
pub fn pcc_training_texts(trajectories: &[Trajectory]) -> (Vec<String>, Vec<u32>) {
    pcc_examples(trajectories)
        .into_iter()
        .map(|e| (e.text, e.label.index() as u32))
        .unzip()
}

/// Class names of the 8-way head, in index order.
pub(crate) fn class_names() -> Vec<String> {
    SubgoalKind::PREDICTED
        .iter()
        .map(|k| k.alfred_name().to_string())
        .collect()
}

/// Trains a PCC on `trajectories` into `<run>/pcc/`. With `resume`, a run whose folder already
/// holds finished epochs continues from there.
pub fn train_pcc(
    trajectories: &[Trajectory],
    config: &PccConfig,
    run: &Path,
    resume: bool,
    training_data: BTreeMap<String, serde_json::Value>,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainOutcome, PccError> {
    let (texts, labels) = pcc_training_texts(trajectories);
    let training = ClassifierTraining {
        component: COMPONENT,
        class_names: class_names(),
        sizes: &config.sizes,
        train: &config.train,
    };
    Ok(training.run_in(run, &texts, &labels, resume, training_data, progress)?)
}

/// A trained PCC.
#[derive(Debug)]
pub struct Pcc {
    classifier: LoadedClassifier,
}

impl Pcc {
    /// Loads `<run>/pcc/`, checking its manifest, vocabulary and tensors.
    pub fn load(run: &Path) -> Result<Pcc, PccError> {
        let classifier = LoadedClassifier::load_component(run, COMPONENT, &class_names())?;
        Ok(Pcc { classifier })
    }

    /// The subgoal type of each instruction, each read alone.
    pub fn classify(&self, instructions: &[String]) -> Result<Vec<SubgoalKind>, PccError> {
        Ok(self
            .classifier
            .predict(instructions)?
            .into_iter()
            .map(|(c, _)| SubgoalKind::from_index(c as usize).unwrap_or(SubgoalKind::Goto))
            .collect())
    }

    /// Each instruction's probability of every subgoal type, in [`SubgoalKind::PREDICTED`]'s
    /// order: what grammar-constrained decoding of a plan reads.
    pub fn probabilities(&self, instructions: &[String]) -> Result<Vec<Vec<f32>>, PccError> {
        Ok(self.classifier.probabilities(instructions)?)
    }

    /// The loaded classifier (vocabulary, config, manifest).
    pub fn classifier(&self) -> &LoadedClassifier {
        &self.classifier
    }
}
