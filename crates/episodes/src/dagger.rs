//! DAgger for the master (issue 37): the master drives in the replicas of train episodes and
//! the simulator's planner says, in every state it reaches, what it should have done.
//!
//! A round drives each of its episodes' GotoLocations in turn from the world the expert's
//! prefix leaves (the master's recurrent state carrying over from one GotoLocation to the next,
//! as in the whole agent): at every step the five views are rendered and encoded, the teacher's
//! action is the first action of a shortest path to the expert's end pose of the subgoal
//! (MANIPULATE on that pose), and the action that runs is the teacher's with probability
//! `beta` (decaying by round), else the master's after the loop escape module and obstruction
//! evasion, as at evaluation. A MANIPULATE of the master away from the goal runs the teacher's
//! action instead; after `max_steps` steps the teacher finishes the walk, so every GotoLocation
//! ends with MANIPULATE on its goal. Each state is kept with the teacher's label and the action
//! that ran (what the next step is fed). The labelled episodes join the expert's (the newest
//! `cap` of them), the master is fine-tuned from the previous round's weights, and scored on a
//! slice of train episodes no round drives.
//!
//! The files, in `RUN/dagger/`: `settings.json` (a rerun with others is refused),
//! `round-<r>/features/` (the states' views, a feature cache written shard by shard),
//! `round-<r>/labels/labels-<shard>.json` (the episodes' labels, written before their shard),
//! `round-<r>/master/` (the fine-tuned master, resumed at its epoch), `round-<r>/round.json`
//! (written last: the round is done), then `master/` (the last round's master, so `RUN/dagger`
//! is a run folder whose master evaluations read) and `dagger.json` (every round's figures);
//! the rounds' features are removed once the last master is out.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::Tensor;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use hacr_alfred::Reading;
use hacr_master_policy::{
    LearnedNavigator, NavAction, NavEpisode, NavEpoch, NavModel, NavPreset, NavStep,
    NavTrainConfig, Navigator, ObjectSource, StateFeatures, NAV_COMPONENT,
};
use hacr_nn::checkpoint::{read_json, write_json};
use hacr_sim::{is_visible, shortest_path, shortest_path_to, HORIZON_RANGE};
use hacr_types::{fnv1a_64, percent, Action, LowAction, ObjectClass, Pose, SeededRng, Table};
use hacr_vision::{entry_name, Backbone, CacheDtype, CacheWriter, FeatureCache};

use crate::nav_eval::{
    eval_nav, goto_cases, loop_detector, observe, GotoCase, GotoFigures, GotoWalk, NavEvalConfig,
};
use crate::vision::cache_config;
use crate::{EpisodeError, Progress, Source, WalkError};

/// The folder of the DAgger rounds inside a run.
pub const DAGGER_DIR: &str = "dagger";
/// Trajectories per shard of a round's features.
const SHARD: usize = 16;
/// The key suffix of a DAgger episode: `<trajectory>@dagger-<round>`.
const KEY_MARK: &str = "@dagger-";

/// Where the teacher leads the master.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DaggerGoal {
    /// The expert's end pose of the GotoLocation (what ALFRED's GotoLocation protocol scores).
    #[default]
    ExpertPose,
    /// The nearest pose from which the next interaction's target is visible (in view, within
    /// ALFRED's visibility distance: what the whole agent needs); the expert's end pose when
    /// the subgoal has no target.
    Interactable,
}

/// How the rounds run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DaggerConfig {
    /// Rounds after the teacher-forced training.
    pub rounds: usize,
    /// Train episodes driven per round (the pool taken in turn, wrapping).
    pub trajectories: usize,
    /// The probability the teacher's action runs in round 1.
    pub beta: f64,
    /// Its factor per round: round `r` mixes the teacher in with `beta * decay^(r - 1)`.
    pub decay: f64,
    /// Steps the master may drive a GotoLocation before the teacher finishes it.
    pub max_steps: usize,
    /// DAgger episodes kept in the aggregate, the newest rounds first (the expert's are all
    /// kept).
    pub cap: usize,
    /// Epochs of fine-tuning per round (the last at a tenth of the rate).
    pub epochs: usize,
    /// The fine-tuning's learning rate.
    pub lr: f64,
    /// Train episodes no round drives, scored after every round (ALFRED's GotoLocation
    /// protocol, one annotation).
    pub slice: usize,
    /// Seeds the annotation each episode is driven with, the teacher's draws, the loop escape
    /// module and the fine-tuning.
    pub seed: u64,
    /// Where the teacher leads (settings written before the field existed read as the
    /// expert's pose).
    #[serde(default)]
    pub goal: DaggerGoal,
}

impl Default for DaggerConfig {
    /// `train-master --dagger`'s defaults besides the rounds.
    fn default() -> DaggerConfig {
        DaggerConfig {
            rounds: 0,
            trajectories: 1000,
            beta: 0.5,
            decay: 0.5,
            max_steps: 60,
            cap: 6000,
            epochs: 2,
            lr: 5e-4,
            slice: 60,
            seed: 1,
            goal: DaggerGoal::ExpertPose,
        }
    }
}

impl DaggerConfig {
    /// `rounds` rounds of the defaults seeded by `seed`, with `sets` (`FIELD=VALUE`) applied.
    pub fn asked(rounds: usize, seed: u64, sets: &[String]) -> Result<DaggerConfig, EpisodeError> {
        let config = DaggerConfig {
            rounds,
            seed,
            ..DaggerConfig::default()
        };
        hacr_types::with_settings(config, sets, "--dagger-set")
            .map_err(|e| EpisodeError::Invalid(e.to_string()))
    }

    /// The teacher's probability in round `round` (from 1).
    pub fn beta_of(&self, round: usize) -> f64 {
        self.beta * self.decay.powi(round.saturating_sub(1) as i32)
    }
}

/// One DAgger episode: the states the master's walks visited, labelled by the teacher.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerEpisode {
    /// `<trajectory>@dagger-<round>`: the features' key in the round's cache.
    pub key: String,
    /// States (rows of its feature stack).
    pub states: usize,
    /// The plan's subgoals.
    pub subgoals: usize,
    /// The labelled steps, GotoLocation after GotoLocation.
    pub steps: Vec<NavStep>,
    /// Per subtask, its object class.
    pub objects: Vec<ObjectClass>,
    /// Every usable annotation's subtask texts (the labels do not depend on the words).
    pub annotations: Vec<Vec<String>>,
}

impl DaggerEpisode {
    /// As the master trains on it.
    pub fn nav_episode(&self) -> NavEpisode {
        NavEpisode {
            key: self.key.clone(),
            states: self.states,
            subgoals: self.subgoals,
            steps: self.steps.clone(),
            objects: self.objects.clone(),
            annotations: self.annotations.clone(),
            predicted: Vec::new(),
        }
    }
}

/// One episode's walks, before they are written: the labelled episode and its states' views
/// (states, 5, C, side, side), none when no GotoLocation could be walked.
struct Walked {
    walked: Option<(DaggerEpisode, Tensor)>,
    tally: RoundTally,
}

/// What a round's walks came to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundTally {
    /// Labelled states.
    pub states: usize,
    /// States whose action the master chose (the rest ran the teacher's).
    pub master_chose: usize,
    /// States where the master's choice was not the teacher's label.
    pub disagreed: usize,
    /// States on a pose the expert's walk of that GotoLocation never stood on.
    pub off_expert: usize,
    /// GotoLocations walked to their goal.
    pub gotos: usize,
    /// Episodes cut short (no path to the goal, or failed actions): the GotoLocation that
    /// could not be finished and the ones after it are left out.
    pub truncated: usize,
    /// Episodes with no usable GotoLocation.
    pub empty: usize,
}

impl RoundTally {
    fn add(&mut self, o: &RoundTally) {
        self.states += o.states;
        self.master_chose += o.master_chose;
        self.disagreed += o.disagreed;
        self.off_expert += o.off_expert;
        self.gotos += o.gotos;
        self.truncated += o.truncated;
        self.empty += o.empty;
    }
}

/// One finished round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerRound {
    /// From 1.
    pub round: usize,
    /// The teacher's probability.
    pub beta: f64,
    /// Train episodes driven.
    pub driven: usize,
    /// DAgger episodes added.
    pub episodes: usize,
    /// The walks' figures.
    pub tally: RoundTally,
    /// Episodes the master was fine-tuned on (the expert's and the kept DAgger ones).
    pub trained_on: usize,
    /// The fine-tuning's epochs.
    pub epochs: Vec<NavEpoch>,
    /// The slice's GotoLocation figures after the round.
    pub slice: GotoFigures,
    /// Seconds driving, fine-tuning and scoring.
    pub seconds: [f64; 3],
}

/// What the rounds did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerReport {
    /// The settings.
    pub config: DaggerConfig,
    /// The slice's figures of the teacher-forced master.
    pub teacher_forced: GotoFigures,
    /// Every round.
    pub rounds: Vec<DaggerRound>,
    /// Rounds a previous invocation had finished.
    pub resumed: usize,
}

impl DaggerReport {
    /// One row for the teacher-forced master, then one per round.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "round",
            "beta",
            "driven",
            "states added",
            "master chose",
            "disagreed",
            "off the expert's poses",
            "trained on",
            "slice GotoLocation SR",
            "seconds (drive / train / score)",
        ]);
        let f = &self.teacher_forced;
        table.row([
            "teacher-forced".into(),
            "-".into(),
            "-".into(),
            "-".into(),
            "-".into(),
            "-".into(),
            "-".into(),
            "-".into(),
            format!("{} of {}", percent(f.sr), f.evals),
            "-".into(),
        ]);
        for r in &self.rounds {
            let t = &r.tally;
            let share = |n: usize| percent(n as f64 / t.states.max(1) as f64);
            table.row([
                r.round.to_string(),
                format!("{:.3}", r.beta),
                r.driven.to_string(),
                t.states.to_string(),
                share(t.master_chose),
                share(t.disagreed),
                share(t.off_expert),
                r.trained_on.to_string(),
                format!("{} of {}", percent(r.slice.sr), r.slice.evals),
                format!(
                    "{:.0} / {:.0} / {:.0}",
                    r.seconds[0], r.seconds[1], r.seconds[2]
                ),
            ]);
        }
        table
    }
}

/// The expert's side of the aggregate: its labelled episodes and their features.
pub struct ExpertData<'a> {
    /// The teacher-forced master's episodes.
    pub episodes: &'a [NavEpisode],
    /// Their features.
    pub features: &'a dyn StateFeatures,
}

impl std::fmt::Debug for ExpertData<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExpertData")
            .field("episodes", &self.episodes.len())
            .finish_non_exhaustive()
    }
}

/// The episodes DAgger drives and the slice it scores, `n` of them: the slice from the
/// source's episodes outside `pool` when it has any (ALFRED's train split beyond the master's
/// trajectories), else the episodes after the pool's last (a procedural series); when the pool
/// is the whole split, the slice is spread over it and taken out of the pool.
pub fn dagger_slice(source: &Source, pool: &[usize], n: usize) -> (Vec<usize>, Vec<usize>) {
    let taken: HashSet<usize> = pool.iter().copied().collect();
    let outside: Vec<usize> = match source.count() {
        Some(count) => source
            .kept((0..count).collect())
            .into_iter()
            .filter(|k| !taken.contains(k))
            .collect(),
        None => {
            let first = pool.iter().max().map_or(0, |m| m + 1);
            (first..first + n).collect()
        }
    };
    if !outside.is_empty() || n == 0 {
        return (pool.to_vec(), crate::spread_over(&outside, n));
    }
    let slice = crate::spread_over(pool, n);
    let held: HashSet<usize> = slice.iter().copied().collect();
    let driven = pool.iter().copied().filter(|k| !held.contains(k)).collect();
    (driven, slice)
}

/// Runs (or resumes) the DAgger rounds of `config` on the master of `run` (`run/master`,
/// teacher-forced), driving episodes of `pool` and scoring `slice` after each round, into
/// `run/dagger/`. The master reads each annotation as it was trained to
/// ([`crate::nav_jobs::RunMaster::reading`]).
pub fn run_dagger(
    source: &Source,
    run: &Path,
    expert: ExpertData<'_>,
    (pool, slice): (&[usize], &[usize]),
    config: &DaggerConfig,
    progress: &dyn Progress,
) -> Result<DaggerReport, EpisodeError> {
    let master = crate::nav_jobs::RunMaster::load(run)?;
    if master.model.config().preset != NavPreset::Paper {
        return Err(EpisodeError::Invalid(
            "DAgger labels MANIPULATE on the goal and no STOP: it needs a master of the paper preset"
                .into(),
        ));
    }
    if pool.is_empty() {
        return Err(EpisodeError::Invalid(
            "DAgger has no train episode to drive".into(),
        ));
    }
    let dir = run.join(DAGGER_DIR);
    check_settings(&dir, run, config, pool, slice)?;
    let eval = NavEvalConfig {
        annotations: 1,
        seed: config.seed,
        reading: master.reading,
        ..NavEvalConfig::default()
    };
    let score = |model: NavModel| -> Result<GotoFigures, EpisodeError> {
        let factory =
            move || Ok(Box::new(LearnedNavigator::new(model.clone())) as Box<dyn Navigator>);
        Ok(eval_nav(
            source,
            slice,
            &factory,
            &master.encoder,
            None,
            &eval,
            progress,
        )?
        .overall)
    };
    let teacher_forced = cached_figures(&dir.join("teacher-forced.json"), || {
        score(master.model.clone())
    })?;
    let mut rounds = Vec::new();
    let mut resumed = 0;
    for round in 1..=config.rounds {
        let done = round_dir(&dir, round).join("round.json");
        if done.is_file() {
            rounds.push(read_json(&done)?);
            resumed += 1;
            continue;
        }
        let context = RoundContext {
            source,
            run,
            dir: &dir,
            encoder: &master.encoder,
            reading: master.reading,
            config,
            eval: &eval,
        };
        let record = context.round(round, pool, &expert, &score, progress)?;
        write_json(&done, &record)?;
        rounds.push(record);
    }
    if config.rounds > 0 {
        publish_master(&round_dir(&dir, config.rounds), &dir)?;
    }
    remove_round_features(&dir, config.rounds)?;
    let report = DaggerReport {
        config: *config,
        teacher_forced,
        rounds,
        resumed,
    };
    write_json(&dir.join("dagger.json"), &report)?;
    Ok(report)
}

/// Removes the features of rounds 1 to `rounds` in `dir`: they were for the fine-tuning, and
/// once the last master is out only the labels and figures stay.
fn remove_round_features(dir: &Path, rounds: usize) -> Result<(), EpisodeError> {
    for round in 1..=rounds {
        let features = round_dir(dir, round).join("features");
        if features.exists() {
            std::fs::remove_dir_all(&features).map_err(|e| EpisodeError::Write {
                path: features.clone(),
                message: format!("removing: {e}"),
            })?;
        }
    }
    Ok(())
}

/// `run/dagger/round-<r>`.
fn round_dir(dir: &Path, round: usize) -> PathBuf {
    dir.join(format!("round-{round}"))
}

/// The figures in `path`, or `score()`'s, written there.
fn cached_figures(
    path: &Path,
    score: impl FnOnce() -> Result<GotoFigures, EpisodeError>,
) -> Result<GotoFigures, EpisodeError> {
    if path.is_file() {
        return Ok(read_json(path)?);
    }
    let figures = score()?;
    write_json(path, &figures)?;
    Ok(figures)
}

/// Writes `dir/settings.json` on the first run; a rerun with other settings (or over another
/// teacher-forced master) is refused naming the first setting that differs.
fn check_settings(
    dir: &Path,
    run: &Path,
    config: &DaggerConfig,
    pool: &[usize],
    slice: &[usize],
) -> Result<(), EpisodeError> {
    let weights = run
        .join(NAV_COMPONENT)
        .join(hacr_nn::checkpoint::MODEL_FILE);
    let bytes = std::fs::read(&weights).map_err(|e| EpisodeError::Write {
        path: weights.clone(),
        message: format!("reading: {e}"),
    })?;
    let settings = serde_json::json!({
        "config": config,
        "master": format!("{:016x}", fnv1a_64(&bytes)),
        "pool": fnv1a_64(format!("{pool:?}").as_bytes()),
        "slice": fnv1a_64(format!("{slice:?}").as_bytes()),
    });
    let path = dir.join("settings.json");
    if path.is_file() {
        let before: serde_json::Value = read_json(&path)?;
        let differs = ["config", "master", "pool", "slice"]
            .into_iter()
            .find(|k| before.get(k) != settings.get(k));
        if let Some(k) = differs {
            let what = match k {
                "config" => format!(
                    "the DAgger settings ({} -> {})",
                    before["config"], settings["config"]
                ),
                "master" => "the teacher-forced master (its weights changed)".into(),
                _ => format!("the {k} episodes"),
            };
            return Err(EpisodeError::Provenance {
                path,
                message: format!(
                    "these rounds were run with other {what}: rerun with the same settings, or remove {}",
                    dir.display()
                ),
            });
        }
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| EpisodeError::Write {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    write_json(&path, &settings)?;
    Ok(())
}

/// What every round reads.
struct RoundContext<'a> {
    source: &'a Source,
    run: &'a Path,
    dir: &'a Path,
    encoder: &'a Backbone,
    reading: Reading,
    config: &'a DaggerConfig,
    eval: &'a NavEvalConfig,
}

impl RoundContext<'_> {
    /// Drives, fine-tunes and scores round `round`.
    fn round(
        &self,
        round: usize,
        pool: &[usize],
        expert: &ExpertData<'_>,
        score: &dyn Fn(NavModel) -> Result<GotoFigures, EpisodeError>,
        progress: &dyn Progress,
    ) -> Result<DaggerRound, EpisodeError> {
        let here = round_dir(self.dir, round);
        let previous = if round == 1 {
            self.run.to_path_buf()
        } else {
            round_dir(self.dir, round - 1)
        };
        let mut model = NavModel::load(&previous)?;
        let driven: Vec<usize> = (0..self.config.trajectories.min(pool.len()))
            .map(|i| pool[((round - 1) * self.config.trajectories + i) % pool.len()])
            .collect();
        let started = Instant::now();
        let (episodes, tally) = self.drive(round, &here, &driven, &model, progress)?;
        let drive_s = started.elapsed().as_secs_f64();
        // The aggregate: the expert's episodes and the newest DAgger ones up to the cap.
        let mut kept: Vec<NavEpisode> = Vec::new();
        for r in (1..=round).rev() {
            for e in read_labels(&round_dir(self.dir, r))? {
                if kept.len() < self.config.cap {
                    kept.push(e.nav_episode());
                }
            }
        }
        let mut all: Vec<NavEpisode> = expert.episodes.to_vec();
        all.extend(kept);
        let features = DaggerFeatures::open(self.dir, round, expert.features)?;
        let train = NavTrainConfig {
            epochs: self.config.epochs,
            lr: self.config.lr,
            seed: self.config.seed.wrapping_add(round as u64),
            annotations_per_epoch: 1,
            object_source: ObjectSource::Gt,
            ..NavTrainConfig::default()
        };
        let mut training_data = NavModel::manifest(self.run)?.training_data;
        training_data.insert(
            "dagger".into(),
            serde_json::json!({"round": round, "config": self.config, "trained_on": all.len()}),
        );
        let started = Instant::now();
        let name = format!("DAgger round {round}: fine-tuning the master");
        let (epochs, _) = model.train_into(
            &here.join(NAV_COMPONENT),
            &all,
            &features,
            train,
            true,
            &training_data,
            crate::jobs::training_progress(progress, &name, all.len(), train.batch, train.epochs),
        )?;
        let train_s = started.elapsed().as_secs_f64();
        let started = Instant::now();
        let slice = score(model)?;
        progress.note(&format!(
            "DAgger round {round}: {} states added, slice GotoLocation SR {}",
            tally.states,
            percent(slice.sr)
        ));
        Ok(DaggerRound {
            round,
            beta: self.config.beta_of(round),
            driven: driven.len(),
            episodes,
            tally,
            trained_on: all.len(),
            epochs,
            slice,
            seconds: [drive_s, train_s, started.elapsed().as_secs_f64()],
        })
    }

    /// Drives `driven` with `model` shard by shard into `here` (a finished shard is kept),
    /// returning the episodes written and the walks' tally.
    fn drive(
        &self,
        round: usize,
        here: &Path,
        driven: &[usize],
        model: &NavModel,
        progress: &dyn Progress,
    ) -> Result<(usize, RoundTally), EpisodeError> {
        let channels = model.config().channels;
        let config = cache_config(
            self.source.split().unwrap_or("procedural"),
            SHARD,
            format!("dagger round {round}"),
            channels,
            (0, self.config.seed),
            CacheDtype::U8,
        );
        let mut writer = CacheWriter::open(&here.join("features"), config)?;
        let labels_dir = here.join("labels");
        std::fs::create_dir_all(&labels_dir).map_err(|e| EpisodeError::Write {
            path: labels_dir.clone(),
            message: e.to_string(),
        })?;
        progress.phase(
            &format!("DAgger round {round}: the master drives"),
            driven.len() as u64,
        );
        let mut tally = RoundTally::default();
        let mut written = 0;
        for (s, chunk) in driven.chunks(SHARD).enumerate() {
            let labels = labels_dir.join(format!("labels-{s:05}.json"));
            if writer.shard_done(s) && labels.is_file() {
                let shard: LabelShard = read_json(&labels)?;
                tally.add(&shard.tally);
                written += shard.episodes.len();
                progress.advance(chunk.len() as u64);
                continue;
            }
            let walked = chunk
                .par_iter()
                .map(|&k| {
                    let out = self.walk_episode(round, k, model);
                    progress.advance(1);
                    out
                })
                .collect::<Result<Vec<_>, EpisodeError>>()?;
            let mut shard = LabelShard::default();
            let mut entries = Vec::new();
            for w in walked {
                shard.tally.add(&w.tally);
                if let Some((episode, stack)) = w.walked {
                    entries.push((entry_name(&episode.key, 0), stack));
                    shard.episodes.push(episode);
                }
            }
            // The labels first: a shard is done only when its features are written after them.
            write_json(&labels, &shard)?;
            writer.write_shard(s, entries)?;
            tally.add(&shard.tally);
            written += shard.episodes.len();
        }
        Ok((written, tally))
    }

    /// Walks every GotoLocation of episode `k` with `model` (see the module's documentation).
    fn walk_episode(
        &self,
        round: usize,
        k: usize,
        model: &NavModel,
    ) -> Result<Walked, EpisodeError> {
        let key = self.source.key(k);
        let nothing = Walked {
            walked: None,
            tally: RoundTally {
                empty: 1,
                ..RoundTally::default()
            },
        };
        let (cases, labelled, _) = match goto_cases(self.source, k, self.reading) {
            Ok(c) => c,
            // An episode the replicas cannot walk is counted, as the evaluations count it.
            Err(WalkError::Episode(_)) => return Ok(nothing),
            Err(WalkError::Visit(never)) => match never {},
        };
        let Some((episode, _)) = labelled else {
            return Ok(nothing);
        };
        let mut rng = SeededRng::derive(
            self.config.seed ^ fnv1a_64(key.as_bytes()),
            0x6461_6700 + round as u64,
        );
        let annotation = rng.below(episode.annotations.len());
        let mut nav = LearnedNavigator::new(model.clone());
        nav.reset(&episode.annotations[annotation], &episode.objects)?;
        let mut walk = EpisodeWalk {
            rows: Vec::new(),
            steps: Vec::new(),
            tally: RoundTally::default(),
        };
        let beta = self.config.beta_of(round);
        for case in &cases {
            let invocation = format!("{key}#{}#dagger{round}", case.subgoal);
            let finished = case.prefix_failure.is_none()
                && walk.goto(case, &invocation, &mut nav, &mut rng, beta, self)?;
            if !finished {
                walk.tally.truncated += 1;
                break;
            }
            walk.tally.gotos += 1;
        }
        if walk.steps.is_empty() {
            walk.tally.empty += 1;
            return Ok(Walked {
                walked: None,
                tally: walk.tally,
            });
        }
        let stacked = Tensor::stack(&walk.rows, 0).and_then(|stack| {
            let (s, v, c, cells) = stack.dims4()?;
            let side = (cells as f64).sqrt().round() as usize;
            stack.reshape((s, v, c, side, side))
        });
        let stack = stacked.map_err(hacr_master_policy::NavError::from)?;
        let labelled = DaggerEpisode {
            key: format!("{key}{KEY_MARK}{round}"),
            states: walk.rows.len(),
            subgoals: episode.subgoals,
            steps: walk.steps,
            objects: episode.objects,
            annotations: episode.annotations,
        };
        Ok(Walked {
            walked: Some((labelled, stack)),
            tally: walk.tally,
        })
    }
}

/// One shard's labels.
#[derive(Debug, Default, Serialize, Deserialize)]
struct LabelShard {
    episodes: Vec<DaggerEpisode>,
    tally: RoundTally,
}

/// The DAgger episodes a finished round wrote.
fn read_labels(here: &Path) -> Result<Vec<DaggerEpisode>, EpisodeError> {
    let dir = here.join("labels");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| EpisodeError::Write {
            path: dir.clone(),
            message: format!("reading: {e}"),
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let shard: LabelShard = read_json(&f)?;
        out.extend(shard.episodes);
    }
    Ok(out)
}

/// The states and labels of one episode's walks so far.
struct EpisodeWalk {
    /// Each state's (5, C, K) views.
    rows: Vec<Tensor>,
    steps: Vec<NavStep>,
    tally: RoundTally,
}

impl EpisodeWalk {
    /// Walks GotoLocation `case` (see the module's documentation); `false` when it cannot be
    /// finished, its states then dropped.
    fn goto(
        &mut self,
        case: &GotoCase,
        invocation: &str,
        nav: &mut LearnedNavigator,
        rng: &mut SeededRng,
        beta: f64,
        context: &RoundContext<'_>,
    ) -> Result<bool, EpisodeError> {
        let bad = |what: &str, e: &dyn std::fmt::Display| {
            EpisodeError::Invalid(format!("DAgger {invocation}: {what}: {e}"))
        };
        let mut lem =
            loop_detector(context.eval, invocation).map_err(|e| bad("loop escape", &e))?;
        let expert = expert_poses(case);
        let mut walk = GotoWalk::new(case, context.eval);
        let (rows, steps) = (self.rows.len(), self.steps.len());
        let mut tally = RoundTally::default();
        let max_steps = context.config.max_steps;
        let finished = loop {
            let (views, ego) =
                observe(&walk.world, context.encoder).map_err(|(w, e)| bad(w, &e))?;
            let decision = nav.act(&views)?;
            let goal = context.config.goal;
            let Some(teacher) = teacher_action(&walk.world, case, goal, decision.action) else {
                break false;
            };
            let drives = walk.steps < max_steps && rng.unit_f64() >= beta;
            let executed = match (drives, decision.action) {
                (false, _) | (true, NavAction::Manipulate) => teacher,
                (true, _) => walk.choose(&decision, &ego, lem.as_mut()),
            };
            tally.states += 1;
            // The master's MANIPULATE away from the goal runs the teacher's action instead.
            let overruled =
                decision.action == NavAction::Manipulate && teacher != NavAction::Manipulate;
            tally.master_chose += usize::from(drives && !overruled);
            tally.disagreed += usize::from(decision.action != teacher);
            tally.off_expert += usize::from(!expert.contains(&walk.world.agent.pose));
            self.steps.push(NavStep {
                state: self.rows.len(),
                action: teacher,
                subtask: case.subtask,
                subgoal: case.subgoal,
                executed: (executed != teacher).then_some(executed),
            });
            self.rows.push(views);
            nav.executed(executed);
            let NavAction::Move(low) = executed else {
                nav.next_subtask();
                break true;
            };
            walk.steps += 1;
            if walk.world.step(&Action::plain(low)).is_err() {
                walk.failures += 1;
            }
            walk.previous_ego = Some(ego);
            walk.previous_action = Some(executed);
            if walk.failures >= context.eval.max_failures || walk.steps >= max_steps + 200 {
                break false;
            }
        };
        if finished {
            self.tally.add(&tally);
        } else {
            self.rows.truncate(rows);
            self.steps.truncate(steps);
        }
        Ok(finished)
    }
}

/// The teacher's action in `world` for GotoLocation `case` and `goal`, the master having
/// proposed `proposal`: MANIPULATE on the goal; else the proposal when it is the first action of
/// some shortest path to the goal (a path is rarely the only one, and the master is not taught
/// one tie-break over another), else the first action of the planner's shortest path; `None`
/// when no path is found.
pub(crate) fn teacher_action(
    world: &hacr_sim::World,
    case: &GotoCase,
    goal: DaggerGoal,
    proposal: NavAction,
) -> Option<NavAction> {
    let mut scratch = world.clone();
    let from = world.agent.pose;
    let path = path_to_goal(world, &mut scratch, from, case, goal, 400)?;
    let Some(&first) = path.first() else {
        return Some(NavAction::Manipulate);
    };
    if let NavAction::Move(a) = proposal {
        let next = from.after(a);
        let legal = match a {
            LowAction::MoveAhead => world.grid.is_free(next.gx, next.gz),
            LowAction::LookUp | LowAction::LookDown => {
                (HORIZON_RANGE.0..=HORIZON_RANGE.1).contains(&next.horizon)
            }
            _ => true,
        };
        let mut shorter = || {
            path_to_goal(world, &mut scratch, next, case, goal, path.len() - 1)
                .is_some_and(|p| p.len() == path.len() - 1)
        };
        if a != first && legal && shorter() {
            return Some(proposal);
        }
    }
    Some(NavAction::Move(first))
}

/// A shortest path from `from` to `goal` of `case` in `world`, at most `limit` actions;
/// `scratch`, a copy of `world`, has its agent moved to each pose visibility is asked of.
fn path_to_goal(
    world: &hacr_sim::World,
    scratch: &mut hacr_sim::World,
    from: Pose,
    case: &GotoCase,
    goal: DaggerGoal,
    limit: usize,
) -> Option<Vec<LowAction>> {
    match (goal, case.target) {
        (DaggerGoal::Interactable, Some(target)) => shortest_path_to(
            world,
            from,
            |pose| {
                scratch.agent.pose = pose;
                is_visible(scratch, target)
            },
            limit,
        ),
        _ => shortest_path(world, from, case.goal, limit),
    }
}

/// The poses the expert's walk of `case` stands on.
fn expert_poses(case: &GotoCase) -> HashSet<Pose> {
    let mut world = case.start.clone();
    let mut poses = HashSet::from([world.agent.pose]);
    for &a in &case.expert {
        let _ = world.step(&Action::plain(a));
        poses.insert(world.agent.pose);
    }
    poses
}

/// Copies the master of `round` (its `master/` folder) to `dir/master`, through a temporary
/// folder renamed into place.
fn publish_master(round: &Path, dir: &Path) -> Result<(), EpisodeError> {
    let from = round.join(NAV_COMPONENT);
    let to = dir.join(NAV_COMPONENT);
    let tmp = dir.join(format!("{NAV_COMPONENT}.tmp"));
    let io = |path: &Path, e: std::io::Error| EpisodeError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    for entry in std::fs::read_dir(&from).map_err(|e| io(&from, e))? {
        let path = entry.map_err(|e| io(&from, e))?.path();
        if let Some(name) = path.file_name() {
            std::fs::copy(&path, tmp.join(name)).map_err(|e| io(&path, e))?;
        }
    }
    if to.exists() {
        std::fs::remove_dir_all(&to).map_err(|e| io(&to, e))?;
    }
    std::fs::rename(&tmp, &to).map_err(|e| io(&to, e))
}

/// The aggregate's features: a DAgger episode's from its round's cache, the others from the
/// expert's features.
struct DaggerFeatures<'a> {
    expert: &'a dyn StateFeatures,
    rounds: BTreeMap<usize, FeatureCache>,
}

impl<'a> DaggerFeatures<'a> {
    /// The caches of rounds 1 to `round` in `dir` beside `expert`.
    fn open(
        dir: &Path,
        round: usize,
        expert: &'a dyn StateFeatures,
    ) -> Result<DaggerFeatures<'a>, EpisodeError> {
        let rounds = (1..=round)
            .map(|r| Ok((r, FeatureCache::open(&round_dir(dir, r).join("features"))?)))
            .collect::<Result<_, EpisodeError>>()?;
        Ok(DaggerFeatures { expert, rounds })
    }
}

impl StateFeatures for DaggerFeatures<'_> {
    fn load(&self, key: &str, copy: usize) -> Result<Tensor, hacr_master_policy::NavError> {
        let round = key
            .rsplit_once(KEY_MARK)
            .and_then(|(_, r)| r.parse::<usize>().ok());
        match round.and_then(|r| self.rounds.get(&r)) {
            // A walk's states have no shuffled copy.
            Some(cache) => StateFeatures::load(cache, key, 0),
            None => self.expert.load(key, copy),
        }
    }

    fn copies(&self) -> usize {
        self.expert.copies()
    }

    fn channels(&self) -> usize {
        self.expert.channels()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy_jobs::EncoderRecord;
    use hacr_language::Vocab;
    use hacr_master_policy::{NavConfig, NavSizes};
    use hacr_sim::navigation_distance;

    /// Episode `k`'s walks by an untrained master of round 1, with its GotoLocations.
    fn walked(source: &Source, k: usize, beta: f64, goal: DaggerGoal) -> (Walked, Vec<GotoCase>) {
        let encoder = EncoderRecord::Untrained { seed: 1 }.open().unwrap();
        let (cases, labelled, _) = goto_cases(source, k, Reading::Subtasks).unwrap();
        let (episode, _) = labelled.unwrap();
        let vocab = Vocab::build(episode.annotations.iter().flatten().map(String::as_str), 1);
        let config = NavConfig::new(
            NavPreset::Paper,
            NavSizes::TINY,
            vocab.len(),
            encoder.channels(),
        );
        let model = NavModel::untrained(&config, vocab, 3).unwrap();
        let dagger = DaggerConfig {
            beta,
            max_steps: 15,
            goal,
            ..DaggerConfig::default()
        };
        let eval = NavEvalConfig::default();
        let dir = std::path::PathBuf::new();
        let context = RoundContext {
            source,
            run: &dir,
            dir: &dir,
            encoder: &encoder,
            reading: Reading::Subtasks,
            config: &dagger,
            eval: &eval,
        };
        (context.walk_episode(1, k, &model).unwrap(), cases)
    }

    #[test]
    fn every_state_is_labelled_with_the_planners_action_and_the_walks_leave_the_experts_poses() {
        let source = Source::procedural(1);
        let mut off_expert = 0;
        for k in 0..3 {
            let (w, cases) = walked(&source, k, 0.3, DaggerGoal::ExpertPose);
            let (episode, stack) = w.walked.expect("a walked episode");
            assert_eq!(episode.states, stack.dims()[0]);
            off_expert += w.tally.off_expert;
            // Replaying the actions that ran from each GotoLocation's start visits the states in
            // order; at each, the label is the first action of a shortest path to the goal
            // (MANIPULATE on it), and every GotoLocation ends with MANIPULATE on its goal.
            let mut steps = episode.steps.iter().peekable();
            for case in cases.iter().take(w.tally.gotos) {
                let mut world = case.start.clone();
                let mut last = None;
                while let Some(step) = steps.next_if(|s| s.subgoal == case.subgoal) {
                    // On the goal MANIPULATE; elsewhere an action one step nearer to it.
                    let d = navigation_distance(&world, world.agent.pose, case.goal, 400).unwrap();
                    let what = format!("{} subgoal {}", episode.key, case.subgoal);
                    match step.action {
                        NavAction::Manipulate => assert_eq!(d, 0, "{what}"),
                        NavAction::Move(a) => {
                            let next = world.agent.pose.after(a);
                            let nearer = navigation_distance(&world, next, case.goal, 400);
                            assert_eq!(nearer, Some(d - 1), "{what}");
                        }
                        NavAction::Stop => panic!("{what}: no STOP label"),
                    }
                    if let NavAction::Move(a) = step.executed.unwrap_or(step.action) {
                        let _ = world.step(&Action::plain(a));
                    }
                    last = Some(*step);
                }
                let last = last.expect("a walked GotoLocation has states");
                assert_eq!(last.action, NavAction::Manipulate);
                assert_eq!(world.agent.pose, case.goal);
            }
            assert!(steps.next().is_none());
        }
        assert!(
            off_expert > 0,
            "an untrained master strays from the expert's path"
        );
        // With the teacher always driving, the walk is the planner's own: no disagreement is
        // executed.
        let (w, _) = walked(&source, 0, 1.0, DaggerGoal::ExpertPose);
        assert_eq!(w.tally.master_chose, 0);
        let (episode, _) = w.walked.expect("a walked episode");
        assert!(episode.steps.iter().all(|s| s.executed.is_none()));
    }

    #[test]
    fn the_interactable_goal_manipulates_exactly_where_the_target_is_visible() {
        let source = Source::procedural(1);
        let mut manipulates = 0;
        for k in 0..3 {
            let (w, cases) = walked(&source, k, 0.3, DaggerGoal::Interactable);
            let (episode, _) = w.walked.expect("a walked episode");
            let mut steps = episode.steps.iter().peekable();
            for case in cases.iter().take(w.tally.gotos) {
                let mut world = case.start.clone();
                while let Some(step) = steps.next_if(|s| s.subgoal == case.subgoal) {
                    if let Some(target) = case.target {
                        let visible = is_visible(&world, target);
                        assert_eq!(
                            step.action == NavAction::Manipulate,
                            visible,
                            "{}",
                            episode.key
                        );
                    }
                    manipulates += usize::from(step.action == NavAction::Manipulate);
                    if let NavAction::Move(a) = step.executed.unwrap_or(step.action) {
                        let _ = world.step(&Action::plain(a));
                    }
                }
            }
        }
        assert!(manipulates > 0);
    }
}
