//! Reading an ALFRED root: `json_2.1.0/<split>/...` and the optional `splits/oct21.json`.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::raw::RawTraj;
use crate::trajectory::validate;
use crate::{AlfredError, Problem, Trajectory};

/// How strictly to load.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions {
    /// Fail on the first problem instead of reporting it and skipping the file or annotation.
    pub strict: bool,
}

/// A folder holding `json_2.1.0/` and optionally `splits/oct21.json`.
#[derive(Debug, Clone)]
pub struct AlfredRoot {
    root: PathBuf,
}

/// One entry of a split file: an episode.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitEntry {
    /// `<task folder>/<trial_id>` (just the trial id for test splits).
    pub task: String,
    /// Index into the trajectory's annotations.
    pub repeat_idx: usize,
}

/// The trajectories of one split, with every problem found while reading them.
#[derive(Debug, Clone)]
pub struct SplitData {
    /// The split's name.
    pub split: String,
    /// Usable trajectories, sorted by key.
    pub trajectories: Vec<Trajectory>,
    /// Problems: files that were skipped, and annotations that were excluded.
    pub problems: Vec<Problem>,
}

impl SplitData {
    /// Files that could not be used at all.
    pub fn skipped_files(&self) -> usize {
        self.problems.iter().filter(|p| p.file_skipped).count()
    }

    /// The line that counts the problems found (files skipped, annotations excluded); `None`
    /// when there is none.
    pub fn problems_line(&self) -> Option<String> {
        let (problems, skipped) = (self.problems.len(), self.skipped_files());
        (problems > 0).then(|| {
            format!(
                "{}: {problems} problem(s): {skipped} file(s) skipped, {} annotation(s) excluded (data-stats lists them)",
                self.split,
                problems - skipped
            )
        })
    }
}

impl AlfredRoot {
    /// Opens a root; fails when it has no `json_2.1.0` folder.
    pub fn open(root: impl Into<PathBuf>) -> Result<AlfredRoot, AlfredError> {
        let root = root.into();
        let json = root.join("json_2.1.0");
        if !json.is_dir() {
            return Err(AlfredError::NotARoot { path: root });
        }
        Ok(AlfredRoot { root })
    }

    /// The root folder.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// Split folders present under `json_2.1.0`, sorted.
    pub fn splits(&self) -> Result<Vec<String>, AlfredError> {
        let json = self.root.join("json_2.1.0");
        let mut splits = Vec::new();
        for entry in fs::read_dir(&json).map_err(|e| AlfredError::io(&json, e))? {
            let entry = entry.map_err(|e| AlfredError::io(&json, e))?;
            if entry.path().is_dir() {
                splits.push(entry.file_name().to_string_lossy().into_owned());
            }
        }
        splits.sort();
        Ok(splits)
    }

    /// The `traj_data.json` files of a split, sorted, with their keys.
    pub fn trajectory_files(&self, split: &str) -> Result<Vec<(String, PathBuf)>, AlfredError> {
        let dir = self.root.join("json_2.1.0").join(split);
        if !dir.is_dir() {
            return Err(AlfredError::MissingSplit {
                split: split.to_string(),
                path: dir,
            });
        }
        let mut files = Vec::new();
        collect_files(&dir, &dir, 0, &mut files)?;
        files.sort();
        Ok(files)
    }

    /// Loads every trajectory of a split, in parallel. Without `strict`, unusable files and
    /// misaligned annotations are reported in [`SplitData::problems`] and skipped.
    pub fn load_split(&self, split: &str, options: LoadOptions) -> Result<SplitData, AlfredError> {
        let files = self.trajectory_files(split)?;
        self.load_files(split, &files, options, &|| {})
    }

    /// Like [`AlfredRoot::load_split`], calling `tick` once per file read (for progress bars).
    pub fn load_files(
        &self,
        split: &str,
        files: &[(String, PathBuf)],
        options: LoadOptions,
        tick: &(dyn Fn() + Sync),
    ) -> Result<SplitData, AlfredError> {
        let results: Vec<(Result<Trajectory, Problem>, Vec<Problem>)> = files
            .par_iter()
            .map(|(key, path)| {
                let mut problems = Vec::new();
                let result = read_file(
                    path,
                    key.clone(),
                    &mut problems,
                    !split.starts_with("tests"),
                );
                tick();
                (result, problems)
            })
            .collect();
        let mut trajectories = Vec::with_capacity(results.len());
        let mut problems = Vec::new();
        for (result, annotation_problems) in results {
            match result {
                Ok(t) => trajectories.push(t),
                Err(p) => problems.push(p),
            }
            problems.extend(annotation_problems);
        }
        if options.strict {
            if let Some(first) = problems.into_iter().next() {
                return Err(AlfredError::Invalid(Box::new(first)));
            }
            problems = Vec::new();
        }
        Ok(SplitData {
            split: split.to_string(),
            trajectories,
            problems,
        })
    }

    /// Reads `splits/oct21.json`, or `None` when the root has no split file.
    pub fn split_file(&self) -> Result<Option<BTreeMap<String, Vec<SplitEntry>>>, AlfredError> {
        let path = self.root.join("splits").join("oct21.json");
        if !path.exists() {
            return Ok(None);
        }
        let bytes = fs::read(&path).map_err(|e| AlfredError::io(&path, e))?;
        let mut de = serde_json::Deserializer::from_slice(&bytes);
        let splits = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| AlfredError::Invalid(Box::new(Problem::from_json(&path, e))))?;
        Ok(Some(splits))
    }

    /// Split-file entries of `split` whose trajectory file is absent under this root.
    pub fn missing_entries(&self, split: &str, entries: &[SplitEntry]) -> Vec<SplitEntry> {
        let dir = self.root.join("json_2.1.0").join(split);
        entries
            .iter()
            .filter(|e| !dir.join(&e.task).join("traj_data.json").is_file())
            .cloned()
            .collect()
    }
}

fn collect_files(
    base: &Path,
    dir: &Path,
    depth: usize,
    out: &mut Vec<(String, PathBuf)>,
) -> Result<(), AlfredError> {
    let file = dir.join("traj_data.json");
    if depth > 0 && file.is_file() {
        let key = dir
            .strip_prefix(base)
            .unwrap_or(dir)
            .to_string_lossy()
            .replace('\\', "/");
        out.push((key, file));
        return Ok(());
    }
    if depth >= 3 {
        return Ok(());
    }
    for entry in fs::read_dir(dir).map_err(|e| AlfredError::io(dir, e))? {
        let entry = entry.map_err(|e| AlfredError::io(dir, e))?;
        let path = entry.path();
        if path.is_dir() {
            collect_files(base, &path, depth + 1, out)?;
        }
    }
    Ok(())
}

/// Reads and validates one `traj_data.json` of a train or validation split (a plan is required).
/// Problems that only exclude an annotation are pushed to `problems`.
pub fn read_trajectory(
    path: &Path,
    key: String,
    problems: &mut Vec<Problem>,
) -> Result<Trajectory, Problem> {
    read_file(path, key, problems, true)
}

fn read_file(
    path: &Path,
    key: String,
    problems: &mut Vec<Problem>,
    plan_required: bool,
) -> Result<Trajectory, Problem> {
    let bytes = fs::read(path)
        .map_err(|e| Problem::new(path, String::new(), format!("cannot read: {e}")))?;
    let mut de = serde_json::Deserializer::from_slice(&bytes);
    let raw: RawTraj =
        serde_path_to_error::deserialize(&mut de).map_err(|e| Problem::from_json(path, e))?;
    validate(raw, key, path, problems, plan_required)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_problems_line_counts_skipped_files_and_excluded_annotations() {
        let problem = |file_skipped| Problem {
            file: PathBuf::from("a/traj_data.json"),
            field: String::new(),
            message: "broken".into(),
            file_skipped,
        };
        let mut data = SplitData {
            split: "train".into(),
            trajectories: Vec::new(),
            problems: Vec::new(),
        };
        assert_eq!(data.problems_line(), None);
        data.problems = vec![problem(true), problem(false), problem(false)];
        assert_eq!(
            data.problems_line().unwrap(),
            "train: 3 problem(s): 1 file(s) skipped, 2 annotation(s) excluded (data-stats lists them)"
        );
    }
}
