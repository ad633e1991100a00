//! The masker's three jobs on expert episodes: training the segmenter on interaction frames,
//! fitting the region classifier on trajectories the segmenter did not see, and scoring any
//! masker at the experts' interactions.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde_json::{json, Value};

use hacr_mask_rcnn_adapter::evaluation::{
    miss_picture, score_interaction, Picture, Scored, Tallies, COLUMNS_EXPLAINED,
};
use hacr_mask_rcnn_adapter::regions::{
    RegionEpoch, RegionHead, RegionTrainConfig, REGION_COMPONENT,
};
use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
use hacr_mask_rcnn_adapter::{
    epoch_metrics, InstanceChoice, LearnedMasker, MaskerEpoch, MaskerTrainConfig, OracleMasker,
    TrueProposals, COMPONENT,
};
use hacr_sim::resolve_mask;
use hacr_types::{ObjectMasker, Observation};

use crate::jobs::training_progress;
use crate::provenance::{held_out_pool, unseen_of, InitialisedFrom, TrainedOn};
use crate::samples::{region_set, segmenter_samples, RegionSet};
use crate::WalkError;
use crate::{resumed_line, skipped_lines, spread_over, EpisodeError, Progress, Skipped, Source};

/// How to train the segmenter.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmenterTraining {
    /// Trajectories to take frames from, spread evenly over the source (0: all).
    pub trajectories: usize,
    /// The layers of a fresh segmenter (ignored with `init`).
    pub layers: SegmenterConfig,
    /// A masker checkpoint folder to start from instead of seeded weights.
    pub init: Option<PathBuf>,
    /// The optimisation.
    pub train: MaskerTrainConfig,
    /// Also the frames of every this-many-th navigation state of each trajectory (0: the
    /// interactions' alone).
    pub navigation_every: usize,
    /// Continue the run in the folder after its last finished epoch.
    pub resume: bool,
    /// Threads, recorded in the manifest.
    pub threads: usize,
}

/// What training the segmenter did.
#[derive(Debug, Clone)]
pub struct SegmenterTrained {
    /// The checkpoint folder.
    pub dir: PathBuf,
    /// Episodes walked.
    pub episodes: usize,
    /// Training frames.
    pub frames: usize,
    /// Seconds spent rendering them.
    pub render_s: f64,
    /// Every epoch, resumed ones included.
    pub epochs: Vec<MaskerEpoch>,
    /// Epochs a previous run had finished.
    pub resumed: usize,
    /// Seconds this invocation trained.
    pub train_s: f64,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

/// Refuses segmenter layers without a channel (stem, context or decoder).
fn check_layers(layers: &SegmenterConfig) -> Result<(), EpisodeError> {
    let (stem, context, decoder) = (layers.stem, layers.context, layers.decoder);
    if stem == 0 || context == 0 || decoder == 0 {
        return Err(EpisodeError::Invalid(format!(
            "--stem, --context and --decoder need at least one channel each (got {stem}, {context}, {decoder})"
        )));
    }
    Ok(())
}

/// Trains the segmenter on the interaction frames of `options.trajectories` episodes of
/// `source` into `run/masker`, a complete checkpoint after every epoch. Layers without a
/// channel (stem, context or decoder) are refused.
pub fn train_segmenter(
    source: &Source,
    run: &Path,
    options: &SegmenterTraining,
    progress: &dyn Progress,
) -> Result<SegmenterTrained, EpisodeError> {
    check_layers(&options.layers)?;
    let chosen = source.spread(options.trajectories)?;
    // An --init run keeps its layers, so its configuration says whether frames need
    // boundary targets.
    let (mut masker, initialised_from) = match &options.init {
        Some(init) => {
            let masker = LearnedMasker::load(init)?;
            let earlier = TrainedOn::read(init, COMPONENT)?;
            let from = InitialisedFrom {
                path: init.clone(),
                training_data: Box::new(earlier),
            };
            (masker, Some(from))
        }
        None => (
            LearnedMasker::untrained(options.layers, options.train.seed)?,
            None,
        ),
    };
    let started = Instant::now();
    let frames = (masker.config().boundaries, options.navigation_every);
    let samples = segmenter_samples(source, &chosen, frames, progress);
    let render_s = started.elapsed().as_secs_f64();
    if samples.items.is_empty() {
        return Err(EpisodeError::Invalid(
            "no interaction frames to train on".into(),
        ));
    }
    let record = TrainedOn {
        source: source.describe(),
        episodes: chosen.len(),
        initialised_from,
    };
    let training_data = record.training_data([
        ("frames", json!(samples.items.len())),
        ("navigation_every", json!(options.navigation_every)),
        ("train", json!(options.train)),
        ("threads", json!(options.threads)),
    ]);
    let dir = run.join(COMPONENT);
    let train = options.train;
    let started = Instant::now();
    let (epochs, resumed) = masker.train_into(
        &dir,
        &samples.items,
        train,
        options.resume,
        &training_data,
        training_progress(
            progress,
            "training masker",
            samples.items.len(),
            train.batch,
            train.epochs,
        ),
    )?;
    let train_s = started.elapsed().as_secs_f64();
    let last = epochs
        .last()
        .ok_or_else(|| EpisodeError::Invalid("no epochs (--epochs 0)".into()))?;
    let mut metrics = epoch_metrics(*last);
    // The wall time of this invocation (a resumed run counts only its own part).
    metrics.insert("train_wall_s".to_string(), train_s);
    masker.save(&dir, training_data, metrics)?;
    Ok(SegmenterTrained {
        dir,
        episodes: chosen.len(),
        frames: samples.items.len(),
        render_s,
        epochs,
        resumed,
        train_s,
        skipped: samples.skipped,
    })
}

impl SegmenterTrained {
    /// What `train-masker` prints: the frames, the epochs' table and the training time;
    /// `source` is the source's description.
    pub fn summary(&self, source: &str) -> String {
        let (frames, episodes, render_s) = (self.frames, self.episodes, self.render_s);
        format!(
            "{}{frames} frames from {episodes} {source} in {render_s:.1} s\n{}{}trained in {:.1} s; wrote {}\n",
            skipped_lines(&self.skipped),
            resumed_line(self.resumed, self.epochs.len()),
            MaskerEpoch::table(&self.epochs),
            self.train_s,
            self.dir.display()
        )
    }
}

/// How to fit the region classifier.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionTraining {
    /// Trajectories to take frames from, spread evenly over those the segmenter did not see
    /// (0: all of them).
    pub trajectories: usize,
    /// The optimisation.
    pub train: RegionTrainConfig,
    /// Also the proposals of every this-many-th navigation state (0: the interactions' alone).
    pub navigation_every: usize,
    /// Continue the run in the folder after its last finished epoch.
    pub resume: bool,
    /// Threads, recorded in the manifest.
    pub threads: usize,
}

/// What fitting the region classifier did.
#[derive(Debug, Clone)]
pub struct RegionsTrained {
    /// The checkpoint folder.
    pub dir: PathBuf,
    /// Episodes walked.
    pub episodes: usize,
    /// The segmenter's training episodes left out.
    pub left_out: usize,
    /// Proposals trained on.
    pub proposals: usize,
    /// Of them, proposals of no object.
    pub background: usize,
    /// Interaction frames whose target some proposal selects.
    pub queries: usize,
    /// Proposals competing per query, on average.
    pub competing: f64,
    /// Seconds spent making the proposals.
    pub propose_s: f64,
    /// Every epoch, resumed ones included.
    pub epochs: Vec<RegionEpoch>,
    /// Epochs a previous run had finished.
    pub resumed: usize,
    /// Seconds this invocation trained.
    pub train_s: f64,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

impl RegionsTrained {
    /// What `train-regions` prints: the proposals, the epochs' table and the training time;
    /// `source` is the source's description.
    pub fn summary(&self, source: &str) -> String {
        let (proposals, background, queries) = (self.proposals, self.background, self.queries);
        let (competing, episodes, left_out) = (self.competing, self.episodes, self.left_out);
        format!(
            "{}{proposals} proposals ({background} of no object) and {queries} interactions whose target some proposal selects ({competing:.1} competing proposals each), from {episodes} {source} ({left_out} of the segmenter's left out) in {:.1} s\n{}{}trained in {:.1} s; wrote {}\n",
            skipped_lines(&self.skipped),
            self.propose_s,
            resumed_line(self.resumed, self.epochs.len()),
            RegionEpoch::table(&self.epochs),
            self.train_s,
            self.dir.display()
        )
    }
}

/// Fits the region classifier of the segmenter in `run/masker` on `options.trajectories`
/// trajectories of `source` it did not see (its own and those of the run it started from are
/// left out, read from the manifests) into `run/masker-regions`, a complete checkpoint after
/// every epoch (`options.resume` continues it).
pub fn train_regions(
    source: &Source,
    run: &Path,
    options: &RegionTraining,
    progress: &dyn Progress,
) -> Result<RegionsTrained, EpisodeError> {
    let segmenter_dir = run.join(COMPONENT);
    let masker = LearnedMasker::load(&segmenter_dir)?;
    let seen = TrainedOn::read(&segmenter_dir, COMPONENT)?.episodes_of(source)?;
    let chosen = unseen_trajectories(source, &seen, options.trajectories)?;
    let started = Instant::now();
    let set = region_set(
        source,
        &chosen,
        (&masker, options.navigation_every),
        progress,
    )?;
    let propose_s = started.elapsed().as_secs_f64();
    if set.samples.is_empty() {
        return Err(EpisodeError::Invalid(
            "no region proposals to train on".into(),
        ));
    }
    let train = options.train;
    let record = TrainedOn {
        source: source.describe(),
        episodes: chosen.len(),
        initialised_from: None,
    };
    let training_data = record.training_data([
        ("proposals", json!(set.samples.len())),
        ("queries", json!(set.queries.len())),
        ("segmenter_episodes_left_out", json!(seen.len())),
        ("navigation_every", json!(options.navigation_every)),
        ("train", json!(train)),
        ("threads", json!(options.threads)),
    ]);
    let dir = run.join(REGION_COMPONENT);
    let (epochs, resumed, train_s) = fit_regions(&dir, &set, options, &training_data, progress)?;
    let competing = set.queries.iter().map(|q| q.proposals.len()).sum::<usize>() as f64
        / set.queries.len().max(1) as f64;
    Ok(RegionsTrained {
        dir,
        episodes: chosen.len(),
        left_out: seen.len(),
        proposals: set.samples.len(),
        background: set.samples.iter().filter(|s| s.label == 0).count(),
        queries: set.queries.len(),
        competing,
        propose_s,
        epochs,
        resumed,
        train_s,
        skipped: set.skipped,
    })
}

/// The trajectories of `source` the region classifier takes for a segmenter that saw the
/// sorted `seen`: `n` (0: all) spread evenly over the others.
fn unseen_trajectories(
    source: &Source,
    seen: &[usize],
    n: usize,
) -> Result<Vec<usize>, EpisodeError> {
    match source.count() {
        Some(all) if seen.len() >= all => Err(EpisodeError::Invalid(format!(
            "the segmenter saw every trajectory of {}",
            source.describe()
        ))),
        Some(all) => Ok(spread_over(&source.kept(unseen_of(all, seen)), n)),
        None => source.spread(n),
    }
}

/// Fits a fresh region classifier (with an aim output when the training has queries to fit
/// it to) on `set` into `dir`, and saves it with the last epoch's figures and this
/// invocation's wall time; returns every epoch, how many were resumed and the seconds trained.
fn fit_regions(
    dir: &Path,
    set: &RegionSet,
    options: &RegionTraining,
    training_data: &BTreeMap<String, Value>,
    progress: &dyn Progress,
) -> Result<(Vec<RegionEpoch>, usize, f64), EpisodeError> {
    let train = options.train;
    let aim = train.query_weight > 0.0 && !set.queries.is_empty();
    let mut head = RegionHead::untrained(train.seed, aim)?;
    let started = Instant::now();
    let (epochs, resumed) = head.train_into(
        dir,
        &set.samples,
        &set.queries,
        train,
        options.resume,
        training_data,
        training_progress(
            progress,
            "training region classifier",
            set.samples.len(),
            train.batch,
            train.epochs,
        ),
    )?;
    let train_s = started.elapsed().as_secs_f64();
    let last = epochs
        .last()
        .ok_or_else(|| EpisodeError::Invalid("no epochs (--epochs 0)".into()))?;
    let mut metrics = last.metrics();
    // The wall time of this invocation (a resumed run counts only its own part).
    metrics.insert("train_wall_s".to_string(), train_s);
    head.save(dir, training_data.clone(), metrics)?;
    Ok((epochs, resumed, train_s))
}

/// Which masker to score.
#[derive(Debug, Clone, PartialEq)]
pub enum MaskerUnderTest {
    /// The oracle over the ground-truth instances: every visible instance of the class,
    /// largest first, so its hit rate is the ceiling the instance choice rule itself sets.
    Oracle,
    /// The learned masker of a run folder.
    Learned {
        /// The run folder holding `masker` (and maybe `masker-regions`).
        run: PathBuf,
        /// Score proposals by the region classifier when the run has one.
        regions: bool,
        /// The masker's detection threshold.
        threshold: f32,
        /// The power its aims are raised to.
        aim_power: f32,
        /// Give it the true instances as proposals (`Some(true)`: only the target class's).
        true_proposals: Option<bool>,
    },
}

/// How to score a masker.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskerEvaluation {
    /// The masker.
    pub masker: MaskerUnderTest,
    /// Score only `limit` trajectories spread evenly over the split (procedural: the first
    /// `limit` episodes, 300 without).
    pub limit: Option<usize>,
    /// Score only trajectories neither the run's segmenter (and the run it started from) nor
    /// its region classifier trained on (`limit` of them spread evenly).
    pub held_out: bool,
    /// The choice rule keeps only candidates scoring at least this much.
    pub min_score: f32,
}

/// Where pictures of misses go: a file name and the picture, written by the caller.
pub type MissSink<'a> = &'a (dyn Fn(&str, &Picture) -> Result<(), String> + Sync);

/// A masker's figures at the interactions of some episodes.
#[derive(Debug, Clone)]
pub struct MaskerReport {
    /// The source's description.
    pub source: String,
    /// The split scored (`None` for procedural episodes).
    pub split: Option<String>,
    /// How the proposals were scored, in words.
    pub scoring: String,
    /// Whether a region classifier scored them.
    pub has_regions: bool,
    /// The settings scored with.
    pub evaluation: MaskerEvaluation,
    /// Episodes scored.
    pub episodes: usize,
    /// The figures.
    pub tallies: Tallies,
    /// Interactions whose target the replay itself could not find.
    pub unaimed: usize,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
    /// Seconds the scoring took.
    pub wall_s: f64,
}

/// The masker to score, ready, and its scoring in words.
enum Ready {
    Oracle,
    Learned(LearnedMasker),
    True(TrueProposals),
}

fn ready(masker: &MaskerUnderTest) -> Result<(Ready, String), EpisodeError> {
    let MaskerUnderTest::Learned {
        run,
        regions,
        threshold,
        aim_power,
        true_proposals,
    } = masker
    else {
        return Ok((
            Ready::Oracle,
            "oracle (simulator instances, largest first)".into(),
        ));
    };
    let mut learned = LearnedMasker::load(&run.join(COMPONENT))?;
    let regions_dir = run.join(REGION_COMPONENT);
    if *regions
        && regions_dir
            .join(hacr_nn::checkpoint::MANIFEST_FILE)
            .is_file()
    {
        learned.set_regions(Some(RegionHead::load(&regions_dir)?));
    }
    learned.set_threshold(*threshold);
    learned.set_aim_power(*aim_power);
    let scorer = if learned.has_regions() {
        "region classifier"
    } else {
        "mean class probability"
    };
    Ok(match true_proposals {
        None => (Ready::Learned(learned), scorer.to_string()),
        Some(class_only) => {
            let which = if *class_only {
                "the true instances of the target's class"
            } else {
                "the true instances"
            };
            let masker = TrueProposals {
                masker: learned,
                class_only: *class_only,
            };
            (
                Ready::True(masker),
                format!("{scorer}, on {which} as proposals"),
            )
        }
    })
}

/// The trajectories `--held-out` scores: those of the split that neither the segmenter in `run`
/// (with the runs it started from) nor, when `with_regions`, its region classifier saw.
fn held_out_trajectories(
    source: &Source,
    run: &Path,
    with_regions: bool,
) -> Result<Vec<usize>, EpisodeError> {
    let all = source.count().ok_or_else(|| {
        EpisodeError::Invalid("--held-out needs ALFRED trajectories (--alfred)".into())
    })?;
    let seen = TrainedOn::read(&run.join(COMPONENT), COMPONENT)?.episodes_of(source)?;
    let mut region_episodes = None;
    if with_regions {
        let record = TrainedOn::read(&run.join(REGION_COMPONENT), REGION_COMPONENT)?;
        if record.source == source.describe() {
            region_episodes = Some(record.episodes);
        }
    }
    let pool = held_out_pool(all, &seen, region_episodes);
    if pool.is_empty() {
        return Err(EpisodeError::Invalid(format!(
            "every trajectory of {} was used in training",
            source.describe()
        )));
    }
    Ok(pool)
}

/// Scores a masker at every interaction of some episodes of `source`: the instance choice rule,
/// with its memory within a subgoal, picks among the masker's instances of the target's class,
/// and ALFRED's rule says which object the choice selects. Every interaction is a hit or a
/// named miss; `misses`, when given, receives a picture of each miss.
pub fn eval_masker(
    source: &Source,
    evaluation: &MaskerEvaluation,
    misses: Option<MissSink<'_>>,
    progress: &dyn Progress,
) -> Result<MaskerReport, EpisodeError> {
    let (masker, scoring) = ready(&evaluation.masker)?;
    let has_regions = match &masker {
        Ready::Learned(m) => m.has_regions(),
        Ready::True(t) => t.masker.has_regions(),
        Ready::Oracle => false,
    };
    let episodes = match &evaluation.masker {
        MaskerUnderTest::Learned { run, .. } if evaluation.held_out => spread_over(
            &held_out_trajectories(source, run, has_regions)?,
            evaluation.limit.unwrap_or(0),
        ),
        _ => source.spread_or(evaluation.limit, 300)?,
    };
    let started = Instant::now();
    progress.phase("scoring masker", episodes.len() as u64);
    let min_score = evaluation.min_score;
    let scored = match masker {
        Ready::Oracle => score_episodes(
            source,
            &episodes,
            OracleMasker::new,
            min_score,
            misses,
            progress,
        ),
        Ready::Learned(m) => {
            score_episodes(source, &episodes, || m.clone(), min_score, misses, progress)
        }
        Ready::True(m) => {
            score_episodes(source, &episodes, || m.clone(), min_score, misses, progress)
        }
    }?;
    let mut tallies = Tallies::default();
    let mut unaimed = 0;
    let mut skipped = Vec::new();
    for (k, result) in episodes.iter().zip(scored) {
        match result {
            Ok((episode, missing)) => {
                unaimed += missing;
                episode.iter().for_each(|s| tallies.add(s));
            }
            Err(reason) => skipped.push(Skipped {
                key: source.key(*k),
                reason,
            }),
        }
    }
    Ok(MaskerReport {
        source: source.describe(),
        split: source.split().map(str::to_string),
        scoring,
        has_regions,
        evaluation: evaluation.clone(),
        episodes: episodes.len(),
        tallies,
        unaimed,
        skipped,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// One episode's scored interactions and its interactions whose target the replay could not
/// find, or why the episode could not be walked.
type EpisodeScores = Result<(Vec<Scored>, usize), String>;

/// Scores `episodes` in parallel, one masker per worker made by `make`.
fn score_episodes<M: ObjectMasker + Send>(
    source: &Source,
    episodes: &[usize],
    make: impl Fn() -> M + Sync + Send,
    min_score: f32,
    misses: Option<MissSink<'_>>,
    progress: &dyn Progress,
) -> Result<Vec<EpisodeScores>, EpisodeError> {
    episodes
        .par_iter()
        .map_init(&make, |masker, &k| {
            let out = score_episode(source, k, masker, min_score, misses);
            progress.advance(1);
            out
        })
        .collect()
}

/// Scores the interactions of episode `k`.
fn score_episode<M: ObjectMasker>(
    source: &Source,
    k: usize,
    masker: &mut M,
    min_score: f32,
    misses: Option<MissSink<'_>>,
) -> Result<EpisodeScores, EpisodeError> {
    let mut scored: Vec<Scored> = Vec::new();
    let mut unaimed = 0;
    // The rule's memory lasts one invocation of an interaction policy: a subgoal.
    let mut choice = InstanceChoice::new(min_score);
    let mut invocation = None;
    let walked = source.walk(k, |state| {
        let Some(interaction) = state.interaction else {
            return Ok(());
        };
        if invocation != Some(state.subgoal) {
            choice.reset();
            invocation = Some(state.subgoal);
        }
        let Some(target) = interaction.target else {
            unaimed += 1;
            return Ok(());
        };
        let world = state.world;
        let class = world.object(target).class;
        let frame = state.frame();
        let observation = Observation {
            rgb: frame.rgb_frame(),
            failure: None,
            instances: Some(frame.instance_frame(world)),
        };
        let (instances, regions) =
            masker
                .instances_and_regions(&observation, class)
                .map_err(|e| EpisodeError::Masker {
                    key: state.episode.key.clone(),
                    source: Box::new(e),
                })?;
        let resolve =
            |m: &hacr_types::Mask| resolve_mask(world, m, &frame).map(|h| h.instance_id());
        let s = score_interaction(
            &mut choice,
            &observation,
            (target.instance_id(), class),
            (&instances, &regions),
            resolve,
        );
        if let (Some(sink), Some(what)) = (misses, &s.scored.missed_for) {
            let name = format!(
                "{k:05}-{:03}-{}-as-{}.png",
                scored.len(),
                class.name(),
                what.replace(' ', "-")
            );
            let picture = miss_picture(
                &observation.rgb,
                &s.target_mask,
                s.chosen.as_ref(),
                &regions,
            );
            sink(&name, &picture).map_err(|message| EpisodeError::Write {
                path: PathBuf::from(&name),
                message,
            })?;
        }
        scored.push(s.scored);
        Ok(())
    });
    match walked {
        Ok(_) => Ok(Ok((scored, unaimed))),
        Err(WalkError::Episode(e)) => Ok(Err(e.to_string())),
        Err(WalkError::Visit(e)) => Err(e),
    }
}

/// The kinds of miss a masker report's summary shows (the JSON has them all).
const MISSES_SHOWN: usize = 12;

impl MaskerReport {
    /// What `eval-masker` prints: the tables by class group and by target size, the settings,
    /// what the columns mean and the most frequent kinds of miss.
    pub fn summary(&self) -> String {
        let [groups, sizes] = self.tallies.tables();
        let mut out = format!(
            "{}{groups}\n{sizes}{}\n{COLUMNS_EXPLAINED}\n",
            skipped_lines(&self.skipped),
            self.settings()
        );
        let (misses, missed, kinds) = self.tallies.miss_table(MISSES_SHOWN);
        if missed > 0 {
            out += &format!(
                "\n{misses}the {} most frequent of {kinds} kinds of miss, {missed} misses in all (\"no object\": the chosen mask selects nothing; \"no candidate\": the masker offered none)\n",
                misses.rows.len()
            );
        }
        out
    }

    /// The line under the tables: what was scored, with which settings.
    pub fn settings(&self) -> String {
        let e = &self.evaluation;
        let (masker, aims) = match &e.masker {
            MaskerUnderTest::Learned {
                threshold,
                aim_power,
                ..
            } => (
                format!(
                    "the masker keeps candidates scoring at least {threshold} (and its best), "
                ),
                if self.has_regions {
                    format!(" (aims to the power {aim_power})")
                } else {
                    String::new()
                },
            ),
            // The oracle offers every visible instance; the threshold is the learned masker's.
            MaskerUnderTest::Oracle => (String::new(), String::new()),
        };
        format!(
            "{} {}{}; proposals scored by {}{aims}; {masker}the rule keeps candidates scoring at least {}; {} interaction(s) whose target the replay itself could not find are not scored; wall {:.1} s",
            self.episodes,
            if e.held_out { "held-out " } else { "" },
            self.source,
            self.scoring,
            e.min_score,
            self.unaimed,
            self.wall_s,
        )
    }

    /// The report as JSON: the settings, the overall figures, the breakdowns by class group and
    /// by target area, every kind of miss, and the skipped episodes.
    pub fn to_json(&self) -> Value {
        let (threshold, aim_power) = match &self.evaluation.masker {
            MaskerUnderTest::Learned {
                threshold,
                aim_power,
                ..
            } => (json!(threshold), json!(aim_power)),
            MaskerUnderTest::Oracle => (Value::Null, Value::Null),
        };
        let mut out = json!({
            "split": self.split,
            "source": self.source,
            "scoring": self.scoring,
            "held_out": self.evaluation.held_out,
            "threshold": threshold,
            "min_score": self.evaluation.min_score,
            "aim_power": aim_power,
            "episodes": self.episodes,
            "unscored_interactions": self.unaimed,
            "skipped_episodes": self.skipped,
            "wall_s": self.wall_s,
        });
        for part in [
            serde_json::to_value(self.tallies.total.summary()),
            serde_json::to_value(self.tallies.breakdowns()),
        ] {
            if let (Some(out), Ok(Value::Object(part))) = (out.as_object_mut(), part) {
                out.extend(part);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_segmenter_layer_without_channels_is_refused() {
        let run = tempfile::tempdir().unwrap();
        let options = SegmenterTraining {
            trajectories: 2,
            layers: SegmenterConfig {
                context: 0,
                ..SegmenterConfig::default()
            },
            init: None,
            train: MaskerTrainConfig::default(),
            navigation_every: 0,
            resume: false,
            threads: 1,
        };
        let source = Source::procedural(1);
        let err = train_segmenter(&source, run.path(), &options, &crate::Silent).unwrap_err();
        assert!(err
            .to_string()
            .contains("need at least one channel each (got "));
        assert!(std::fs::read_dir(run.path()).unwrap().next().is_none());
    }
}
