//! Helpers shared by the commands: the flags several commands take, finding the data, progress
//! bars, thread counts, JSON output.

use std::fmt::Display;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Context;
use hacr_episodes::policy_jobs::EncoderRecord;
use hacr_episodes::{tenth_passed, AlfredData, Progress, Source};
use hacr_experiments::QuickstartConfig;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

/// Where expert episodes come from. The defaults are an evaluation's; a training command sets
/// its own with `#[command(mut_arg("split", train_split), mut_arg("procedural_seed", ...))]`.
#[derive(Debug, clap::Args)]
pub struct Episodes {
    /// ALFRED root (json_2.1.0/ under it); falls back to ALFRED_ROOT, else procedural episodes
    /// of series --procedural-seed walked by the expert planner (said on stderr).
    #[arg(long)]
    pub alfred: Option<PathBuf>,
    /// Split whose replayed experts are read.
    #[arg(long, default_value = "valid_seen")]
    pub split: String,
    /// Series of procedural episodes used without ALFRED.
    #[arg(long, default_value_t = 1001)]
    pub procedural_seed: u64,
    /// Replicas whose free cells are only where some expert stood, not also ALFRED's
    /// reachable positions (`<alfred>/layouts/`, read by default where the folder exists).
    #[arg(long)]
    pub no_layouts: bool,
}

impl Episodes {
    /// The episodes these flags name.
    pub fn source(&self) -> anyhow::Result<Source> {
        if self.no_layouts && !no_root(self.alfred.as_deref()) {
            let mut data = resolve_data(self.alfred.as_deref(), false)?;
            data.layouts = None;
            return Ok(watched(|bars| data.source(&self.split, bars))?);
        }
        episodes(self.alfred.as_deref(), &self.split, self.procedural_seed)
    }
}

/// `--split` of a training command: the train split by default.
pub fn train_split(split: clap::Arg) -> clap::Arg {
    split
        .default_value("train")
        .help("Split whose replayed experts are learned from")
}

/// `--procedural-seed` with the default `series`.
pub fn series(series: &'static str) -> impl FnOnce(clap::Arg) -> clap::Arg {
    move |arg| arg.default_value(series)
}

/// `--threads` and `--json`, which most commands take.
#[derive(Debug, clap::Args)]
pub struct Output {
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also write the report as JSON to this file (every figure the tables show, and what
    /// was left out).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

impl Output {
    /// Sets the worker threads; returns how many.
    pub fn threads(&self) -> anyhow::Result<usize> {
        set_threads(self.threads)
    }

    /// Writes `value` to `--json` when given.
    pub fn write(&self, value: &impl Serialize) -> anyhow::Result<()> {
        let json = self.json.as_deref();
        json.map_or(Ok(()), |path| write_json(path, value))
    }

    /// Prints `summary` and writes `value` to `--json` when given.
    pub fn show(&self, summary: impl Display, value: &impl Serialize) -> anyhow::Result<()> {
        show(summary, self.json.as_deref(), value)
    }
}

/// The navigation modules `eval` and `eval-nav` can turn off.
#[derive(Debug, clap::Args)]
pub struct NavRules {
    /// Turn the loop escape module off.
    #[arg(long)]
    pub no_lem: bool,
    /// Turn obstruction evasion off.
    #[arg(long)]
    pub no_evasion: bool,
    /// Obstruction evasion's threshold on the ego features' L2 change between steps.
    #[arg(long, default_value_t = 1.0)]
    pub evasion_threshold: f64,
}

impl NavRules {
    /// Obstruction evasion's threshold, `None` when it is off.
    pub fn evasion(&self) -> Option<f64> {
        (!self.no_evasion).then_some(self.evasion_threshold)
    }
}

/// The encoder a learned level's features come from.
#[derive(Debug, clap::Args)]
pub struct EncoderChoice {
    /// Run folder of a pre-trained compact encoder (RUN/encoder, `cargo xtask train-encoder`);
    /// without it (and without --resnet18) an untrained compact encoder seeded by
    /// --encoder-seed gives random features, and the manifests say so.
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// ResNet-18 weights (torchvision names, safetensors) for 512x7x7 features instead.
    #[arg(long)]
    pub resnet18: Option<PathBuf>,
    /// Seed of the untrained encoder used without --encoder.
    #[arg(long, default_value_t = 1)]
    pub encoder_seed: u64,
}

impl EncoderChoice {
    /// The encoder these flags name; an untrained one is said on stderr.
    pub fn record(&self) -> anyhow::Result<EncoderRecord> {
        let (run, resnet18) = (self.encoder.as_deref(), self.resnet18.as_deref());
        let record = EncoderRecord::choose(run, resnet18, self.encoder_seed)?;
        if let EncoderRecord::Untrained { seed } = record {
            eprintln!(
                "note: no --encoder: an untrained compact encoder of seed {seed} (random features)"
            );
        }
        Ok(record)
    }
}

/// `--preset`: the paper's rules and network, or the public MCR-Agent code's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's.
    Paper,
    /// The public MCR-Agent code's (`mcr_parity` too).
    #[value(alias = "mcr_parity")]
    McrParity,
}

impl Preset {
    /// The libraries' name of the preset.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::McrParity => "mcr_parity",
        }
    }
}

/// `--alfred`, else `ALFRED_ROOT`.
fn alfred_root(alfred: Option<&Path>) -> Option<PathBuf> {
    let env = || std::env::var_os("ALFRED_ROOT").map(PathBuf::from);
    alfred.map(Path::to_path_buf).or_else(env)
}

/// Whether neither `--alfred` nor `ALFRED_ROOT` names a root.
pub fn no_root(alfred: Option<&Path>) -> bool {
    alfred_root(alfred).is_none()
}

/// `--alfred`, else `ALFRED_ROOT`, else (when allowed) the embedded synthetic set.
pub fn resolve_data(alfred: Option<&Path>, allow_embedded: bool) -> anyhow::Result<AlfredData> {
    if let Some(path) = alfred_root(alfred) {
        return Ok(AlfredData::open(&path)?);
    }
    anyhow::ensure!(
        allow_embedded,
        "give --alfred DIR (a folder with json_2.1.0/) or set ALFRED_ROOT"
    );
    eprintln!(
        "note: no --alfred and no ALFRED_ROOT: using the embedded synthetic data set (template \
         language written for hacr, not ALFRED annotations)"
    );
    Ok(AlfredData::embedded()?)
}

/// Where expert episodes come from: the replayed experts of `split` under `--alfred` (or
/// `ALFRED_ROOT`), else the expert planner in the procedural series `seed`, which is said.
pub fn episodes(alfred: Option<&Path>, split: &str, seed: u64) -> anyhow::Result<Source> {
    if no_root(alfred) {
        eprintln!(
            "note: no --alfred and no ALFRED_ROOT: using procedural episodes (series seed \
             {seed}) and the expert planner instead of ALFRED's replayed experts"
        );
        return Ok(Source::procedural(seed));
    }
    let data = resolve_data(alfred, false)?;
    Ok(watched(|bars| data.source(split, bars))?)
}

/// Runs a library job with progress bars, removed when it ends.
pub fn watched<T>(job: impl FnOnce(&Bars) -> T) -> T {
    job(&Bars::default())
}

/// Progress bars for a library job, one per phase: a bar on a terminal; without one (a log
/// file, CI) a line on stderr each time a tenth of the phase is done (after its first 3
/// seconds), so long runs still show how far they are.
#[derive(Default)]
pub struct Bars {
    current: Mutex<Option<ProgressBar>>,
}

impl Bars {
    fn current(&self) -> std::sync::MutexGuard<'_, Option<ProgressBar>> {
        self.current.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Progress for Bars {
    fn phase(&self, name: &str, length: u64) {
        let template = "{msg:24} [{bar:32}] {pos}/{len} {elapsed_precise} eta {eta}";
        let style = ProgressStyle::with_template(template).expect("valid template");
        let bar = ProgressBar::new(length).with_style(style.progress_chars("=> "));
        let old = self.current().replace(bar.with_message(name.to_string()));
        old.iter().for_each(ProgressBar::finish_and_clear);
    }

    fn advance(&self, n: u64) {
        let current = self.current();
        let Some(bar) = current.as_ref() else { return };
        let (before, length) = (bar.position(), bar.length().unwrap_or(0));
        bar.inc(n);
        // Work done in a few seconds needs no account of its progress.
        let seconds = bar.elapsed().as_secs_f64();
        let due = seconds >= 3.0 && !std::io::stderr().is_terminal();
        if let Some(percent) = tenth_passed(before, before + n, length).filter(|_| due) {
            let (name, done) = (bar.message(), (before + n).min(length));
            eprintln!("{name}: {done}/{length} ({percent}%), {seconds:.0} s");
        }
    }

    fn message(&self, message: &str) {
        self.current()
            .iter()
            .for_each(|b| b.set_message(message.to_string()));
    }

    fn note(&self, line: &str) {
        match self.current().as_ref() {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        self.current()
            .take()
            .iter()
            .for_each(ProgressBar::finish_and_clear);
    }
}

/// Sets the number of threads of rayon, gemm and candle.
pub fn set_threads(threads: Option<usize>) -> anyhow::Result<usize> {
    let cores = || std::thread::available_parallelism().map_or(1, |n| n.get());
    let n = threads.unwrap_or_else(cores);
    // candle reads RAYON_NUM_THREADS for its matmuls; set it before any tensor work.
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .context("configuring the thread pool")?;
    Ok(n)
}

/// Writes a JSON report atomically (a temporary file, then a rename).
pub fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    hacr_nn::checkpoint::write_json(path, value)
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Prints `text` (a report's summary) and writes `value` as JSON to `json` when given.
pub fn show(text: impl Display, json: Option<&Path>, value: &impl Serialize) -> anyhow::Result<()> {
    print!("{text}");
    json.map_or(Ok(()), |path| write_json(path, value))
}

/// Writes a picture as a PNG atomically (a temporary file, then a rename).
pub fn write_png(path: &Path, picture: &hacr_types::Picture) -> anyhow::Result<()> {
    let (width, height) = (picture.width as u32, picture.height as u32);
    let image = image::RgbImage::from_fn(width, height, |x, y| {
        image::Rgb(picture.pixels[(y * width + x) as usize])
    });
    let tmp = path.with_extension("png.tmp");
    image
        .save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))
}

/// The agent's sizes and the evaluations' parallelism of `quickstart`, `ablations`, `curves`.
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
    pub fn base(&self) -> anyhow::Result<QuickstartConfig> {
        let threads = set_threads(self.threads)?;
        let (tiny, eval_episodes) = (self.tiny, self.eval_episodes);
        let config = QuickstartConfig::sized(tiny, eval_episodes, self.workers, threads);
        Ok(config)
    }
}
