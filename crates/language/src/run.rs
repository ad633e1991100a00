//! Training a text classifier end to end into a checkpoint folder, resumably, and loading it back.
//!
//! A component folder (`<run>/<component>/`) holds `model.safetensors`, `config.json`,
//! `vocab.json`, `optimizer.safetensors`, `manifest.json` and, written last,
//! `train_state.json`: hacr-nn's resumable checkpoint (the same files and `train_state.json`
//! format as every other trainer's) with the vocabulary beside it. After every epoch the folder
//! is a complete checkpoint; `resume` continues from the last finished epoch and replays exactly
//! what an uninterrupted run would have done.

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
use hacr_nn::checkpoint::{
    self, open_with_vocabulary, read_json, EpochSaver, OpenCheckpoint, TrainState, VOCAB_FILE,
};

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

impl ModelSizes {
    /// The paper's network for a language classifier (the PCC's and the OEM's): embedding 100,
    /// a BiLSTM of 512 per direction on the fused kernel, words seen fewer than twice read as
    /// `<unk>`, and a head with hidden layers of `head_hidden` widths.
    pub fn paper(head_hidden: Vec<usize>) -> ModelSizes {
        ModelSizes {
            embedding: 100,
            hidden: 512,
            head_hidden,
            kernel: LstmKernel::Fused,
            min_count: 2,
        }
    }
}

impl TrainConfig {
    /// The paper's optimisation of a language classifier: Adam 1e-3, batch 64, seed 1,
    /// `epochs` epochs with the last at a tenth of the rate, texts cut at `max_tokens` tokens,
    /// no word dropout.
    pub fn paper(epochs: usize, max_tokens: usize) -> TrainConfig {
        TrainConfig {
            epochs,
            batch_size: 64,
            adam: crate::AdamConfig::default(),
            lr_decay_epochs: vec![epochs],
            lr_decay: 0.1,
            seed: 1,
            max_tokens,
            word_dropout: 0.0,
        }
    }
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

/// How one of a run's text classifiers (the PCC, the OEM) is trained: its component, so its
/// folder `<run>/<component>/`, its classes in index order, its network and its optimisation.
#[derive(Debug, Clone)]
pub struct ClassifierTraining<'a> {
    /// Component name; folder, tensor prefix and manifest `component`.
    pub component: &'a str,
    /// Name of each class index.
    pub class_names: Vec<String>,
    /// Network sizes.
    pub sizes: &'a ModelSizes,
    /// Optimisation.
    pub train: &'a TrainConfig,
}

impl ClassifierTraining<'_> {
    /// Trains the classifier on `texts` labelled `labels` into `<run>/<component>/` as
    /// [`train_text_classifier`] does, continuing the run there with `resume`, and records
    /// `training_data` in its manifest.
    pub fn run_in(
        &self,
        run: &Path,
        texts: &[String],
        labels: &[u32],
        resume: bool,
        training_data: BTreeMap<String, serde_json::Value>,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<TrainOutcome, LanguageError> {
        let dir = run.join(self.component);
        let job = TrainJob {
            component: self.component,
            texts,
            labels,
            class_names: self.class_names.clone(),
            sizes: self.sizes.clone(),
            train: self.train.clone(),
            dir: &dir,
            resume,
            training_data,
        };
        train_text_classifier(&job, progress)
    }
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
///
/// With `job.resume` and a run in the folder, training goes on after the run's last finished
/// epoch, as hacr-nn's [`checkpoint::resume`] allows: refused unless the model, the vocabulary
/// threshold, the classes, the training settings and the number of texts are the run's. A run
/// may be extended with more epochs: the settings are compared at the run's own epoch count.
pub fn train_text_classifier(
    job: &TrainJob<'_>,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainOutcome, LanguageError> {
    let start = Instant::now();
    let dir = job.dir;
    let run_epochs = if job.resume {
        saved_epoch_count(dir)?
    } else {
        None
    };
    let vocab = if run_epochs.is_some() {
        Vocab::load(&dir.join(VOCAB_FILE))?
    } else {
        Vocab::build(job.texts.iter().map(String::as_str), job.sizes.min_count)
    };
    let config = checkpoint_config(job, &vocab, job.train.clone());
    let (varmap, model) = init_classifier(&config.classifier, job.component, job.train.seed)?;
    let mut adam = adam_for(&varmap, job.train.adam)?;
    let mut epochs: Vec<EpochReport> = Vec::new();
    if let Some(run_epochs) = run_epochs {
        // A run may be extended with more epochs; everything else must match. The shared resume
        // compares the settings whole, so it is given them at the run's own epoch count.
        let train = TrainConfig {
            epochs: run_epochs,
            ..job.train.clone()
        };
        let run_config = checkpoint_config(job, &vocab, train.clone());
        epochs = checkpoint::resume(
            dir,
            job.component,
            &run_config,
            &train,
            job.texts.len(),
            &varmap,
            &mut adam,
        )?
        .unwrap_or_default();
    }
    let resumed_epochs = epochs.len();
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
        epochs.push(report);
        save_all(job, &varmap, &adam, &config, &vocab, &epochs)?;
    }
    if resumed_epochs >= job.train.epochs && !dir.join(checkpoint::MANIFEST_FILE).is_file() {
        save_all(job, &varmap, &adam, &config, &vocab, &epochs)?;
    }
    let wall_seconds = start.elapsed().as_secs_f64();
    Ok(TrainOutcome {
        epochs,
        wall_seconds,
        texts_per_second: trained as f64 / wall_seconds.max(1e-9),
        examples: examples.len(),
        vocab_size: vocab.len(),
        resumed_epochs,
    })
}

/// The `config.json` of `job` with the vocabulary `vocab` and the training settings `train`.
fn checkpoint_config(
    job: &TrainJob<'_>,
    vocab: &Vocab,
    train: TrainConfig,
) -> ClassifierCheckpointConfig {
    ClassifierCheckpointConfig {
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
        train,
        class_names: job.class_names.clone(),
    }
}

/// The epoch count the run in `dir` was started with, from its `train_state.json`; `None` when
/// there is no run to resume. A train state of the format before hacr-nn's (`{"epochs": [...]}`
/// alone, without the settings) is refused: such a run can only be trained again.
fn saved_epoch_count(dir: &Path) -> Result<Option<usize>, LanguageError> {
    let path = dir.join(checkpoint::TRAIN_STATE_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let state: serde_json::Value = read_json(&path)?;
    if state.get("train").is_none() {
        return Err(LanguageError::Checkpoint {
            path,
            message: "cannot resume: written by an older hacr, it records no training settings; train again without resuming".into(),
        });
    }
    let state: TrainState<TrainConfig, serde::de::IgnoredAny> = serde_json::from_value(state)
        .map_err(|source| LanguageError::Json {
            path: path.clone(),
            source,
        })?;
    Ok(Some(state.train.epochs))
}

/// Saves the run after its last finished epoch in hacr-nn's resumable format, with the
/// vocabulary beside it ([`EpochSaver::save_with_vocabulary`]).
fn save_all(
    job: &TrainJob<'_>,
    varmap: &VarMap,
    adam: &crate::Adam,
    config: &ClassifierCheckpointConfig,
    vocab: &Vocab,
    epochs: &[EpochReport],
) -> Result<(), LanguageError> {
    let mut metrics = BTreeMap::new();
    if let Some(last) = epochs.last() {
        metrics.insert("train_loss".to_string(), last.loss);
        metrics.insert("train_accuracy".to_string(), last.train_accuracy);
    }
    let saver = EpochSaver {
        dir: job.dir,
        component: job.component,
        config,
        train: job.train.clone(),
        samples: job.texts.len(),
        training_data: &job.training_data,
    };
    Ok(saver.save_with_vocabulary(varmap, adam, epochs, metrics, vocab)?)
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
        let (opened, vocab) = open_with_vocabulary::<ClassifierCheckpointConfig, Vocab>(
            dir,
            component,
            component,
            |config| config.classifier.encoder.vocab_size,
        )?;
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

    /// Every class's probability for each text.
    pub fn probabilities(&self, texts: &[String]) -> Result<Vec<Vec<f32>>, LanguageError> {
        let ids = encode_all(&self.vocab, texts, self.config.train.max_tokens);
        Ok(crate::probabilities(&self.model, &ids, 256)?)
    }

    /// Predicted class index and its probability for each text.
    pub fn predict(&self, texts: &[String]) -> Result<Vec<(u32, f32)>, LanguageError> {
        let ids = encode_all(&self.vocab, texts, self.config.train.max_tokens);
        Ok(crate::predict(&self.model, &ids, 256)?)
    }
}
