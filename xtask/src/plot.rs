//! `cargo xtask plot`: training curves of a run's components as SVG charts
//! (`hacr_nn::curves` draws them from the epochs each component records).

use std::path::{Path, PathBuf};

use hacr_nn::curves::{write_curves, write_run_curves};

/// Arguments of `plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A run folder (each component folder under it that records epochs, in train_state.json
    /// or epochs.json, is drawn) or one component folder.
    #[arg(long)]
    run: PathBuf,
}

/// Runs `plot`: writes `curves.svg` in every component folder of `--run` (or in `--run`
/// itself) that records epochs.
pub fn run(args: Args) -> anyhow::Result<()> {
    for path in write_run_curves(&args.run)? {
        println!("{}", path.display());
    }
    Ok(())
}

/// Draws a training command's curves into the component folder `dir` and says where; a
/// chart that cannot be drawn is reported, not an error, since the checkpoint is written.
pub fn report(dir: &Path) {
    match write_curves(dir) {
        Ok(Some(path)) => eprintln!("training curves: {}", path.display()),
        Ok(None) => {}
        Err(e) => eprintln!("warning: no training curves for {}: {e:#}", dir.display()),
    }
}
