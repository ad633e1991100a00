//! `train-pcc`, `eval-pcc`, `train-oem`, `eval-oem`: the language levels on real or embedded
//! data (hacr-experiments' `train_language` and `score_language` do the work).

use std::collections::BTreeMap;
use std::path::PathBuf;

use hacr_alfred::{off_scenes, on_scenes};
use hacr_experiments::{score_language, train_language, LanguageKind, LanguageLevel};
use hacr_language::{LstmKernel, ModelSizes, TrainConfig};
use hacr_master_policy::OemConfig;
use hacr_pcc::PccConfig;
use serde_json::json;

use crate::common::{load_split, no_root, resolve_data, watched, Output};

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
        match self {
            Kernel::Fused => LstmKernel::Fused,
            Kernel::Composed => LstmKernel::Composed,
        }
    }

    /// `kernels`, or both (fused first) when none is named.
    pub fn or_both(kernels: &[Kernel]) -> Vec<Kernel> {
        match kernels.is_empty() {
            true => vec![Kernel::Fused, Kernel::Composed],
            false => kernels.to_vec(),
        }
    }
}

/// Arguments of `train-pcc` and `train-oem`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// ALFRED root (default: $ALFRED_ROOT; neither: the embedded synthetic set). Trains on its
    /// `train` split.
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
    /// Probability of replacing each training token by <unk> (word dropout; default: the
    /// preset's: 0.25 for the standard OEM, else 0).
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

/// The level of `kind` at `preset`'s sizes and training settings, with the command line's
/// overrides.
fn level(kind: LanguageKind, preset: Preset, args: &TrainArgs) -> anyhow::Result<LanguageLevel> {
    let (pcc, oem) = match preset {
        Preset::Paper => (PccConfig::paper(), OemConfig::paper()),
        Preset::Standard => (PccConfig::standard(), OemConfig::standard()),
        Preset::Fast => (PccConfig::fast(), OemConfig::fast()),
    };
    let configure = |sizes: &mut ModelSizes, train: &mut TrainConfig| -> anyhow::Result<()> {
        train.epochs = args.epochs.unwrap_or(train.epochs);
        train.batch_size = args.batch.unwrap_or(train.batch_size);
        train.adam.lr = args.lr.unwrap_or(train.adam.lr);
        sizes.hidden = args.hidden.unwrap_or(sizes.hidden);
        if let Some(p) = args.word_dropout {
            anyhow::ensure!(
                (0.0..1.0).contains(&p),
                "--word-dropout must be in [0, 1), got {p}"
            );
            train.word_dropout = p;
        }
        (sizes.kernel, train.seed) = (args.kernel.lstm(), args.seed);
        Ok(())
    };
    Ok(match kind {
        LanguageKind::Pcc => {
            let PccConfig {
                mut sizes,
                mut train,
            } = pcc;
            configure(&mut sizes, &mut train)?;
            LanguageLevel::Pcc(PccConfig { sizes, train })
        }
        LanguageKind::Oem => {
            let OemConfig {
                mut sizes,
                mut train,
            } = oem;
            configure(&mut sizes, &mut train)?;
            LanguageLevel::Oem(OemConfig { sizes, train })
        }
    })
}

/// Runs `train-pcc` or `train-oem`.
pub fn train(kind: LanguageKind, args: TrainArgs) -> anyhow::Result<()> {
    let threads = args.output.threads()?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let embedded = no_root(args.alfred.as_deref());
    let preset = args.preset.unwrap_or(if embedded {
        Preset::Fast
    } else {
        Preset::Standard
    });
    let level = level(kind, preset, &args)?;
    let (name, sizes, train) = match &level {
        LanguageLevel::Pcc(c) => ("pcc", &c.sizes, &c.train),
        LanguageLevel::Oem(c) => ("oem", &c.sizes, &c.train),
    };
    let trajectories = off_scenes(
        load_split(&data, "train", false)?.trajectories,
        &args.exclude_scenes,
    );
    let preset_name = format!("{preset:?}").to_lowercase();
    let training_data = BTreeMap::from([
        ("root".to_string(), json!(data.source)),
        ("split".to_string(), json!("train")),
        ("trajectories".to_string(), json!(trajectories.len())),
        ("excluded_scenes".to_string(), json!(args.exclude_scenes)),
        ("preset".to_string(), json!(preset_name)),
    ]);
    eprintln!(
        "training {name} on {} trajectories of {} ({preset:?} preset: embedding {}, hidden {}, head {:?}; {} epochs, batch {}, lr {}, seed {}; {threads} threads)",
        trajectories.len(), data.source, sizes.embedding, sizes.hidden, sizes.head_hidden, train.epochs, train.batch_size, train.adam.lr, train.seed
    );
    let json = json!({"component": name, "sizes": sizes, "train": train});
    let t = watched(|bars| {
        train_language(
            &level,
            &trajectories,
            &args.out,
            (args.resume, training_data),
            bars,
        )
    })?;
    print!("{}", t.table);
    let resumed = match t.resumed_epochs {
        0 => String::new(),
        n => format!(" ({n} epoch(s) resumed from disk)"),
    };
    println!(
        "\n{name}: {} training texts, vocabulary {}, wall time {:.1} s, throughput {:.0} texts/s{resumed}",
        t.examples, t.vocab_size, t.wall_seconds, t.texts_per_second
    );
    println!("checkpoint: {}", args.out.join(name).display());
    crate::plot::report(&args.out.join(name));
    let mut json = json;
    json["outcome"] = t.outcome;
    args.output.write(&json)
}

/// Runs `eval-pcc` or `eval-oem`.
pub fn eval(kind: LanguageKind, args: EvalArgs) -> anyhow::Result<()> {
    args.output.threads()?;
    let data = resolve_data(args.alfred.as_deref(), true)?;
    let trajectories = on_scenes(
        load_split(&data, &args.split, false)?.trajectories,
        &args.scenes,
    );
    let data_split = (args.split.as_str(), trajectories.as_slice());
    let scores = score_language(kind, &args.run, data_split, args.by_scene, args.show)?;
    let name = format!("{kind:?}").to_uppercase();
    println!(
        "{name} on {} ({}): {}",
        args.split, data.source, scores.counted
    );
    for (i, (heading, table)) in scores.tables.iter().enumerate() {
        match (i, heading.is_empty()) {
            (0, _) => print!("{table}"),
            (_, true) => print!("\n{table}"),
            (_, false) => print!("\n{heading}\n{table}"),
        }
    }
    args.output.write(&scores.json)
}
