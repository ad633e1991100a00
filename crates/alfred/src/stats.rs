//! Counts over a loaded split, as `cargo xtask data-stats` prints them.

use std::collections::BTreeMap;

use serde::Serialize;

use hacr_types::{SubgoalKind, Table};

use crate::SplitData;

/// Counts of one split.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SplitStats {
    /// Usable trajectories.
    pub trajectories: usize,
    /// Annotations in the usable files.
    pub annotations: usize,
    /// Annotations whose instructions line up with the plan (the others are problems).
    pub aligned_annotations: usize,
    /// Instructions of aligned annotations.
    pub instructions: usize,
    /// Annotations with one instruction fewer than subgoals, handled by merging the last subgoal.
    pub merged_annotations: usize,
    /// Subgoals per type as written in the files (appended NoOps not counted).
    pub subgoals: BTreeMap<String, usize>,
    /// Plans that lacked the final NoOp (the loader appended it).
    pub noop_appended: usize,
    /// Expert low actions.
    pub low_actions: usize,
    /// Trajectories per task type.
    pub task_types: BTreeMap<String, usize>,
    /// Distinct floor plans.
    pub floor_plans: usize,
    /// Files that were skipped because of a problem.
    pub files_with_problems: usize,
    /// Annotations excluded because of a problem.
    pub annotations_excluded: usize,
}

impl SplitStats {
    /// Counts a loaded split.
    pub fn of(data: &SplitData) -> SplitStats {
        let mut stats = SplitStats::default();
        let mut floor_plans = std::collections::BTreeSet::new();
        for t in &data.trajectories {
            stats.trajectories += 1;
            stats.annotations += t.n_annotations_in_file;
            stats.aligned_annotations += t.annotations.len();
            stats.instructions += t
                .annotations
                .iter()
                .map(|a| a.text.instructions.len())
                .sum::<usize>();
            stats.merged_annotations += t.annotations.iter().filter(|a| a.merged_last).count();
            let n_written = t.subgoals.len() - usize::from(t.noop_appended);
            for s in &t.subgoals[..n_written] {
                *stats
                    .subgoals
                    .entry(s.kind.alfred_name().to_string())
                    .or_default() += 1;
            }
            stats.noop_appended += usize::from(t.noop_appended);
            stats.low_actions += t.low_actions.len();
            let task_type = t.task_type.map(|tt| tt.alfred_name()).unwrap_or("(none)");
            *stats.task_types.entry(task_type.to_string()).or_default() += 1;
            floor_plans.insert(t.scene.scene_num);
        }
        stats.floor_plans = floor_plans.len();
        stats.files_with_problems = data.problems.iter().filter(|p| p.file_skipped).count();
        stats.annotations_excluded = data.problems.iter().filter(|p| !p.file_skipped).count();
        stats
    }
}

/// What a split-file entry list holds against the folders: entries, those whose file is absent.
#[derive(Debug, Clone, Serialize)]
pub struct SplitFileReport {
    /// Entries of the split in `splits/oct21.json`.
    pub entries: usize,
    /// Entries whose trajectory file is absent.
    pub missing: usize,
    /// Whether the split's folder exists under `json_2.1.0/`.
    pub folder_present: bool,
    /// The absent entries, as `task (repeat_idx n)`.
    pub missing_examples: Vec<String>,
}

/// What an ALFRED root holds and what is wrong or absent in it, as `data-stats` reports it.
#[derive(Debug, Clone, Serialize)]
pub struct RootReport {
    /// Where the root is.
    pub root: String,
    /// Counts per split read.
    pub splits: BTreeMap<String, SplitStats>,
    /// The split file's entries per split, when the root has one.
    pub split_file: Option<BTreeMap<String, SplitFileReport>>,
    /// The problems of each split read.
    pub problems: BTreeMap<String, Vec<crate::Problem>>,
}

impl RootReport {
    /// The report of `root` (described as `source`) from the splits read from it.
    pub fn of(
        root: &crate::AlfredRoot,
        source: &str,
        loaded: Vec<(String, SplitData)>,
    ) -> Result<RootReport, crate::AlfredError> {
        let mut report = RootReport {
            root: source.to_string(),
            splits: BTreeMap::new(),
            split_file: None,
            problems: BTreeMap::new(),
        };
        for (split, data) in loaded {
            report.splits.insert(split.clone(), SplitStats::of(&data));
            report.problems.insert(split, data.problems);
        }
        if let Some(split_file) = root.split_file()? {
            let mut entries = BTreeMap::new();
            for (split, list) in &split_file {
                let missing = root.missing_entries(split, list);
                entries.insert(
                    split.clone(),
                    SplitFileReport {
                        entries: list.len(),
                        missing: missing.len(),
                        folder_present: root.path().join("json_2.1.0").join(split).is_dir(),
                        missing_examples: missing
                            .iter()
                            .map(|e| format!("{} (repeat_idx {})", e.task, e.repeat_idx))
                            .collect(),
                    },
                );
            }
            report.split_file = Some(entries);
        }
        Ok(report)
    }
}

impl RootReport {
    /// The per-split counts.
    pub fn counts_table(&self) -> Table {
        let mut table = Table::new(&[
            "split",
            "trajectories",
            "annotations",
            "instructions",
            "low actions",
            "floor plans",
            "merged ann.",
            "NoOp added",
            "bad files",
            "excluded ann.",
        ]);
        for (name, s) in &self.splits {
            let counts = [
                s.trajectories,
                s.annotations,
                s.instructions,
                s.low_actions,
                s.floor_plans,
                s.merged_annotations,
                s.noop_appended,
                s.files_with_problems,
                s.annotations_excluded,
            ];
            table.row(std::iter::once(name.clone()).chain(counts.iter().map(usize::to_string)));
        }
        table
    }

    /// Subgoals per type (as written in the files, NoOp last) and split.
    pub fn subgoal_table(&self) -> Table {
        let kinds = SubgoalKind::PREDICTED.iter().chain([&SubgoalKind::NoOp]);
        let names: Vec<String> = kinds.map(|k| k.alfred_name().to_string()).collect();
        self.by_split("subgoal", &names, |s, k| s.subgoals.get(k).copied())
    }

    /// Trajectories per task type and split.
    pub fn task_type_table(&self) -> Table {
        let mut types: Vec<String> = self
            .splits
            .values()
            .flat_map(|s| s.task_types.keys().cloned())
            .collect();
        types.sort();
        types.dedup();
        self.by_split("task type", &types, |s, k| s.task_types.get(k).copied())
    }

    /// One count per key (rows) and split (columns).
    fn by_split(
        &self,
        first: &str,
        keys: &[String],
        count: impl Fn(&SplitStats, &str) -> Option<usize>,
    ) -> Table {
        let header: Vec<&str> = std::iter::once(first)
            .chain(self.splits.keys().map(String::as_str))
            .collect();
        let mut table = Table::new(&header);
        for k in keys {
            let counts = self
                .splits
                .values()
                .map(|s| count(s, k).unwrap_or(0).to_string());
            table.row(std::iter::once(k.clone()).chain(counts));
        }
        table
    }

    /// The split file's entries per split, when the root has one.
    pub fn split_file_table(&self) -> Option<Table> {
        let entries = self.split_file.as_ref()?;
        let mut table = Table::new(&["split", "entries", "file absent", "folder"]);
        for (name, e) in entries {
            let folder = if e.folder_present { "yes" } else { "absent" };
            table.row([
                name.clone(),
                e.entries.to_string(),
                e.missing.to_string(),
                folder.to_string(),
            ]);
        }
        Some(table)
    }

    /// What `data-stats` prints: the counts, subgoals and task types, the first `show`
    /// problems of each split, and the split file's entries with the first `show` absent ones.
    pub fn summary(&self, show: usize) -> String {
        let mut out = format!(
            "ALFRED root: {}\n\n{}\nsubgoals (as written in the files)\n{}\ntask types (trajectories)\n{}\n",
            self.root,
            self.counts_table(),
            self.subgoal_table(),
            self.task_type_table()
        );
        for (split, problems) in self.problems.iter().filter(|(_, p)| !p.is_empty()) {
            out += &format!("\n{split}: {} problem(s)\n", problems.len());
            problems
                .iter()
                .take(show)
                .for_each(|p| out += &format!("  {p}\n"));
            if problems.len() > show {
                out += &format!("  ... {} more (see --json)\n", problems.len() - show);
            }
        }
        let (Some(table), Some(entries)) = (self.split_file_table(), &self.split_file) else {
            return out + "\nno splits/oct21.json under this root\n";
        };
        out += &format!("\nsplit file splits/oct21.json\n{table}");
        for (name, e) in entries
            .iter()
            .filter(|(_, e)| e.missing > 0 && e.folder_present)
        {
            out += &format!("  {name}: entries whose file is absent:\n");
            e.missing_examples
                .iter()
                .take(show)
                .for_each(|m| out += &format!("    {m}\n"));
        }
        out
    }
}
