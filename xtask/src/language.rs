//! `train-pcc`, `eval-pcc`, `train-oem`, `eval-oem`: the language levels on real or embedded
//! data (hacr-experiments' `train_language` and `score_language` do the work).

use std::path::PathBuf;

use hacr_alfred::{off_scenes, on_scenes};
use hacr_experiments::{language_data, score_language, train_language};
use hacr_experiments::{LanguageKind, LanguageLevel, LanguageOverrides};
use hacr_language::LstmKernel;

use crate::common::{no_root, resolve_data, watched, Output};

/// Network size presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's sizes: embedding 100, BiLSTM 512 per direction.
    Paper,
    /// Embedding 100, BiLSTM 128 per direction, 4 epochs: the default with real data.
    Standard,
    /// Embedding 32, BiLSTM 32: the default on the embedded synthetic set.
    Fast,
}

/// Recurrence kernels, for the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kernel {
    /// The fused BiLSTM custom op with its own backward pass.
    Fused,
    /// Plain candle ops (the reference; slower).
    Composed,
}

impl Kernel {
    /// The language kernel of this name.
    pub fn lstm(self) -> LstmKernel {
        [LstmKernel::Fused, LstmKernel::Composed][self as usize]
    }
}

/// Arguments of `train-pcc` and `train-oem`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root whose train split is learned (default: $ALFRED_ROOT, else the embedded set).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Run folder; the component is written to RUN/pcc or RUN/oem.
    #[arg(long)]
    out: PathBuf,
    /// Network size preset (default: standard with data, fast on the embedded set).
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Passes over the training set (default: the preset's).
    #[arg(long)]
    epochs: Option<usize>,
    /// Seed of initialisation and batch order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Texts per optimizer step (default: the preset's; `--batch-size` too).
    #[arg(long, alias = "batch-size")]
    batch: Option<usize>,
    /// Starting learning rate of Adam (default: the preset's).
    #[arg(long)]
    lr: Option<f64>,
    /// LSTM hidden size per direction (overrides the preset).
    #[arg(long)]
    hidden: Option<usize>,
    /// Word dropout: a training token's chance to read <unk> (standard OEM 0.25, else 0).
    #[arg(long)]
    word_dropout: Option<f64>,
    /// Recurrence kernel.
    #[arg(long, value_enum, default_value = "fused")]
    kernel: Kernel,
    /// Floor plans (scene numbers, e.g. 5,12,203) left out of training, to measure unseen rooms.
    #[arg(long, value_delimiter = ',')]
    exclude_scenes: Vec<i64>,
    /// Continue a run whose folder already holds finished epochs.
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    output: Output,
}

/// Arguments of `eval-pcc` and `eval-oem`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// ALFRED root holding the split (default: $ALFRED_ROOT; neither: the embedded synthetic set).
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split folder under json_2.1.0/ to score, e.g. valid_seen.
    #[arg(long)]
    split: String,
    /// Run folder holding the trained component.
    #[arg(long)]
    run: PathBuf,
    /// Score only these floor plans (scene numbers), e.g. the ones left out with --exclude-scenes.
    #[arg(long, value_delimiter = ',')]
    scenes: Vec<i64>,
    /// How many confusion pairs to print.
    #[arg(long, default_value_t = 15)]
    show: usize,
    /// Also score each floor plan on its own (a table, and `by_scene` in the JSON).
    #[arg(long)]
    by_scene: bool,
    #[command(flatten)]
    output: Output,
}

/// Runs `train-pcc` or `train-oem`.
pub fn train(kind: LanguageKind, args: TrainArgs) -> anyhow::Result<()> {
    let threads = args.output.threads()?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let embedded = no_root(args.alfred.as_deref());
    let preset = args.preset.unwrap_or(match embedded {
        true => Preset::Fast,
        false => Preset::Standard,
    });
    let preset = format!("{preset:?}").to_lowercase();
    let overrides = LanguageOverrides {
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        hidden: args.hidden,
        word_dropout: args.word_dropout,
        kernel: args.kernel.lstm(),
        seed: args.seed,
    };
    let level = LanguageLevel::preset(kind, &preset, &overrides)?;
    let loaded = watched(|bars| data.load_split("train", false, bars))?.trajectories;
    let trajectories = off_scenes(loaded, &args.exclude_scenes);
    let (n, excluded) = (trajectories.len(), &args.exclude_scenes);
    eprintln!("{}", level.describe(n, &data.source, &preset, threads));
    let training_data = language_data(&data.source, n, excluded, &preset);
    let t = watched(|bars| {
        let resume = (args.resume, training_data);
        train_language(&level, &trajectories, &args.out, resume, bars)
    })?;
    print!("{}", t.summary(level.name(), &args.out));
    crate::plot::report(&args.out.join(level.name()));
    args.output.write(&level.report_json(&t))
}

/// Runs `eval-pcc` or `eval-oem`.
pub fn eval(kind: LanguageKind, args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let loaded = watched(|bars| data.load_split(&args.split, false, bars))?.trajectories;
    let trajectories = on_scenes(loaded, &args.scenes);
    let data_split = (args.split.as_str(), trajectories.as_slice());
    let scores = score_language(kind, &args.run, data_split, args.by_scene, args.show)?;
    let name = format!("{kind:?}").to_uppercase();
    let title = format!("{name} on {} ({})", args.split, data.source);
    args.output.show(scores.summary(&title), &scores.json)
}
