//! `cargo xtask data-stats`: what an ALFRED root holds, and what is wrong or absent in it.

use std::path::PathBuf;

use hacr_alfred::RootReport;

use crate::common::{json_to, load_split, resolve_data};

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

/// Runs `data-stats`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let splits = match args.split.is_empty() {
        true => data.root.splits()?,
        false => args.split.clone(),
    };
    let mut loaded = Vec::new();
    for split in splits {
        loaded.push((split.clone(), load_split(&data, &split, args.strict)?));
    }
    let report = RootReport::of(&data.root, &data.source, loaded)?;
    println!("ALFRED root: {}\n\n{}", report.root, report.counts_table());
    let (subgoals, task_types) = (report.subgoal_table(), report.task_type_table());
    println!("subgoals (as written in the files)\n{subgoals}");
    println!("task types (trajectories)\n{task_types}");
    print_problems(&report, args.show);
    print_split_file(&report, args.show);
    json_to(args.json.as_deref(), &report)
}

/// The first `show` problems of each split.
fn print_problems(report: &RootReport, show: usize) {
    for (split, problems) in report.problems.iter().filter(|(_, p)| !p.is_empty()) {
        println!("\n{split}: {} problem(s)", problems.len());
        for p in problems.iter().take(show) {
            println!("  {p}");
        }
        if problems.len() > show {
            println!("  ... {} more (see --json)", problems.len() - show);
        }
    }
}

/// The split file's entries per split, and the first `show` whose file is absent.
fn print_split_file(report: &RootReport, show: usize) {
    let (Some(table), Some(entries)) = (report.split_file_table(), &report.split_file) else {
        println!("\nno splits/oct21.json under this root");
        return;
    };
    print!("\nsplit file splits/oct21.json\n{table}");
    for (name, e) in entries
        .iter()
        .filter(|(_, e)| e.missing > 0 && e.folder_present)
    {
        println!("  {name}: entries whose file is absent:");
        for m in e.missing_examples.iter().take(show) {
            println!("    {m}");
        }
    }
}
