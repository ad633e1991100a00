//! `cargo xtask data-stats`: what an ALFRED root holds, and what is wrong or absent in it.

use std::path::PathBuf;

use crate::common::{resolve_data, show, watched};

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
    let report = watched(|bars| data.report(&args.split, args.strict, bars))?;
    show(report.summary(args.show), args.json.as_deref(), &report)
}
