//! Training a text classifier end to end into a checkpoint folder, resumably, and loading it back.
//!
//! A component folder (`<run>/<component>/`) holds `model.safetensors`, `config.json`,
//! `vocab.json`, `optimizer.safetensors`, `train_state.json` and, written last,
//! `manifest.json`. After every epoch the folder is a complete checkpoint; `resume` continues
//! from the last finished epoch and replays exactly what an uninterrupted run would have done.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use candle_nn::VarMap;
use hacr_types::Manifest;
use serde::{Deserialize, Serialize};

use crate::{
    init_classifier, text_classifier, train_epoch, ClassifierConfig, EncoderConfig, EpochReport,
    LabeledText, LanguageError, LstmKernel, TextClassifier, TrainConfig, Vocab,
};
use hacr_nn::adam_for;
use hacr_nn::checkpoint::{self, read_json, write_json, OpenCheckpoint};

/// Sizes of a text classifier, before the vocabulary is known.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelSizes {
    /// Embedding width.
    pub embedding: usize,
    /// LSTM hidden size per direction.
    pub hidden: usize,
    /// Hidden widths of the head.
    pub head_hidden: Vec<usize>,
    /// Recurrence kernel.
    pub kernel: LstmKernel,
    /// Words seen fewer times in training map to `<unk>`.
    pub min_count: usize,
}

/// Shrinks a paper-sized setting to the `standard` preset shared by the PCC and the OEM:
/// BiLSTM 128 per direction, 4 epochs with the last at the decayed rate.
pub fn standard_preset(sizes: &mut ModelSizes, train: &mut TrainConfig) {
    sizes.hidden = 128;
    train.epochs = 4;
    train.lr_decay_epochs = vec![4];
}

/// Shrinks a paper-sized setting to the `fast` preset of tests and the quick start: embedding
/// and BiLSTM 32, every word kept, Adam 3e-3, batch 32.
pub fn fast_preset(sizes: &mut ModelSizes, train: &mut TrainConfig) {
    sizes.embedding = 32;
    sizes.hidden = 32;
    sizes.min_count = 1;
    train.adam.lr = 3e-3;
    train.batch_size = 32;
}

/// `config.json` of a text-classifier component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassifierCheckpointConfig {
    /// The network.
    pub classifier: ClassifierConfig,
    /// Vocabulary threshold.
    pub min_count: usize,
    /// How it was trained.
    pub train: TrainConfig,
    /// Name of each class index.
    pub class_names: Vec<String>,
}

/// `train_state.json`: finished epochs.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct TrainState {
    /// Reports of the finished epochs.
    pub epochs: Vec<EpochReport>,
}

/// A training job.
#[derive(Debug)]
pub struct TrainJob<'a> {
    /// Component name; tensor prefix and manifest `component`.
    pub component: &'a str,
    /// Training texts.
    pub texts: &'a [String],
    /// Their class indices.
    pub labels: &'a [u32],
    /// Name of each class index.
    pub class_names: Vec<String>,
    /// Network sizes.
    pub sizes: ModelSizes,
    /// Optimisation.
    pub train: TrainConfig,
    /// Component folder.
    pub dir: &'a Path,
    /// Continue from `train_state.json` if present.
    pub resume: bool,
    /// Recorded in the manifest.
    pub training_data: BTreeMap<String, serde_json::Value>,
}

/// What training did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainOutcome {
    /// Every epoch, resumed ones included.
    pub epochs: Vec<EpochReport>,
    /// Wall time of this invocation.
    pub wall_seconds: f64,
    /// Texts trained on per second in this invocation.
    pub texts_per_second: f64,
    /// Training texts.
    pub examples: usize,
    /// Vocabulary size.
    pub vocab_size: usize,
    /// Epochs skipped because a previous invocation had finished them.
    pub resumed_epochs: usize,
}

/// Progress of training, for progress bars.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Steps done in this epoch.
    pub step: usize,
    /// Steps in this epoch.
    pub steps: usize,
    /// Loss of the last step.
    pub loss: f32,
}

/// Encodes texts with a vocabulary, truncated to `max_tokens`.
pub fn encode_all(vocab: &Vocab, texts: &[String], max_tokens: usize) -> Vec<Vec<u32>> {
    texts
        .iter()
        .map(|t| {
            let mut ids = vocab.encode(t);
            ids.truncate(max_tokens);
            ids
        })
        .collect()
}

/// Trains (or resumes) a component and leaves a complete checkpoint in `job.dir`.
pub fn train_text_classifier(
    job: &TrainJob<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainOutcome, LanguageError> {
    let start = Instant::now();
    let dir = job.dir;
    let state_path = dir.join("train_state.json");
    let resuming = job.resume && state_path.is_file();
    let vocab = if resuming {
        Vocab::load(&dir.join("vocab.json"))?
    } else {
        Vocab::build(job.texts.iter().map(String::as_str), job.sizes.min_count)
    };
    let config = ClassifierCheckpointConfig {
        classifier: ClassifierConfig {
            encoder: EncoderConfig {
                vocab_size: vocab.len(),
                embedding: job.sizes.embedding,
                hidden: job.sizes.hidden,
                kernel: job.sizes.kernel,
            },
            head_hidden: job.sizes.head_hidden.clone(),
            n_classes: job.class_names.len(),
        },
        min_count: job.sizes.min_count,
        train: job.train.clone(),
        class_names: job.class_names.clone(),
    };
    let (varmap, model) = init_classifier(&config.classifier, job.component, job.train.seed)?;
    let mut adam = adam_for(&varmap, job.train.adam)?;
    let mut state = TrainState::default();
    if resuming {
        if !dir.join(checkpoint::MANIFEST_FILE).is_file() {
            return Err(LanguageError::Checkpoint {
                path: dir.to_path_buf(),
                message: "cannot resume: the last save was interrupted (no manifest.json); train again without --resume".into(),
            });
        }
        let mut saved: ClassifierCheckpointConfig = read_json(&dir.join(checkpoint::CONFIG_FILE))?;
        // A run may be extended with more epochs; everything else must match.
        saved.train.epochs = config.train.epochs;
        if saved != config {
            return Err(LanguageError::Checkpoint {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: "cannot resume: the run was started with another configuration".into(),
            });
        }
        checkpoint::load_weights(dir, &varmap)?;
        adam.load_state(&dir.join(checkpoint::OPTIMIZER_FILE))?;
        state = read_json(&state_path)?;
    }
    let resumed_epochs = state.epochs.len();
    let ids = encode_all(&vocab, job.texts, job.train.max_tokens);
    let examples: Vec<LabeledText> = ids
        .into_iter()
        .zip(job.labels)
        .map(|(ids, &label)| LabeledText { ids, label })
        .collect();
    let mut trained = 0usize;
    for epoch in resumed_epochs + 1..=job.train.epochs {
        let report = train_epoch(
            job.component,
            &model,
            &mut adam,
            &examples,
            &job.train,
            epoch,
            &mut |step, steps, loss| {
                progress(Progress {
                    epoch,
                    step,
                    steps,
                    loss,
                })
            },
        )?;
        trained += examples.len();
        state.epochs.push(report);
        save_all(job, dir, &varmap, &adam, &config, &vocab, &state)?;
    }
    if resumed_epochs >= job.train.epochs && !dir.join(checkpoint::MANIFEST_FILE).is_file() {
        save_all(job, dir, &varmap, &adam, &config, &vocab, &state)?;
    }
    let wall_seconds = start.elapsed().as_secs_f64();
    Ok(TrainOutcome {
        epochs: state.epochs,
        wall_seconds,
        texts_per_second: trained as f64 / wall_seconds.max(1e-9),
        examples: examples.len(),
        vocab_size: vocab.len(),
        resumed_epochs,
    })
}

fn save_all(
    job: &TrainJob<'_>,
    dir: &Path,
    varmap: &VarMap,
    adam: &crate::Adam,
    config: &ClassifierCheckpointConfig,
    vocab: &Vocab,
    state: &TrainState,
) -> Result<(), LanguageError> {
    // The manifest is removed first and written last, so an interrupted save never leaves a
    // folder that looks complete.
    let manifest_path = dir.join(checkpoint::MANIFEST_FILE);
    if manifest_path.exists() {
        std::fs::remove_file(&manifest_path).map_err(|source| LanguageError::Io {
            path: manifest_path.clone(),
            source,
        })?;
    }
    let mut metrics = BTreeMap::new();
    if let Some(last) = state.epochs.last() {
        metrics.insert("train_loss".to_string(), last.loss);
        metrics.insert("train_accuracy".to_string(), last.train_accuracy);
    }
    let manifest = Manifest::new(
        job.component,
        vocab.hash(),
        job.training_data.clone(),
        metrics,
    );
    vocab.save(&dir.join("vocab.json"))?;
    checkpoint::save_tensors(&dir.join(checkpoint::OPTIMIZER_FILE), &adam.state()?)?;
    checkpoint::save_weights(dir, varmap)?;
    write_json(&dir.join(checkpoint::CONFIG_FILE), config)?;
    write_json(&dir.join("train_state.json"), state)?;
    Ok(write_json(&manifest_path, &manifest)?)
}

/// A trained classifier read back from its folder.
#[derive(Debug)]
pub struct LoadedClassifier {
    /// The network.
    pub model: TextClassifier,
    /// The vocabulary it was trained with.
    pub vocab: Vocab,
    /// Its configuration.
    pub config: ClassifierCheckpointConfig,
    /// Its manifest.
    pub manifest: Manifest,
}

impl LoadedClassifier {
    /// Loads `<dir>` (a component folder), checking manifest, vocabulary and every tensor.
    pub fn load(dir: &Path, component: &str) -> Result<LoadedClassifier, LanguageError> {
        if !dir.is_dir() {
            return Err(LanguageError::Checkpoint {
                path: dir.to_path_buf(),
                message: format!("no {component} checkpoint folder here"),
            });
        }
        let vocab_path = dir.join("vocab.json");
        if !vocab_path.is_file() {
            return Err(LanguageError::Checkpoint {
                path: vocab_path,
                message: "vocab.json is missing".into(),
            });
        }
        let vocab = Vocab::load(&vocab_path)?;
        let opened: OpenCheckpoint<ClassifierCheckpointConfig> =
            checkpoint::open_checkpoint(dir, component, Some(&vocab.hash()))?;
        let vocab_size = opened.config.classifier.encoder.vocab_size;
        if vocab_size != vocab.len() {
            return Err(LanguageError::Checkpoint {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: format!(
                    "vocab_size {vocab_size} but vocab.json has {} entries",
                    vocab.len()
                ),
            });
        }
        let (model, _) =
            opened.load(|config, vb| text_classifier(&config.classifier, vb.pp(component)))?;
        let OpenCheckpoint {
            config, manifest, ..
        } = opened;
        Ok(LoadedClassifier {
            model,
            vocab,
            config,
            manifest,
        })
    }

    /// Loads `<run>/<component>/` and checks that its classes are `class_names`, in order.
    pub fn load_component(
        run: &Path,
        component: &str,
        class_names: &[String],
    ) -> Result<LoadedClassifier, LanguageError> {
        let dir = run.join(component);
        let loaded = LoadedClassifier::load(&dir, component)?;
        if loaded.config.class_names != class_names {
            return Err(LanguageError::Checkpoint {
                path: dir.join(checkpoint::CONFIG_FILE),
                message: format!(
                    "its {} classes are not the {} classes of a {component} (first: {:?})",
                    loaded.config.class_names.len(),
                    class_names.len(),
                    loaded.config.class_names.first()
                ),
            });
        }
        Ok(loaded)
    }

    /// Predicted class index and its probability for each text.
    pub fn predict(&self, texts: &[String]) -> Result<Vec<(u32, f32)>, LanguageError> {
        let ids = encode_all(&self.vocab, texts, self.config.train.max_tokens);
        Ok(crate::predict(&self.model, &ids, 256)?)
    }
}
