//! Checkpoints: `<run>/<component>/{model.safetensors, config.json, manifest.json}`.
//!
//! Every file is written to a temporary name and renamed, so a crash never leaves a partial
//! checkpoint. Loading ([`open_checkpoint`], then [`OpenCheckpoint::load`]) checks the manifest
//! (component, format version, vocabulary hash) before any tensor, reads the config, builds the
//! model, then checks every tensor's presence and shape, and names the tensor and file that
//! differ.
//!
//! A model that reads words keeps its vocabulary beside its weights as `vocab.json`, with the
//! vocabulary's hash in the manifest: [`open_with_vocabulary`] loads such a model checked
//! against it, [`EpochSaver::start_with_vocabulary`] refuses to resume a run of another
//! vocabulary and [`EpochSaver::save_with_vocabulary`] writes it with every save. hacr-nn knows
//! a vocabulary only through the [`Vocabulary`] trait (hacr-language's `Vocab` implements it).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use candle_core::Device;
use candle_nn::{VarBuilder, VarMap};
use hacr_types::{Manifest, MANIFEST_FORMAT_VERSION};
use serde::{de::DeserializeOwned, Serialize};

use crate::{seeded_var_builder, Adam, NnError};

/// Weights file name.
pub const MODEL_FILE: &str = "model.safetensors";
/// Optimizer state file name.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Config file name.
pub const CONFIG_FILE: &str = "config.json";
/// Manifest file name.
pub const MANIFEST_FILE: &str = "manifest.json";
/// File of a resumable run recording its settings and finished epochs.
pub const TRAIN_STATE_FILE: &str = "train_state.json";
/// The vocabulary file beside the weights of a model that reads words.
pub const VOCAB_FILE: &str = "vocab.json";

/// A word vocabulary saved as [`VOCAB_FILE`] beside a model's weights, its hash recorded in the
/// manifest. A checkpoint needs nothing more of it than these four things.
pub trait Vocabulary: Sized {
    /// Its entries, special tokens included: the size of the model's embedding.
    fn entries(&self) -> usize;
    /// The hash the manifest records.
    fn content_hash(&self) -> String;
    /// Writes it to `path` atomically.
    fn write(&self, path: &Path) -> Result<(), NnError>;
    /// Reads it from `path`.
    fn read(path: &Path) -> Result<Self, NnError>;
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> NnError + '_ {
    move |source| NnError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NnError> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(io(parent))?;
    }
    let tmp = tmp_path(path);
    fs::write(&tmp, bytes).map_err(io(&tmp))?;
    fs::rename(&tmp, path).map_err(io(path))
}

/// Writes a JSON value atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), NnError> {
    let bytes = serde_json::to_vec_pretty(value).map_err(|source| NnError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_atomic(path, &bytes)
}

/// Reads a JSON file, naming the file on error.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, NnError> {
    let bytes = fs::read(path).map_err(io(path))?;
    serde_json::from_slice(&bytes).map_err(|source| NnError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Saves tensors as safetensors atomically.
pub fn save_tensors(
    path: &Path,
    tensors: &std::collections::HashMap<String, candle_core::Tensor>,
) -> Result<(), NnError> {
    if let Some(parent) = path.parent() {
        fs::create_dir_all(parent).map_err(io(parent))?;
    }
    let tmp = tmp_path(path);
    candle_core::safetensors::save(tensors, &tmp)?;
    fs::rename(&tmp, path).map_err(io(path))
}

/// Writes a component's weights, config and manifest under `dir`; the manifest goes last, so a
/// folder with a manifest always holds a complete checkpoint.
pub fn save_checkpoint(
    dir: &Path,
    varmap: &VarMap,
    config: &impl Serialize,
    manifest: &Manifest,
) -> Result<(), NnError> {
    save_weights(dir, varmap)?;
    write_json(&dir.join(CONFIG_FILE), config)?;
    write_json(&dir.join(MANIFEST_FILE), manifest)
}

/// Writes the variables of `varmap` to `<dir>/model.safetensors` atomically.
pub fn save_weights(dir: &Path, varmap: &VarMap) -> Result<(), NnError> {
    let tensors = varmap
        .data()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
        .collect();
    save_tensors(&dir.join(MODEL_FILE), &tensors)
}

/// Reads and checks a component's manifest: right component, known format, and (when given)
/// the vocabulary hash the caller will encode text with.
pub fn read_manifest(
    dir: &Path,
    component: &str,
    vocab_hash: Option<&str>,
) -> Result<Manifest, NnError> {
    let path = dir.join(MANIFEST_FILE);
    if !path.is_file() {
        return Err(NnError::Checkpoint {
            path,
            message: "manifest.json is missing: not a checkpoint folder, or an unfinished one"
                .into(),
        });
    }
    let manifest: Manifest = read_json(&path)?;
    let bad = |message: String| NnError::Checkpoint {
        path: path.clone(),
        message,
    };
    if manifest.component != component {
        return Err(bad(format!(
            "holds component {:?}, expected {component:?}",
            manifest.component
        )));
    }
    if manifest.format_version != MANIFEST_FORMAT_VERSION {
        return Err(bad(format!(
            "format_version {} is not the supported {MANIFEST_FORMAT_VERSION}",
            manifest.format_version
        )));
    }
    if let Some(hash) = vocab_hash {
        if manifest.vocab_hash != hash {
            return Err(bad(format!(
                "was trained with vocabulary {}, but the vocabulary given has hash {hash}: the run's vocab.json does not belong to this model",
                manifest.vocab_hash
            )));
        }
    }
    Ok(manifest)
}

/// A component folder opened for loading, as [`open_checkpoint`] returns it: the manifest read
/// and checked, `config.json` read. [`OpenCheckpoint::load`] then builds the model and loads its
/// weights. Every checkpointed component loads this way:
///
/// ```no_run
/// # fn main() -> Result<(), hacr_nn::NnError> {
/// use hacr_nn::checkpoint::open_checkpoint;
///
/// #[derive(serde::Deserialize)]
/// struct Config {
///     inputs: usize,
///     outputs: usize,
/// }
///
/// let dir = std::path::Path::new("run/probe");
/// let checkpoint = open_checkpoint::<Config>(dir, "probe", None)?;
/// let (layer, _varmap) = checkpoint.load(|config, vb| {
///     candle_nn::linear(config.inputs, config.outputs, vb.pp("probe"))
/// })?;
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct OpenCheckpoint<C> {
    /// The component folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// Its `config.json`.
    pub config: C,
}

/// Opens the checkpoint of `component` in `dir`: reads and checks the manifest as
/// [`read_manifest`] does (the vocabulary hash when one is given), then reads `config.json`.
/// Errors name the file, and the field that does not fit.
pub fn open_checkpoint<C: DeserializeOwned>(
    dir: &Path,
    component: &str,
    vocab_hash: Option<&str>,
) -> Result<OpenCheckpoint<C>, NnError> {
    let manifest = read_manifest(dir, component, vocab_hash)?;
    let config = read_json(&dir.join(CONFIG_FILE))?;
    Ok(OpenCheckpoint {
        dir: dir.to_path_buf(),
        manifest,
        config,
    })
}

impl<C> OpenCheckpoint<C> {
    /// Builds the model with `build` from the config and a `VarBuilder` over a fresh `VarMap`
    /// (f32, on the CPU; the seeded initial values are all overwritten), then loads
    /// `model.safetensors` into it as [`load_weights`] does: every variable present with its
    /// shape, and no other tensor. Returns the model and its variables. A config the model
    /// cannot be built from is refused naming `config.json`.
    pub fn load<M>(
        &self,
        build: impl FnOnce(&C, VarBuilder<'static>) -> candle_core::Result<M>,
    ) -> Result<(M, VarMap), NnError> {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, 0, &Device::Cpu);
        let model = build(&self.config, vb).map_err(|e| NnError::Checkpoint {
            path: self.dir.join(CONFIG_FILE),
            message: format!("the model it describes cannot be built: {e}"),
        })?;
        load_weights(&self.dir, &varmap)?;
        Ok((model, varmap))
    }
}

/// Opens the checkpoint of `component` in `dir` for a model that reads words: reads
/// `vocab.json` first (a folder without one is refused as holding no trained `what`), opens the
/// checkpoint checked against the vocabulary's hash as [`open_checkpoint`] does, then checks
/// the vocabulary size the config records, `vocab_size(&config)`, against the file's entries.
/// Returns the opened checkpoint and the vocabulary.
pub fn open_with_vocabulary<C: DeserializeOwned, V: Vocabulary>(
    dir: &Path,
    component: &str,
    what: &str,
    vocab_size: impl FnOnce(&C) -> usize,
) -> Result<(OpenCheckpoint<C>, V), NnError> {
    let vocab_path = dir.join(VOCAB_FILE);
    if !vocab_path.is_file() {
        return Err(NnError::Mismatch {
            path: vocab_path,
            message: format!("is missing: {} holds no trained {what}", dir.display()),
        });
    }
    let vocab = V::read(&vocab_path)?;
    let open = open_checkpoint::<C>(dir, component, Some(&vocab.content_hash()))?;
    let size = vocab_size(&open.config);
    if size != vocab.entries() {
        return Err(NnError::Mismatch {
            path: dir.join(CONFIG_FILE),
            message: format!(
                "vocab_size {size} but vocab.json has {} entries",
                vocab.entries()
            ),
        });
    }
    Ok((open, vocab))
}

/// Refuses to resume the run in `dir` with `vocab` when the run's `vocab.json` is another
/// vocabulary, naming the file; a folder without one has nothing to compare.
pub fn check_vocabulary<V: Vocabulary>(dir: &Path, vocab: &V) -> Result<(), NnError> {
    let path = dir.join(VOCAB_FILE);
    if !path.is_file() {
        return Ok(());
    }
    let theirs = V::read(&path)?;
    if theirs.content_hash() != vocab.content_hash() {
        return Err(NnError::Mismatch {
            path,
            message: format!(
                "cannot resume: the run's vocabulary (hash {}) is not the one the samples give ({})",
                theirs.content_hash(),
                vocab.content_hash()
            ),
        });
    }
    Ok(())
}

/// Loads `model.safetensors` under `dir` into the variables of a built model. Every variable
/// must be present with its shape, and the file may hold no other tensor.
pub fn load_weights(dir: &Path, varmap: &VarMap) -> Result<(), NnError> {
    let path = dir.join(MODEL_FILE);
    if !path.is_file() {
        return Err(NnError::Checkpoint {
            path,
            message: "model.safetensors is missing".into(),
        });
    }
    let bad = |message: String| NnError::Checkpoint {
        path: path.clone(),
        message,
    };
    let tensors = candle_core::safetensors::load(&path, &Device::Cpu)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    let data = varmap.data().lock().unwrap_or_else(|e| e.into_inner());
    for (name, var) in data.iter() {
        let t = tensors.get(name).ok_or_else(|| {
            bad(format!(
                "tensor {name} is missing (the model expects shape {:?})",
                var.dims()
            ))
        })?;
        if t.dims() != var.dims() {
            return Err(bad(format!(
                "tensor {name} has shape {:?}, but the model expects {:?}",
                t.dims(),
                var.dims()
            )));
        }
        var.set(&t.to_device(var.device())?.to_dtype(var.dtype())?)?;
    }
    let known: BTreeSet<&String> = data.keys().collect();
    if let Some(extra) = tensors.keys().find(|k| !known.contains(k)) {
        return Err(bad(format!(
            "tensor {extra} is not part of the model (another configuration?)"
        )));
    }
    Ok(())
}

/// What a resumable run records beside its weights: the training settings, the number of
/// samples it trains on, and each finished epoch's figures.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct TrainState<T, E> {
    /// The training settings.
    pub train: T,
    /// Samples per epoch.
    pub samples: usize,
    /// The finished epochs' figures, in order.
    pub epochs: Vec<E>,
}

/// Removes `<dir>/manifest.json` if there is one, marking the folder unfinished until the next
/// save writes it again. A save that writes files of its own beside [`save_resumable`]'s (the
/// language classifiers' `vocab.json`) calls this before writing them.
pub fn remove_manifest(dir: &Path) -> Result<(), NnError> {
    let path = dir.join(MANIFEST_FILE);
    if path.exists() {
        fs::remove_file(&path).map_err(io(&path))?;
    }
    Ok(())
}

/// Writes a checkpoint a run can resume from: the optimizer's state, weights, `config`, the
/// manifest and `state`. The old train state and manifest are removed first, the manifest
/// written after the weights and the train state last, so a folder with a manifest always
/// holds one matching set, and a save cut off anywhere leaves no train state: a rerun finds
/// nothing to resume and trains the run again from its start, to the same weights.
pub fn save_resumable<T: Serialize, E: Serialize>(
    dir: &Path,
    varmap: &VarMap,
    adam: &Adam,
    config: &impl Serialize,
    state: &TrainState<T, E>,
    manifest: &Manifest,
) -> Result<(), NnError> {
    begin_save(dir)?;
    save_tensors(&dir.join(OPTIMIZER_FILE), &adam.state()?)?;
    save_checkpoint(dir, varmap, config, manifest)?;
    write_json(&dir.join(TRAIN_STATE_FILE), state)
}

/// Removes the train state and the manifest before a resumable save writes anything, so a save
/// cut off from here on leaves nothing a rerun resumes from.
fn begin_save(dir: &Path) -> Result<(), NnError> {
    let state = dir.join(TRAIN_STATE_FILE);
    if state.exists() {
        fs::remove_file(&state).map_err(io(&state))?;
    }
    remove_manifest(dir)
}

/// A resumable run's checkpoint folder and what each of its saves records: the component, the
/// model's configuration, the training settings, the number of samples per epoch and the
/// manifest's `training_data`. The epoch loop asks it for the epochs to go on from, and calls
/// [`EpochSaver::save`] after every epoch.
#[derive(Debug, Clone, Copy)]
pub struct EpochSaver<'a, C, T> {
    /// The checkpoint folder.
    pub dir: &'a Path,
    /// The component name, which the manifest records and a resume checks.
    pub component: &'a str,
    /// The model's configuration.
    pub config: &'a C,
    /// The training settings.
    pub train: T,
    /// Samples per epoch.
    pub samples: usize,
    /// The manifest's `training_data`.
    pub training_data: &'a BTreeMap<String, serde_json::Value>,
}

impl<C, T> EpochSaver<'_, C, T>
where
    C: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug,
    T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug + Clone,
{
    /// The finished epochs to go on from: with `resume_run`, those of the run in the folder (its
    /// weights and optimizer state loaded into `varmap` and `adam`, as [`resume`] does, refused
    /// on the same grounds); otherwise, or when the folder holds no run, none.
    pub fn start<E: DeserializeOwned>(
        &self,
        resume_run: bool,
        varmap: &VarMap,
        adam: &mut Adam,
    ) -> Result<Vec<E>, NnError> {
        if !resume_run {
            return Ok(Vec::new());
        }
        let done = resume(
            self.dir,
            self.component,
            self.config,
            &self.train,
            self.samples,
            varmap,
            adam,
        )?;
        Ok(done.unwrap_or_default())
    }

    /// As [`EpochSaver::start`] does, after refusing a run to resume whose `vocab.json` is not
    /// `vocab` (see [`check_vocabulary`]).
    pub fn start_with_vocabulary<E: DeserializeOwned, V: Vocabulary>(
        &self,
        resume_run: bool,
        varmap: &VarMap,
        adam: &mut Adam,
        vocab: &V,
    ) -> Result<Vec<E>, NnError> {
        if resume_run {
            check_vocabulary(self.dir, vocab)?;
        }
        self.start(resume_run, varmap, adam)
    }

    /// Saves the run after its last finished epoch (as [`save_resumable`] does), with `metrics`
    /// in the manifest.
    pub fn save<E: Serialize + Clone>(
        &self,
        varmap: &VarMap,
        adam: &Adam,
        epochs: &[E],
        metrics: BTreeMap<String, f64>,
    ) -> Result<(), NnError> {
        self.save_hashed(varmap, adam, epochs, metrics, String::new())
    }

    /// Saves as [`EpochSaver::save`] does, with `vocab` beside the weights as `vocab.json` and
    /// its hash in the manifest. The old train state and manifest are removed before the
    /// vocabulary is written.
    pub fn save_with_vocabulary<E: Serialize + Clone, V: Vocabulary>(
        &self,
        varmap: &VarMap,
        adam: &Adam,
        epochs: &[E],
        metrics: BTreeMap<String, f64>,
        vocab: &V,
    ) -> Result<(), NnError> {
        begin_save(self.dir)?;
        vocab.write(&self.dir.join(VOCAB_FILE))?;
        self.save_hashed(varmap, adam, epochs, metrics, vocab.content_hash())
    }

    /// Saves with `vocab_hash` in the manifest.
    fn save_hashed<E: Serialize + Clone>(
        &self,
        varmap: &VarMap,
        adam: &Adam,
        epochs: &[E],
        metrics: BTreeMap<String, f64>,
        vocab_hash: String,
    ) -> Result<(), NnError> {
        let state = TrainState {
            train: self.train.clone(),
            samples: self.samples,
            epochs: epochs.to_vec(),
        };
        let manifest = Manifest::new(
            self.component,
            vocab_hash,
            self.training_data.clone(),
            metrics,
        );
        save_resumable(self.dir, varmap, adam, self.config, &state, &manifest)
    }
}

/// Loads the run in `dir` into `varmap` and `adam` to continue it, and returns its finished
/// epochs; `None` when `dir` holds no train state (nothing to resume). Refused, naming the
/// file: a save cut off before its manifest, another component, a model `config` or training
/// settings `train` other than the run's, another number of samples.
pub fn resume<C, T, E>(
    dir: &Path,
    component: &str,
    config: &C,
    train: &T,
    samples: usize,
    varmap: &VarMap,
    adam: &mut Adam,
) -> Result<Option<Vec<E>>, NnError>
where
    C: DeserializeOwned + PartialEq + std::fmt::Debug,
    T: DeserializeOwned + PartialEq + std::fmt::Debug,
    E: DeserializeOwned,
{
    let state_path = dir.join(TRAIN_STATE_FILE);
    if !state_path.is_file() {
        return Ok(None);
    }
    let refuse = |path: &Path, message: String| NnError::Checkpoint {
        path: path.to_path_buf(),
        message: format!("cannot resume: {message}"),
    };
    read_manifest(dir, component, None).map_err(|e| {
        refuse(
            dir,
            format!("the last save was interrupted or is not this component's ({e}); train again without resuming"),
        )
    })?;
    let config_path = dir.join(CONFIG_FILE);
    let saved: C = read_json(&config_path)?;
    if &saved != config {
        return Err(refuse(
            &config_path,
            format!("the run's model is {saved:?}, this one {config:?}"),
        ));
    }
    let state: TrainState<T, E> = read_json(&state_path)?;
    if &state.train != train {
        return Err(refuse(
            &state_path,
            format!("the run was trained with {:?}, now {train:?}", state.train),
        ));
    }
    if state.samples != samples {
        return Err(refuse(
            &state_path,
            format!(
                "the run was trained on {} samples, now {samples}",
                state.samples
            ),
        ));
    }
    load_weights(dir, varmap)?;
    adam.load_state(&dir.join(OPTIMIZER_FILE))?;
    Ok(Some(state.epochs))
}
