//! Helpers shared by the commands: finding the data, progress bars, thread counts, JSON output.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Context;
use hacr_alfred::{AlfredRoot, LoadOptions, SplitData, SyntheticConfig};
use hacr_episodes::{Progress, Skipped, Source};
use indicatif::{ProgressBar, ProgressStyle};

/// Where the data came from.
pub struct Data {
    /// The root to read.
    pub root: AlfredRoot,
    /// Description for reports (`path` or `embedded synthetic set`).
    pub source: String,
    /// Keeps the temporary folder of the embedded set alive.
    _tmp: Option<tempfile::TempDir>,
}

/// `--alfred`, else `ALFRED_ROOT`, else (when allowed) the embedded synthetic set.
pub fn resolve_data(alfred: Option<&Path>, allow_embedded: bool) -> anyhow::Result<Data> {
    let given = alfred
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("ALFRED_ROOT").map(PathBuf::from));
    match given {
        Some(path) => {
            let root = AlfredRoot::open(&path)?;
            Ok(Data {
                root,
                source: path.display().to_string(),
                _tmp: None,
            })
        }
        None if allow_embedded => {
            eprintln!(
                "note: no --alfred and no ALFRED_ROOT: using the embedded synthetic data set \
                 (template language written for hacr, not ALFRED annotations)"
            );
            let tmp = tempfile::tempdir().context("creating a folder for the embedded data set")?;
            let trajectories = hacr_alfred::generate_synthetic(&SyntheticConfig::default());
            hacr_alfred::write_synthetic_root(tmp.path(), &trajectories)
                .context("writing the embedded data set")?;
            let root = AlfredRoot::open(tmp.path())?;
            Ok(Data {
                root,
                source: "embedded synthetic set".into(),
                _tmp: Some(tmp),
            })
        }
        None => anyhow::bail!("give --alfred DIR (a folder with json_2.1.0/) or set ALFRED_ROOT"),
    }
}

/// Loads a split with a progress bar, printing how many problems were found.
pub fn load_split(data: &Data, split: &str, strict: bool) -> anyhow::Result<SplitData> {
    let files = data.root.trajectory_files(split)?;
    let bar = bar(files.len() as u64, &format!("reading {split}"));
    let loaded = data
        .root
        .load_files(split, &files, LoadOptions { strict }, &|| bar.inc(1))?;
    bar.finish_and_clear();
    if !loaded.problems.is_empty() {
        eprintln!(
            "{split}: {} problem(s): {} file(s) skipped, {} annotation(s) excluded (data-stats lists them)",
            loaded.problems.len(),
            loaded.skipped_files(),
            loaded.problems.len() - loaded.skipped_files()
        );
    }
    Ok(loaded)
}

/// Every split under the root, with the floor plans rebuilt from all of them.
pub fn load_replicas(data: &Data) -> anyhow::Result<hacr_sim::Replicas> {
    let mut splits = Vec::new();
    for split in data.root.splits()? {
        let loaded = load_split(data, &split, false)?;
        splits.push((split, loaded.trajectories));
    }
    Ok(hacr_sim::Replicas::new(splits))
}

/// Where expert episodes come from: the replayed experts of `split` under `--alfred` (or
/// `ALFRED_ROOT`), else the expert planner in the procedural series `seed`, which is said.
pub fn episodes(alfred: Option<&Path>, split: &str, seed: u64) -> anyhow::Result<Source> {
    if alfred.is_none() && std::env::var_os("ALFRED_ROOT").is_none() {
        eprintln!(
            "note: no --alfred and no ALFRED_ROOT: using procedural episodes (series seed \
             {seed}) and the expert planner instead of ALFRED's replayed experts"
        );
        return Ok(Source::procedural(seed));
    }
    let data = resolve_data(alfred, false)?;
    Ok(Source::replicas(Arc::new(load_replicas(&data)?), split)?)
}

/// Prints how many episodes could not be walked, and the first few with their reasons.
pub fn print_skipped(skipped: &[Skipped]) {
    if skipped.is_empty() {
        return;
    }
    eprintln!(
        "{} episode(s) could not be walked and are left out:",
        skipped.len()
    );
    for s in skipped.iter().take(10) {
        eprintln!("  {}: {}", s.key, s.reason);
    }
    if skipped.len() > 10 {
        eprintln!(
            "  ... {} more (the JSON lists them all)",
            skipped.len() - 10
        );
    }
}

/// Progress bars for a library job: one bar per phase.
#[derive(Default)]
pub struct Bars {
    current: Mutex<Option<Bar>>,
}

impl Bars {
    fn with(&self, f: impl FnOnce(&mut Option<Bar>)) {
        f(&mut self.current.lock().unwrap_or_else(|e| e.into_inner()));
    }

    /// Removes the last bar.
    pub fn finish(&self) {
        self.with(|c| {
            if let Some(b) = c.take() {
                b.finish_and_clear();
            }
        });
    }
}

impl Progress for Bars {
    fn phase(&self, name: &str, length: u64) {
        self.with(|c| {
            if let Some(b) = c.take() {
                b.finish_and_clear();
            }
            *c = Some(bar(length, name));
        });
    }

    fn advance(&self, n: u64) {
        self.with(|c| c.iter().for_each(|b| b.inc(n)));
    }

    fn message(&self, message: &str) {
        self.with(|c| c.iter().for_each(|b| b.set_message(message.to_string())));
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        self.finish();
    }
}

/// A progress bar on a terminal; without one (a log file, CI) a line on stderr each time a
/// tenth of the work is done (after its first 3 seconds), so long runs still show how far they
/// are.
#[derive(Clone)]
pub struct Bar {
    bar: ProgressBar,
    lines: Option<Arc<Lines>>,
}

/// What a [`Bar`] without a terminal needs to print its lines.
struct Lines {
    position: AtomicU64,
    length: AtomicU64,
    message: Mutex<String>,
    started: Instant,
}

impl Bar {
    /// Advances by `n`, printing a line when it passes a tenth of the length (without a
    /// terminal).
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        if let Some(lines) = &self.lines {
            let before = lines.position.fetch_add(n, Ordering::Relaxed);
            lines.print_if_passed(before, before + n);
        }
    }

    /// Moves to `position` (forward, as a trainer's step count does).
    pub fn set_position(&self, position: u64) {
        self.bar.set_position(position);
        if let Some(lines) = &self.lines {
            let before = lines.position.swap(position, Ordering::Relaxed);
            lines.print_if_passed(before, position);
        }
    }

    /// Shows `message` beside the bar (and in the lines).
    pub fn set_message(&self, message: String) {
        if let Some(lines) = &self.lines {
            *lines.message.lock().unwrap_or_else(|e| e.into_inner()) = message.clone();
        }
        self.bar.set_message(message);
    }

    /// Starts over at 0 of `length`.
    pub fn restart(&self, length: u64) {
        self.bar.reset();
        self.bar.set_length(length);
        if let Some(lines) = &self.lines {
            lines.position.store(0, Ordering::Relaxed);
            lines.length.store(length, Ordering::Relaxed);
        }
    }

    /// Removes the bar (the lines already printed stay).
    pub fn finish_and_clear(&self) {
        self.bar.finish_and_clear();
    }
}

impl Lines {
    fn print_if_passed(&self, before: u64, after: u64) {
        let length = self.length.load(Ordering::Relaxed);
        // Work done in a few seconds needs no account of its progress.
        if self.started.elapsed().as_secs_f64() < 3.0 {
            return;
        }
        if let Some(percent) = tenth_passed(before, after, length) {
            let message = self.message.lock().unwrap_or_else(|e| e.into_inner());
            eprintln!(
                "{message}: {}/{length} ({percent}%), {:.0} s",
                after.min(length),
                self.started.elapsed().as_secs_f64()
            );
        }
    }
}

/// The percentage (a multiple of 10) reached when a count of `length` moves from `before` to
/// `after`, if that passes a tenth; `None` for an empty length.
fn tenth_passed(before: u64, after: u64, length: u64) -> Option<u64> {
    if length == 0 {
        return None;
    }
    let tenth = |p: u64| (p.min(length) * 10) / length;
    (tenth(after) > tenth(before)).then(|| tenth(after) * 10)
}

/// A [`Bar`] over `len` items, labelled `message`.
pub fn bar(len: u64, message: &str) -> Bar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg:24} [{bar:32}] {pos}/{len} {elapsed_precise} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(message.to_string());
    let lines = (!std::io::IsTerminal::is_terminal(&std::io::stderr())).then(|| {
        Arc::new(Lines {
            position: AtomicU64::new(0),
            length: AtomicU64::new(len),
            message: Mutex::new(message.to_string()),
            started: Instant::now(),
        })
    });
    Bar { bar, lines }
}

/// Sets the number of threads of rayon, gemm and candle.
pub fn set_threads(threads: Option<usize>) -> anyhow::Result<usize> {
    let n = threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    // candle reads RAYON_NUM_THREADS for its matmuls; set it before any tensor work.
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .context("configuring the thread pool")?;
    Ok(n)
}

/// Writes a JSON report atomically (a temporary file, then a rename).
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> anyhow::Result<()> {
    hacr_nn::checkpoint::write_json(path, value)
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Writes a PNG atomically (a temporary file, then a rename).
pub fn write_png(path: &Path, image: &image::RgbImage) -> anyhow::Result<()> {
    let tmp = path.with_extension("png.tmp");
    image
        .save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

/// Formats a fraction as a percentage with two decimals.
pub fn pct(x: f64) -> String {
    hacr_types::percent(x)
}

/// Prints a table with aligned columns.
pub fn print_table(header: &[&str], rows: &[Vec<String>]) {
    let mut table = hacr_types::Table::new(header);
    table.rows = rows.to_vec();
    print!("{table}");
}

/// The full agent's sizes and the evaluations' parallelism, shared by `quickstart`,
/// `ablations` and `curves`.
#[derive(Debug, clap::Args)]
pub struct AgentSizes {
    /// The quickstart's smallest sizes (a few episodes, one epoch each): the same path in about
    /// a minute (a test's setting).
    #[arg(long)]
    tiny: bool,
    /// Procedural episodes each agent is scored on, three annotations each (default: the
    /// quickstart's 40, or 3 with --tiny).
    #[arg(long)]
    eval_episodes: Option<usize>,
    /// Episodes run at once in each evaluation.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

impl AgentSizes {
    /// The quickstart's sizes these flags ask for, the worker threads set.
    pub fn base(&self) -> anyhow::Result<hacr_experiments::QuickstartConfig> {
        let threads = set_threads(self.threads)?;
        let mut base = if self.tiny {
            hacr_experiments::QuickstartConfig::tiny()
        } else {
            hacr_experiments::QuickstartConfig::standard()
        };
        base.workers = self.workers;
        base.threads = threads;
        if let Some(n) = self.eval_episodes {
            base.eval_episodes = n;
        }
        Ok(base)
    }
}

/// The reading named on the command line (`--reading`).
pub fn reading(name: &str) -> anyhow::Result<hacr_alfred::Reading> {
    hacr_alfred::Reading::parse(name).with_context(|| {
        let known: Vec<&str> = hacr_alfred::Reading::ALL.iter().map(|r| r.name()).collect();
        format!("unknown --reading {name:?}: give {}", known.join(", "))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_come_once_per_tenth() {
        let printed: Vec<u64> = (0..250u64)
            .filter_map(|p| tenth_passed(p, p + 1, 250))
            .collect();
        assert_eq!(printed, (1..=10).map(|t| t * 10).collect::<Vec<_>>());
        // A jump over several tenths prints once, at the tenth reached; going past the end
        // counts as the end.
        assert_eq!(tenth_passed(3, 77, 100), Some(70));
        assert_eq!(tenth_passed(95, 140, 100), Some(100));
        assert_eq!(tenth_passed(100, 140, 100), None);
        assert_eq!(tenth_passed(0, 5, 0), None);
    }
}
