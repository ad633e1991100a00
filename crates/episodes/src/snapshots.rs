//! Copies of a component's checkpoint after each finished epoch, for curves against epoch
//! (the paper's Fig. 4a and Fig. 6): `ROOT/epoch-<n>/<component>/` holds what the component
//! folder held after its `n`-th epoch (counted from 1), the optimizer state left out, so the
//! usual loaders read it as a run folder.

use std::path::{Path, PathBuf};

use crate::EpisodeError;

/// The files of a component folder a snapshot keeps: everything a loader reads.
const KEPT: [&str; 5] = [
    "config.json",
    "manifest.json",
    "model.safetensors",
    "train_state.json",
    "vocab.json",
];

/// The run folder holding the snapshot of epoch `n` (from 1) under `root`.
pub fn epoch_run(root: &Path, n: usize) -> PathBuf {
    root.join(format!("epoch-{n}"))
}

/// Takes the snapshots of one component as its training goes: a training step of epoch index
/// `e` (from 0) finds the component folder holding epoch `e - 1`'s save, so the first step of
/// each epoch keeps the one before, and [`EpochSnapshots::finish`] keeps the last. A snapshot
/// already kept is left alone (a resumed run).
pub(crate) struct EpochSnapshots {
    root: Option<PathBuf>,
    dir: PathBuf,
    error: Option<EpisodeError>,
}

impl EpochSnapshots {
    /// Snapshots of the component folder `dir` under `root` (none when `root` is `None`).
    pub(crate) fn new(root: Option<&Path>, dir: &Path) -> EpochSnapshots {
        EpochSnapshots {
            root: root.map(Path::to_path_buf),
            dir: dir.to_path_buf(),
            error: None,
        }
    }

    /// Called at step `step` of epoch index `epoch`.
    pub(crate) fn step(&mut self, epoch: usize, step: usize) {
        if step == 0 && epoch > 0 {
            self.keep(epoch);
        }
    }

    /// `progress(epoch, step, steps, loss)` of a trainer with the snapshots taken at every step
    /// before it.
    pub(crate) fn around<'a>(
        &'a mut self,
        mut progress: impl FnMut(usize, usize, usize, f64) + 'a,
    ) -> impl FnMut(usize, usize, usize, f64) + 'a {
        move |epoch, step, steps, loss| {
            self.step(epoch, step);
            progress(epoch, step, steps, loss);
        }
    }

    /// Keeps the last of `epochs` finished epochs and returns the first copy that failed.
    pub(crate) fn finish(mut self, epochs: usize) -> Result<(), EpisodeError> {
        if epochs > 0 {
            self.keep(epochs);
        }
        self.error.map_or(Ok(()), Err)
    }

    fn keep(&mut self, n: usize) {
        let (Some(root), None) = (&self.root, &self.error) else {
            return;
        };
        let Some(component) = self.dir.file_name() else {
            return;
        };
        let target = epoch_run(root, n).join(component);
        if target.join("manifest.json").is_file() {
            return;
        }
        let tmp = target.with_extension("tmp");
        let copied = (|| {
            if tmp.exists() {
                std::fs::remove_dir_all(&tmp)?;
            }
            std::fs::create_dir_all(&tmp)?;
            for file in KEPT {
                let from = self.dir.join(file);
                if from.is_file() {
                    std::fs::copy(&from, tmp.join(file))?;
                }
            }
            if target.exists() {
                std::fs::remove_dir_all(&target)?;
            }
            std::fs::rename(&tmp, &target)
        })();
        if let Err(e) = copied {
            self.error = Some(EpisodeError::Write {
                path: target,
                message: format!("keeping epoch {n}'s checkpoint: {e}"),
            });
        }
    }
}
