//! What the training jobs share: the progress a trainer reports, a manifest's `training_data`
//! from named fields, the list of what a job left out beside a run's checkpoints, and the
//! refusal of a component folder that holds no trained level.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::{json, Value};

use crate::policies::LeftOut;
use crate::{EpisodeError, Progress, Skipped};

/// Starts the phase `name` of a trainer's steps (`samples` per epoch in batches of `batch`,
/// for `epochs` epochs) and returns the `progress(epoch, step, steps, loss)` the trainer calls:
/// a unit of work per step and, every 20th step of an epoch, a line `<name>: epoch <e> loss
/// <l>`.
pub(crate) fn training_progress<'a>(
    progress: &'a dyn Progress,
    name: &'a str,
    samples: usize,
    batch: usize,
    epochs: usize,
) -> impl FnMut(usize, usize, usize, f64) + 'a {
    progress.phase(name, (samples.div_ceil(batch.max(1)) * epochs) as u64);
    move |epoch, step, _, loss| {
        if step.is_multiple_of(20) {
            progress.message(&format!("{name}: epoch {epoch} loss {loss:.4}"));
        }
        progress.advance(1);
    }
}

/// A manifest's `training_data` of the named `fields`.
pub(crate) fn training_data(
    fields: impl IntoIterator<Item = (&'static str, Value)>,
) -> BTreeMap<String, Value> {
    fields
        .into_iter()
        .map(|(name, value)| (name.to_string(), value))
        .collect()
}

/// Writes `run/<file>`: every sample a job left out and every episode it could not walk.
pub(crate) fn write_left_out(
    run: &Path,
    file: &str,
    left_out: &[LeftOut],
    skipped: &[Skipped],
) -> Result<(), EpisodeError> {
    std::fs::create_dir_all(run).map_err(|e| EpisodeError::Write {
        path: run.to_path_buf(),
        message: e.to_string(),
    })?;
    hacr_nn::checkpoint::write_json(
        &run.join(file),
        &json!({ "left_out": left_out, "skipped": skipped }),
    )?;
    Ok(())
}

/// Refuses the component folder `dir` when it has no manifest: it holds no trained `what`,
/// and `train` is the command that trains one.
pub(crate) fn require_trained(dir: &Path, what: &str, train: &str) -> Result<(), EpisodeError> {
    if dir.join(hacr_nn::checkpoint::MANIFEST_FILE).is_file() {
        return Ok(());
    }
    Err(EpisodeError::Invalid(format!(
        "{} holds no trained {what} (no manifest.json): train it with `{train}`",
        dir.display()
    )))
}
