//! `cargo xtask data-stats`: what an ALFRED root holds, and what is wrong or absent in it.

use std::collections::BTreeMap;
use std::path::PathBuf;

use hacr_alfred::SplitStats;
use serde::Serialize;

use crate::common::{load_split, print_table, resolve_data, write_json};

/// Arguments of `data-stats`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ALFRED root: a folder holding json_2.1.0/ and optionally splits/oct21.json (default: $ALFRED_ROOT).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Splits to read (default: every folder under json_2.1.0/).
    #[arg(long, value_delimiter = ',')]
    split: Vec<String>,
    /// Stop at the first problem instead of reporting problems and skipping what they affect.
    #[arg(long)]
    strict: bool,
    /// How many problems and absent entries to print per split (all are in the JSON).
    #[arg(long, default_value_t = 10)]
    show: usize,
    /// Also write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Serialize)]
struct SplitFileReport {
    entries: usize,
    missing: usize,
    folder_present: bool,
    missing_examples: Vec<String>,
}

#[derive(Serialize)]
struct Report {
    root: String,
    splits: BTreeMap<String, SplitStats>,
    split_file: Option<BTreeMap<String, SplitFileReport>>,
    problems: BTreeMap<String, Vec<hacr_alfred::Problem>>,
}

/// Runs `data-stats`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let splits = if args.split.is_empty() {
        data.root.splits()?
    } else {
        args.split.clone()
    };
    let mut report = Report {
        root: data.source.clone(),
        splits: BTreeMap::new(),
        split_file: None,
        problems: BTreeMap::new(),
    };
    for split in &splits {
        let loaded = load_split(&data, split, args.strict)?;
        report.splits.insert(split.clone(), SplitStats::of(&loaded));
        report.problems.insert(split.clone(), loaded.problems);
    }
    if let Some(split_file) = data.root.split_file()? {
        let mut entries = BTreeMap::new();
        for (split, list) in &split_file {
            let missing = data.root.missing_entries(split, list);
            entries.insert(
                split.clone(),
                SplitFileReport {
                    entries: list.len(),
                    missing: missing.len(),
                    folder_present: data.root.path().join("json_2.1.0").join(split).is_dir(),
                    missing_examples: missing
                        .iter()
                        .map(|e| format!("{} (repeat_idx {})", e.task, e.repeat_idx))
                        .collect(),
                },
            );
        }
        report.split_file = Some(entries);
    }
    print_report(&report, args.show);
    if let Some(path) = &args.json {
        write_json(path, &report)?;
    }
    Ok(())
}

fn print_report(report: &Report, show: usize) {
    println!("ALFRED root: {}\n", report.root);
    let rows: Vec<Vec<String>> = report
        .splits
        .iter()
        .map(|(name, s)| {
            vec![
                name.clone(),
                s.trajectories.to_string(),
                s.annotations.to_string(),
                s.instructions.to_string(),
                s.low_actions.to_string(),
                s.floor_plans.to_string(),
                s.merged_annotations.to_string(),
                s.noop_appended.to_string(),
                s.files_with_problems.to_string(),
                s.annotations_excluded.to_string(),
            ]
        })
        .collect();
    print_table(
        &[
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
        ],
        &rows,
    );
    let subgoal_names: Vec<&str> = hacr_types::SubgoalKind::PREDICTED
        .iter()
        .chain([&hacr_types::SubgoalKind::NoOp])
        .map(|k| k.alfred_name())
        .collect();
    println!("\nsubgoals (as written in the files)");
    let rows: Vec<Vec<String>> = subgoal_names
        .iter()
        .map(|&k| {
            let mut row = vec![k.to_string()];
            row.extend(
                report
                    .splits
                    .values()
                    .map(|s| s.subgoals.get(k).copied().unwrap_or(0).to_string()),
            );
            row
        })
        .collect();
    let header: Vec<&str> = std::iter::once("subgoal")
        .chain(report.splits.keys().map(String::as_str))
        .collect();
    print_table(&header, &rows);
    println!("\ntask types (trajectories)");
    let mut types: Vec<&String> = report
        .splits
        .values()
        .flat_map(|s| s.task_types.keys())
        .collect();
    types.sort();
    types.dedup();
    let rows: Vec<Vec<String>> = types
        .iter()
        .map(|&t| {
            let mut row = vec![t.clone()];
            row.extend(
                report
                    .splits
                    .values()
                    .map(|s| s.task_types.get(t).copied().unwrap_or(0).to_string()),
            );
            row
        })
        .collect();
    let header: Vec<&str> = std::iter::once("task type")
        .chain(report.splits.keys().map(String::as_str))
        .collect();
    print_table(&header, &rows);
    for (split, problems) in &report.problems {
        if problems.is_empty() {
            continue;
        }
        println!("\n{split}: {} problem(s)", problems.len());
        for p in problems.iter().take(show) {
            println!("  {p}");
        }
        if problems.len() > show {
            println!("  ... {} more (see --json)", problems.len() - show);
        }
    }
    match &report.split_file {
        None => println!("\nno splits/oct21.json under this root"),
        Some(entries) => {
            println!("\nsplit file splits/oct21.json");
            let rows: Vec<Vec<String>> = entries
                .iter()
                .map(|(name, e)| {
                    vec![
                        name.clone(),
                        e.entries.to_string(),
                        e.missing.to_string(),
                        if e.folder_present {
                            "yes".into()
                        } else {
                            "absent".into()
                        },
                    ]
                })
                .collect();
            print_table(&["split", "entries", "file absent", "folder"], &rows);
            for (name, e) in entries {
                if e.missing > 0 && e.folder_present {
                    println!("  {name}: entries whose file is absent:");
                    for m in e.missing_examples.iter().take(show) {
                        println!("    {m}");
                    }
                }
            }
        }
    }
}
