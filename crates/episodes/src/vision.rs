//! The visual encoder's jobs on expert episodes: pre-training on rendered views of replicas and
//! procedural rooms, its held-out auxiliary and presence-probe figures, and the feature cache of
//! every state's panorama.

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Tensor;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use hacr_types::{RgbFrame, View};
use hacr_vision::{
    aux_table, entry_name, probe_report, probe_table, AuxReport, AuxSample, Backbone, CacheConfig,
    CacheDtype, CacheWriter, ChannelShuffle, EncoderConfig, PretrainConfig, PretrainEpoch,
    ProbeReport, VisualEncoder, COMPONENT, GRID,
};

use crate::jobs::{training_data, training_progress};
use crate::samples::{aux_samples, probe_frames};
use crate::{resumed_line, skipped_lines, EpisodeError, Progress, Skipped, Source};

/// The procedural series whose episodes are held out when no ALFRED split is.
pub const HELD_OUT_SERIES: u64 = 2;

/// How to pre-train the encoder.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderTraining {
    /// Trajectories of the source, spread evenly (0: all); without ALFRED, procedural episodes.
    pub trajectories: usize,
    /// Procedural episodes joining the training set (the series `procedural_seed`).
    pub procedural: usize,
    /// The series of the procedural episodes.
    pub procedural_seed: u64,
    /// Take every N-th state of an episode.
    pub every: usize,
    /// The split whose frames score the auxiliary task after training.
    pub held_out_split: String,
    /// Held-out trajectories, spread over it.
    pub held_out: usize,
    /// The optimisation (its seed also draws the views).
    pub train: PretrainConfig,
    /// Continue the run in the folder after its last finished epoch.
    pub resume: bool,
    /// Threads, recorded in the manifest.
    pub threads: usize,
}

/// What pre-training did.
#[derive(Debug, Clone, Serialize)]
pub struct EncoderTrained {
    /// The checkpoint folder.
    pub dir: PathBuf,
    /// Training frames.
    pub frames: usize,
    /// Each part of the training set (`<n> <source>: <frames> frames`).
    pub sources: Vec<String>,
    /// Seconds spent rendering.
    pub render_s: f64,
    /// Every epoch, resumed ones included.
    pub epochs: Vec<PretrainEpoch>,
    /// Epochs a previous run had finished.
    pub resumed: usize,
    /// The held-out source's description.
    pub held_out_source: String,
    /// Held-out episodes and frames.
    pub held_out_episodes: usize,
    /// The auxiliary task's figures on the held-out frames.
    pub held_out: AuxReport,
    /// Seconds this invocation trained.
    pub train_s: f64,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

impl EncoderTrained {
    /// What `train-encoder` prints: the training set, the losses, the held-out figures and the
    /// speed.
    pub fn summary(&self) -> String {
        let (held, frames) = (&self.held_out_source, self.frames);
        let rate = (frames * self.epochs.len()) as f64 / self.train_s;
        format!(
            "{}{}; held out: {} {held}, {} frames; {:.1} s\n{}{}{}pre-trained on {frames} frames in {:.1} s ({rate:.1} frames/s); wrote {}\n",
            skipped_lines(&self.skipped),
            self.sources.join("; "),
            self.held_out_episodes,
            self.held_out.frames,
            self.render_s,
            resumed_line(self.resumed, self.epochs.len()),
            PretrainEpoch::table(&self.epochs),
            aux_table(&format!("held-out ({held})"), &self.held_out),
            self.train_s,
            self.dir.display()
        )
    }
}

/// Pre-trains the compact encoder on rendered views of `source`'s episodes (and procedural
/// ones) into `run/encoder` and scores its auxiliary task on held-out frames.
pub fn train_encoder(
    source: &Source,
    run: &Path,
    options: &EncoderTraining,
    progress: &dyn Progress,
) -> Result<EncoderTrained, EpisodeError> {
    let seed = options.train.seed;
    let sampling = EncoderConfig::default().sampling;
    let started = Instant::now();
    let EncoderSamples {
        samples,
        sources,
        mut skipped,
    } = encoder_samples(source, options, progress)?;
    let held = source.other_split(&options.held_out_split, HELD_OUT_SERIES)?;
    let held_episodes = held.spread(options.held_out)?;
    let held_out = aux_samples(
        &held,
        &held_episodes,
        options.every,
        seed ^ 0x5eed,
        sampling,
        progress,
    );
    skipped.extend(held_out.skipped);
    let render_s = started.elapsed().as_secs_f64();
    if samples.is_empty() {
        return Err(EpisodeError::Invalid("no training frames".into()));
    }
    let training_data = training_data([
        ("sources", json!(sources)),
        ("frames", json!(samples.len())),
        ("every", json!(options.every)),
        ("train", json!(options.train)),
        ("threads", json!(options.threads)),
    ]);
    let dir = run.join(COMPONENT);
    let mut encoder = VisualEncoder::untrained(EncoderConfig::default(), seed)?;
    let train = options.train;
    let name = "pre-training encoder";
    let started = Instant::now();
    let (epochs, resumed) = encoder.pretrain_into(
        &dir,
        &samples,
        train,
        options.resume,
        &training_data,
        training_progress(progress, name, samples.len(), train.batch, train.epochs),
    )?;
    let train_s = started.elapsed().as_secs_f64();
    let report = encoder.evaluate(&held_out.items)?;
    let metrics = [
        ("loss", epochs.last().map_or(f64::NAN, |e| e.loss)),
        ("held_out_accuracy", report.accuracy),
        ("held_out_f1", report.f1),
        ("train_wall_s", train_s),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    encoder.save(&dir, training_data, metrics)?;
    Ok(EncoderTrained {
        dir,
        frames: samples.len(),
        sources,
        render_s,
        epochs,
        resumed,
        held_out_source: held.describe(),
        held_out_episodes: held_episodes.len(),
        held_out: report,
        train_s,
        skipped,
    })
}

/// The encoder's training frames, each part of them described, and the episodes that could
/// not be walked.
struct EncoderSamples {
    samples: Vec<AuxSample>,
    /// `<n> <source>: <frames> frames` per part.
    sources: Vec<String>,
    skipped: Vec<Skipped>,
}

/// The encoder's training frames: those of `options.trajectories` episodes of an ALFRED
/// source, and of procedural episodes (`options.procedural` of them beside ALFRED's, or
/// `options.trajectories` for a procedural source).
fn encoder_samples(
    source: &Source,
    options: &EncoderTraining,
    progress: &dyn Progress,
) -> Result<EncoderSamples, EpisodeError> {
    let (seed, every) = (options.train.seed, options.every);
    let sampling = EncoderConfig::default().sampling;
    let mut samples: Vec<AuxSample> = Vec::new();
    let mut sources = Vec::new();
    let mut skipped = Vec::new();
    if source.is_alfred() {
        let episodes = source.spread(options.trajectories)?;
        let built = aux_samples(source, &episodes, every, seed, sampling, progress);
        let frames = built.items.len();
        sources.push(format!(
            "{} {}: {frames} frames",
            episodes.len(),
            source.describe()
        ));
        samples = built.items;
        skipped.extend(built.skipped);
    }
    if options.procedural > 0 || !source.is_alfred() {
        let procedural = Source::procedural(options.procedural_seed);
        let n = if source.is_alfred() {
            options.procedural
        } else {
            options.trajectories.max(1)
        };
        let episodes: Vec<usize> = (0..n).collect();
        let built = aux_samples(&procedural, &episodes, every, seed, sampling, progress);
        let frames = built.items.len();
        sources.push(format!("{n} {}: {frames} frames", procedural.describe()));
        samples.extend(built.items);
        skipped.extend(built.skipped);
    }
    Ok(EncoderSamples {
        samples,
        sources,
        skipped,
    })
}

/// How to score a pre-trained encoder.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderEvaluation {
    /// The held-out split whose frames are scored.
    pub split: String,
    /// Held-out trajectories (0: all; without ALFRED, 100 procedural episodes).
    pub limit: usize,
    /// The split whose navigation frames fit the probe.
    pub probe_split: String,
    /// Trajectories of it, spread evenly.
    pub probe_trajectories: usize,
    /// Take every N-th state of an episode.
    pub every: usize,
    /// Seeds the view draws, the probe and the untrained control encoder.
    pub seed: u64,
}

/// An encoder's held-out figures.
#[derive(Debug, Clone, Serialize)]
pub struct EncoderReport {
    /// The scored split.
    pub split: String,
    /// The held-out source's description.
    pub held_out_source: String,
    /// The auxiliary task on held-out frames.
    pub aux: AuxReport,
    /// The presence probe on the pre-trained and on an untrained encoder's features.
    pub probe: Vec<ProbeReport>,
    /// Frames the probe was fitted on.
    pub probe_fit_frames: usize,
    /// The probe's source's description.
    pub probe_source: String,
    /// Channels of the encoder's features.
    pub channels: usize,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
    /// Seconds it took.
    pub wall_s: f64,
}

impl EncoderReport {
    /// What `eval-encoder` prints: the auxiliary task's and the probe's tables, and what the
    /// probe is.
    pub fn summary(&self) -> String {
        let test_frames = self.probe.first().map_or(0, |p| p.test_frames);
        format!(
            "{}{}{}probe: a logistic regression per class on the flattened {}x{GRID}x{GRID} ego-view features of {} navigation frames of {}; scored on the OEM target's class (the next interaction's target) at {test_frames} held-out navigation frames; chance is 50% balanced accuracy and 0.5 AUC; wall {:.1} s\n",
            skipped_lines(&self.skipped),
            aux_table(&format!("held-out ({})", self.held_out_source), &self.aux),
            probe_table(&self.probe),
            self.channels,
            self.probe_fit_frames,
            self.probe_source,
            self.wall_s
        )
    }
}

/// Scores the encoder in `run/encoder` on held-out frames (its auxiliary task) and fits a
/// linear probe on its frozen features ("is the OEM's target class in view?") against an
/// untrained control. The probe is fitted on `probe_split` and scored on `split`: the two must
/// differ (the same split would fit the probe on the very frames it scores).
pub fn eval_encoder(
    source: &Source,
    run: &Path,
    evaluation: &EncoderEvaluation,
    progress: &dyn Progress,
) -> Result<EncoderReport, EpisodeError> {
    if source.is_alfred() && evaluation.split == evaluation.probe_split {
        return Err(EpisodeError::Invalid(format!(
            "--probe-split {} is the scored --split: the probe would be fitted on the frames it scores; fit it on another split (the default is train)",
            evaluation.probe_split
        )));
    }
    let encoder = VisualEncoder::load(&run.join(COMPONENT))?;
    let started = Instant::now();
    let probe_source = source.other_split(&evaluation.probe_split, 1)?;
    let held = source.other_split(&evaluation.split, HELD_OUT_SERIES)?;
    let held_episodes = match (evaluation.limit, held.count()) {
        (0, None) => (0..100).collect(),
        (n, _) => held.spread(n)?,
    };
    let seed = evaluation.seed;
    let sampling = encoder.config().sampling;
    let aux = aux_samples(
        &held,
        &held_episodes,
        evaluation.every,
        seed ^ 0x5eed,
        sampling,
        progress,
    );
    let report = encoder.evaluate(&aux.items)?;
    let fit_episodes = probe_source.spread(evaluation.probe_trajectories)?;
    let fit = probe_frames(
        &probe_source,
        &fit_episodes,
        evaluation.every,
        sampling,
        progress,
    );
    let test = probe_frames(&held, &held_episodes, evaluation.every, sampling, progress);
    let control = VisualEncoder::untrained(encoder.config(), seed)?;
    let probe = vec![
        probe_report("pre-trained", &encoder, &fit.items, &test.items, seed)?,
        probe_report(
            "untrained (control)",
            &control,
            &fit.items,
            &test.items,
            seed,
        )?,
    ];
    let skipped = [aux.skipped, fit.skipped, test.skipped].concat();
    Ok(EncoderReport {
        split: evaluation.split.clone(),
        held_out_source: held.describe(),
        aux: report,
        probe,
        probe_fit_frames: fit.items.len(),
        probe_source: probe_source.describe(),
        channels: encoder.config().channels,
        skipped,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// What a feature-cache build did.
#[derive(Debug, Clone, Serialize)]
pub struct CacheReport {
    /// The split encoded.
    pub split: String,
    /// Trajectories in the cache.
    pub trajectories: usize,
    /// States stored (one per action and the final one).
    pub states: usize,
    /// Frames stored (five views a state, for each copy).
    pub frames: usize,
    /// Bytes of the shards.
    pub bytes: u64,
    /// Shards a previous run had written.
    pub resumed_shards: usize,
    /// Frames encoded by this run.
    pub frames_encoded_this_run: usize,
    /// Seconds this run took.
    pub wall_s: f64,
}

impl CacheReport {
    /// The report as a one-row table.
    pub fn table(&self) -> hacr_types::Table {
        let mut table = hacr_types::Table::new(&[
            "split",
            "trajectories",
            "states",
            "frames",
            "size",
            "wall (this run)",
            "frames/s",
        ]);
        let rate = self.frames_encoded_this_run as f64 / self.wall_s.max(1e-9);
        table.row([
            self.split.clone(),
            self.trajectories.to_string(),
            self.states.to_string(),
            self.frames.to_string(),
            format!("{:.3} GB", self.bytes as f64 / 1e9),
            format!("{:.1} s", self.wall_s),
            format!("{rate:.1}"),
        ]);
        table
    }

    /// What `features` prints: the shards a previous run wrote into `out`, the table and what
    /// a frame of the cache of `config` holds.
    pub fn summary(&self, out: &Path, config: &CacheConfig) -> String {
        let resumed = match self.resumed_shards {
            0 => String::new(),
            n => format!(
                "resumed {}: {n} shards were already written\n",
                out.display()
            ),
        };
        let views: Vec<&str> = View::ALL.iter().map(|v| v.name()).collect();
        let dtype = format!("{:?}", config.dtype).to_lowercase();
        format!(
            "{resumed}{}{} views per state ({}), {} x {GRID} x {GRID} {dtype} features each; {} bytes per frame\n",
            self.table(),
            views.len(),
            views.join(", "),
            config.channels,
            self.bytes / self.frames.max(1) as u64
        )
    }
}

/// The stacks (states, 5, C, 7, 7) of episode `k`, views in `View::ALL`'s order: the original
/// and each shuffled copy.
pub(crate) fn episode_stacks(
    source: &Source,
    k: usize,
    encoder: &Backbone,
    shuffles: &[ChannelShuffle],
) -> Result<Vec<Tensor>, EpisodeError> {
    let mut views: Vec<RgbFrame> = Vec::new();
    let side = encoder.view_side();
    source
        .walk(k, |state| {
            views.extend(state.rgb_panorama(side).into_array());
            Ok::<(), std::convert::Infallible>(())
        })
        .map_err(|e| EpisodeError::NoEpisode {
            key: source.key(k),
            reason: e.to_string(),
        })?;
    let states = views.len() / View::ALL.len();
    let channels = encoder.channels();
    shuffles
        .iter()
        .map(|&shuffle| {
            let parts = views
                .chunks(80)
                .map(|chunk| {
                    let refs: Vec<&RgbFrame> = chunk.iter().collect();
                    encoder.encode(&refs, shuffle)
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Tensor::cat(&parts, 0)
                .and_then(|t| t.reshape((states, View::ALL.len(), channels, GRID, GRID)))
                .map_err(hacr_vision::VisionError::from)?)
        })
        .collect()
}

/// Encodes the five views of every state of `episodes` of `source` into the cache `writer`,
/// shard by shard (shard `s` holds `episodes[s * shard..]`), skipping the shards it already
/// holds; `copies` channel-shuffled copies (seed `shuffle_seed`) beside each original. An
/// episode that cannot be walked stops the build (a cache holds every trajectory of its list
/// or none). The cache's configuration should name the list (its `split`), so that another
/// list is not resumed into it.
pub fn build_cache(
    source: &Source,
    episodes: &[usize],
    writer: &mut CacheWriter,
    encoder: &Backbone,
    progress: &dyn Progress,
) -> Result<CacheReport, EpisodeError> {
    let count = episodes.len();
    let config = writer.config().clone();
    let shard = config.shard_trajectories.max(1);
    let copies = config.shuffled_copies;
    let shards = count.div_ceil(shard);
    let resumed = (0..shards).filter(|&s| writer.shard_done(s)).count();
    let started = Instant::now();
    progress.phase("encoding trajectories", count as u64);
    progress.advance((resumed * shard).min(count) as u64);
    let mut encoded_states = 0usize;
    for s in 0..shards {
        if writer.shard_done(s) {
            continue;
        }
        let entries = episodes[s * shard..((s + 1) * shard).min(count)]
            .par_iter()
            .map(|&k| {
                let key = source.key(k);
                let shuffles: Vec<ChannelShuffle> = (0..=copies)
                    .map(|copy| ChannelShuffle::for_trajectory(config.shuffle_seed, &key, copy))
                    .collect();
                let stacks = episode_stacks(source, k, encoder, &shuffles)?;
                progress.advance(1);
                Ok(stacks
                    .into_iter()
                    .enumerate()
                    .map(|(copy, t)| (entry_name(&key, copy), t))
                    .collect::<Vec<_>>())
            })
            .collect::<Result<Vec<_>, EpisodeError>>()?;
        let entries: Vec<(String, Tensor)> = entries.into_iter().flatten().collect();
        encoded_states += entries.iter().map(|(_, t)| t.dims()[0]).sum::<usize>() / (copies + 1);
        writer.write_shard(s, entries)?;
    }
    let states = writer.states();
    let views = View::ALL.len() * (copies + 1);
    Ok(CacheReport {
        split: config.split.clone(),
        trajectories: count,
        states,
        frames: states * views,
        bytes: writer.bytes(),
        resumed_shards: resumed,
        frames_encoded_this_run: encoded_states * views,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// A cache configuration for `split` encoded by an encoder known as `encoder` (its weights
/// file and their hash) with `channels` channels.
pub fn cache_config(
    split: &str,
    shard: usize,
    encoder: String,
    channels: usize,
    (copies, shuffle_seed): (usize, u64),
    dtype: CacheDtype,
) -> CacheConfig {
    CacheConfig {
        split: split.to_string(),
        shard_trajectories: shard.max(1),
        encoder,
        channels,
        grid: GRID,
        shuffled_copies: copies,
        shuffle_seed,
        views: CacheConfig::view_order(),
        dtype,
    }
}
