//! An ALFRED root opened for a job: its splits read with progress, the floor plans of every
//! split rebuilt into replicas (with ALFRED's layouts of reachable positions, `<root>/layouts`,
//! where the root has them), or the embedded synthetic set written to a temporary folder.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use hacr_alfred::{AlfredRoot, LoadOptions, RootReport, SplitData, SyntheticConfig};
use hacr_sim::Replicas;

use crate::{EpisodeError, Progress, Source};

/// An ALFRED root to read, and the words reports name it by.
#[derive(Debug)]
pub struct AlfredData {
    /// The root.
    pub root: AlfredRoot,
    /// How reports name it: its path, or `embedded synthetic set`.
    pub source: String,
    /// The folder of ALFRED's layouts (`FloorPlanN-layout.npy`) whose reachable positions add
    /// free cells to the replicas: `<root>/layouts` where it exists; `None` keeps the cells
    /// some expert stood on.
    pub layouts: Option<PathBuf>,
    /// Keeps the temporary folder of the embedded set alive.
    _embedded: Option<tempfile::TempDir>,
}

impl AlfredData {
    /// The ALFRED root at `path`, named by its path; a folder without `json_2.1.0/` is
    /// refused.
    pub fn open(path: &Path) -> Result<AlfredData, EpisodeError> {
        let layouts = path.join("layouts");
        Ok(AlfredData {
            root: AlfredRoot::open(path)?,
            source: path.display().to_string(),
            layouts: layouts.is_dir().then_some(layouts),
            _embedded: None,
        })
    }

    /// The embedded synthetic data set (template language written for hacr) written as an
    /// ALFRED root into a temporary folder, removed when the value is dropped.
    pub fn embedded() -> Result<AlfredData, EpisodeError> {
        let folder = tempfile::tempdir().map_err(EpisodeError::Embedded)?;
        let trajectories = hacr_alfred::generate_synthetic(&SyntheticConfig::default());
        hacr_alfred::write_synthetic_root(folder.path(), &trajectories)
            .map_err(EpisodeError::Embedded)?;
        Ok(AlfredData {
            root: AlfredRoot::open(folder.path())?,
            source: "embedded synthetic set".into(),
            layouts: None,
            _embedded: Some(folder),
        })
    }

    /// Reads `split` in one progress phase (`reading <split>`, a unit per file), noting how
    /// many problems were found; `strict` fails on the first one instead.
    pub fn load_split(
        &self,
        split: &str,
        strict: bool,
        progress: &dyn Progress,
    ) -> Result<SplitData, EpisodeError> {
        let files = self.root.trajectory_files(split)?;
        progress.phase(&format!("reading {split}"), files.len() as u64);
        let options = LoadOptions { strict };
        let loaded = (self.root).load_files(split, &files, options, &|| progress.advance(1))?;
        if let Some(line) = loaded.problems_line() {
            progress.note(&line);
        }
        Ok(loaded)
    }

    /// Every split under the root (see [`AlfredData::load_split`]), with the floor plans
    /// rebuilt from all of them (and from [`AlfredData::layouts`] when set).
    pub fn load_replicas(&self, progress: &dyn Progress) -> Result<Replicas, EpisodeError> {
        let mut splits = Vec::new();
        for split in self.root.splits()? {
            let loaded = self.load_split(&split, false, progress)?;
            splits.push((split, loaded.trajectories));
        }
        Ok(match &self.layouts {
            Some(layouts) => Replicas::with_layouts(splits, layouts),
            None => Replicas::new(splits),
        })
    }

    /// What the root holds: `splits` (every split when empty), each read with
    /// [`AlfredData::load_split`] and counted, and what is wrong or absent in them.
    pub fn report(
        &self,
        splits: &[String],
        strict: bool,
        progress: &dyn Progress,
    ) -> Result<RootReport, EpisodeError> {
        let splits = match splits.is_empty() {
            true => self.root.splits()?,
            false => splits.to_vec(),
        };
        let mut loaded = Vec::new();
        for split in splits {
            let data = self.load_split(&split, strict, progress)?;
            loaded.push((split, data));
        }
        Ok(RootReport::of(&self.root, &self.source, loaded)?)
    }

    /// The replayed experts of `split`, in the replicas of every split.
    pub fn source(&self, split: &str, progress: &dyn Progress) -> Result<Source, EpisodeError> {
        Source::replicas(Arc::new(self.load_replicas(progress)?), split)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;

    #[test]
    fn the_embedded_set_reads_as_a_root_of_two_splits() {
        let data = AlfredData::embedded().unwrap();
        assert_eq!(data.source, "embedded synthetic set");
        let all = data.report(&[], false, &Silent).unwrap();
        let splits: Vec<&String> = all.splits.keys().collect();
        assert_eq!(splits, ["train", "valid_seen"]);
        let one = data.report(&["valid_seen".into()], true, &Silent).unwrap();
        assert_eq!(one.splits.len(), 1);
        let trajectories = |r: &RootReport| r.splits["valid_seen"].trajectories;
        assert_eq!((trajectories(&one), trajectories(&all)), (80, 80));
        let source = data.source("valid_seen", &Silent).unwrap();
        assert_eq!(source.count(), Some(80));
        assert!(data.source("test", &Silent).is_err());
    }
}
