//! The whole agent without a download: every level trained small on procedural episodes of one
//! series (the PCC and OEM on their template language, the encoder, the masker, the master and
//! the seven interaction policies on the expert planner's runs), then the agent run closed-loop
//! on the episodes of another series and scored as [`run_eval`] scores a split.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hacr_alfred::Reading;
use serde::Serialize;
use serde_json::json;

use hacr_episodes::nav_jobs::{train_master, MasterTraining};
use hacr_episodes::policy_jobs::{train_subgoals, EncoderRecord, SubgoalTraining};
use hacr_episodes::{Progress, Source};
use hacr_interaction_policies::{PolicyKind, PolicyTrainConfig, Sizes};
use hacr_mask_rcnn_adapter::{AnyMasker, OracleMasker};
use hacr_master_policy::{NavPreset, NavSizes, NavTrainConfig, ObjectSource, Views};
use hacr_types::{percent, Table};

use crate::{
    AgentData, AgentRecipe, DaggerStage, EncoderStage, GateStage, LanguagePreset, LevelStage,
    MaskerStage, PoliciesStage,
};
use hacr_orchestrator::{
    episodes_file, eval_items, load_levels, meta_file, run_calibration, run_eval,
    write_episode_gif, write_plots, AgentConfig, EvalJob, EvalOutcome, LevelRuns,
    OrchestratorError, Preset,
};

/// How big the quickstart is: episodes and epochs per level.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuickstartConfig {
    /// The procedural series every level learns from; the agent is scored on series
    /// `series + 1000`.
    pub series: u64,
    /// Seeds every level's training (weights, order, augmentation) and the agent's random
    /// streams.
    pub seed: u64,
    /// Procedural episodes whose template language the PCC and OEM learn from.
    pub language_episodes: usize,
    /// Epochs of the PCC and the OEM.
    pub language_epochs: usize,
    /// Procedural episodes whose frames pre-train the encoder, and its epochs.
    pub encoder_episodes: usize,
    /// Epochs of the encoder.
    pub encoder_epochs: usize,
    /// Procedural episodes whose interaction frames train the segmenter (another as many fit
    /// its region classifier), and its epochs.
    pub masker_episodes: usize,
    /// Epochs of the segmenter (the region classifier gets four times as many: it is cheap);
    /// 0 trains no masker (an agent scored with the simulator's instances only).
    pub masker_epochs: usize,
    /// The masker also trains on the frame of every this-many-th navigation state (0: the
    /// interactions' frames alone).
    pub masker_navigation_every: usize,
    /// Procedural episodes of the training series the agent with its own masker runs on, every
    /// gate passing, whose gate events choose the learned masker's threshold (train-agent's
    /// gate stage); 0: the preset's threshold.
    pub gate_episodes: usize,
    /// Procedural episodes the master imitates.
    pub master_episodes: usize,
    /// Epochs of the master.
    pub master_epochs: usize,
    /// The master's layer sizes.
    pub master_sizes: NavSizes,
    /// Procedural episodes whose interaction runs train the seven policies.
    pub policy_episodes: usize,
    /// Epochs of the policies.
    pub policy_epochs: usize,
    /// The policies' layer sizes.
    pub policy_sizes: Sizes,
    /// The policies' class heads read the object in hand (`train-subgoal --memory`).
    pub policy_memory: bool,
    /// The policies' class heads read the plan's object (`train-subgoal --plan-object`).
    pub policy_plan_object: bool,
    /// A run from a perturbed start beside each expert run; the policies move and look too
    /// (`train-subgoal --perturbed`).
    pub policy_perturbed: bool,
    /// Procedural episodes whose whole expert runs train the flat baseline (the paper's Table
    /// 2b; the policies' sizes), and its epochs; 0 epochs trains no flat baseline.
    pub flat_episodes: usize,
    /// Epochs of the flat baseline.
    pub flat_epochs: usize,
    /// Procedural episodes of series `series + 1000` the agent is scored on (each with its three
    /// annotations).
    pub eval_episodes: usize,
    /// Episodes run at once.
    pub workers: usize,
    /// Threads recorded in the manifests.
    pub threads: usize,
    /// Continue each level's training where an earlier quickstart in the same folder stopped,
    /// and the evaluation from its episodes file.
    pub resume: bool,
}

impl QuickstartConfig {
    /// The README's first command: about ten minutes of training and evaluation on 2 cores.
    pub fn standard() -> QuickstartConfig {
        QuickstartConfig {
            series: 1,
            seed: 1,
            language_episodes: 400,
            language_epochs: 3,
            encoder_episodes: 300,
            encoder_epochs: 4,
            masker_episodes: 200,
            masker_epochs: 4,
            // Every 8th navigation frame too (issue 38): with the gate chosen on the training
            // series, 14.17% SR against 10.83% for the learned masker (docs/results/agent.md).
            masker_navigation_every: 8,
            gate_episodes: 0,
            master_episodes: 400,
            master_epochs: 8,
            master_sizes: NavSizes::SMALL,
            policy_episodes: 500,
            policy_epochs: 3,
            policy_sizes: Sizes::SMALL,
            policy_memory: true,
            policy_plan_object: false,
            policy_perturbed: false,
            flat_episodes: 400,
            flat_epochs: 3,
            eval_episodes: 40,
            workers: 2,
            threads: 2,
            resume: false,
        }
    }

    /// The same path at a size a test runs in well under a minute.
    pub fn tiny() -> QuickstartConfig {
        QuickstartConfig {
            language_episodes: 30,
            language_epochs: 1,
            encoder_episodes: 6,
            encoder_epochs: 1,
            masker_episodes: 6,
            masker_epochs: 1,
            master_episodes: 8,
            master_epochs: 1,
            master_sizes: NavSizes::TINY,
            policy_episodes: 40,
            policy_epochs: 1,
            policy_sizes: Sizes::TINY,
            flat_episodes: 8,
            flat_epochs: 1,
            eval_episodes: 3,
            ..QuickstartConfig::standard()
        }
    }

    /// The [`tiny`](QuickstartConfig::tiny) sizes with `tiny`, else the
    /// [`standard`](QuickstartConfig::standard) ones, scoring `eval_episodes` (default: the
    /// sizes' own) with `workers` episodes at once on `threads` threads.
    pub fn sized(
        tiny: bool,
        eval_episodes: Option<usize>,
        workers: usize,
        threads: usize,
    ) -> QuickstartConfig {
        let base = match tiny {
            true => QuickstartConfig::tiny(),
            false => QuickstartConfig::standard(),
        };
        QuickstartConfig {
            eval_episodes: eval_episodes.unwrap_or(base.eval_episodes),
            workers,
            threads,
            ..base
        }
    }

    /// The procedural series the agent is scored on.
    pub fn eval_series(&self) -> u64 {
        self.series + 1000
    }
}

/// One level trained: how long it took and its last figure on what it learned from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelTrained {
    /// The level (`pcc`, `oem`, `encoder`, `masker`, `master`, `policies`).
    pub level: String,
    /// What it learned from.
    pub data: String,
    /// Seconds of wall time, walking and rendering included.
    pub seconds: f64,
    /// Its figure, in words (a held-out accuracy, or the last epoch's training accuracy).
    pub figure: String,
}

/// What the quickstart did.
#[derive(Debug)]
pub struct QuickstartReport {
    /// The run folder holding every level and `eval-procedural/`.
    pub run: PathBuf,
    /// The levels, in training order.
    pub levels: Vec<LevelTrained>,
    /// The closed-loop evaluation with the simulator's instances as masks (ALFRED's choice
    /// rule, `--masker oracle`: issue 27's headline setting), in `RUN/eval-procedural`.
    pub outcome: EvalOutcome,
    /// The same with the learned masker, in `RUN/eval-procedural-learned-masker`.
    pub learned_masker: EvalOutcome,
    /// The flat baseline on the same episodes with the simulator's instances, in
    /// `RUN/eval-procedural-flat` (`None` when none was trained).
    pub flat: Option<EvalOutcome>,
    /// Seconds the two evaluations took.
    pub eval_s: f64,
    /// The charts of the first evaluation.
    pub charts: Vec<PathBuf>,
    /// One episode drawn as an animated GIF (the first success, else the first failure).
    pub gif: Option<PathBuf>,
}

impl QuickstartReport {
    /// The levels' table: level, data, seconds, figure.
    pub fn levels_table(&self) -> Table {
        let mut table = Table::new(&["level", "trained on", "seconds", "figure"]);
        for l in &self.levels {
            table.row(vec![
                l.level.clone(),
                l.data.clone(),
                format!("{:.1}", l.seconds),
                l.figure.clone(),
            ]);
        }
        table
    }

    /// Everything as JSON: the levels, the evaluation's report and where the files are.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "run": self.run,
            "levels": self.levels,
            "eval": self.outcome.report.to_json(),
            "eval_learned_masker": self.learned_masker.report.to_json(),
            "eval_flat": self.flat.as_ref().map(|f| f.report.to_json()),
            "eval_s": self.eval_s,
            "charts": self.charts,
            "gif": self.gif,
        })
    }
}

fn level_error(path: &Path, what: &str, e: impl std::fmt::Display) -> OrchestratorError {
    OrchestratorError::Level {
        path: path.to_path_buf(),
        message: format!("{what}: {e}"),
    }
}

/// What the master of a quickstart agent is trained with, reading `encoder`.
pub fn master_training(config: &QuickstartConfig, encoder: EncoderRecord) -> MasterTraining {
    let source = Source::procedural(config.series);
    MasterTraining {
        preset: NavPreset::Paper,
        views: Views::Panoramic,
        reading: Reading::Subtasks,
        sizes: config.master_sizes,
        train: NavTrainConfig {
            epochs: config.master_epochs,
            seed: config.seed,
            object_source: ObjectSource::Gt,
            ..NavTrainConfig::default()
        },
        episodes: source.first(Some(config.master_episodes), 0),
        excluded_scenes: Vec::new(),
        encoder,
        features: None,
        copies: 1,
        oem: None,
        resume: config.resume,
        snapshots: None,
        dagger: None,
    }
}

/// What the seven interaction policies of a quickstart agent are trained with.
pub fn policy_training(config: &QuickstartConfig, encoder: EncoderRecord) -> SubgoalTraining {
    let source = Source::procedural(config.series);
    SubgoalTraining {
        kinds: PolicyKind::seven(),
        preset: hacr_interaction_policies::Preset::Paper,
        sizes: config.policy_sizes,
        train: PolicyTrainConfig {
            epochs: config.policy_epochs,
            seed: config.seed,
            ..PolicyTrainConfig::default()
        },
        episodes: source.first(Some(config.policy_episodes), 0),
        copies: 2,
        encoder,
        reading: Reading::Subtasks,
        memory: config.policy_memory,
        plan_object: config.policy_plan_object,
        perturbed: config.policy_perturbed,
        resume: config.resume,
        snapshots: None,
    }
}

/// What the flat baseline of a quickstart agent is trained with: the policies' preset, sizes
/// and augmentation on whole expert episodes.
pub fn flat_training(config: &QuickstartConfig, encoder: EncoderRecord) -> SubgoalTraining {
    let source = Source::procedural(config.series);
    SubgoalTraining {
        kinds: vec![PolicyKind::Flat],
        train: PolicyTrainConfig {
            epochs: config.flat_epochs,
            seed: config.seed,
            ..PolicyTrainConfig::default()
        },
        episodes: source.first(Some(config.flat_episodes), 0),
        // The baseline as the paper has it: no memory, the expert's runs only.
        memory: false,
        plan_object: false,
        perturbed: false,
        ..policy_training(config, encoder)
    }
}

/// The flat baseline, reading `encoder`, trained into `run/subgoal-flat`, and its figure.
pub fn train_flat_level(
    run: &Path,
    config: &QuickstartConfig,
    encoder: EncoderRecord,
    progress: &dyn Progress,
) -> Result<LevelTrained, OrchestratorError> {
    let started = Instant::now();
    let options = flat_training(config, encoder);
    let trained = train_subgoals(&Source::procedural(config.series), run, &options, progress)?;
    let last = trained.trained.first().and_then(|t| t.epochs.last());
    Ok(LevelTrained {
        level: "flat baseline".into(),
        data: format!(
            "{} whole expert runs of {} episodes",
            trained.runs,
            options.episodes.len()
        ),
        seconds: started.elapsed().as_secs_f64(),
        figure: last.map_or(String::new(), |e| {
            format!(
                "training action accuracy {}, class accuracy {}",
                percent(e.action_accuracy),
                percent(e.class_accuracy)
            )
        }),
    })
}

/// The master trained into `run/master` as `options` say, and its figure.
pub fn train_master_level(
    run: &Path,
    config: &QuickstartConfig,
    options: &MasterTraining,
    progress: &dyn Progress,
) -> Result<LevelTrained, OrchestratorError> {
    let started = Instant::now();
    let master = train_master(&Source::procedural(config.series), run, options, progress)?;
    Ok(LevelTrained {
        level: "master".into(),
        data: format!(
            "{} navigation steps of {} episodes",
            master.steps, master.episodes
        ),
        seconds: started.elapsed().as_secs_f64(),
        figure: master.epochs.last().map_or(String::new(), |e| {
            format!(
                "training action accuracy {}, MANIPULATE recall {}",
                percent(e.action_accuracy),
                percent(e.manipulate_recall)
            )
        }),
    })
}

/// The interaction policies trained into `run/subgoal-*` as `options` say, and their figure.
pub fn train_policy_level(
    run: &Path,
    config: &QuickstartConfig,
    options: &SubgoalTraining,
    progress: &dyn Progress,
) -> Result<LevelTrained, OrchestratorError> {
    let started = Instant::now();
    let policies = train_subgoals(&Source::procedural(config.series), run, options, progress)?;
    let accuracy: Vec<f64> = policies
        .trained
        .iter()
        .filter_map(|t| t.epochs.last().map(|e| e.action_accuracy))
        .collect();
    Ok(LevelTrained {
        level: "policies".into(),
        data: format!(
            "{} runs of {} episodes, {} policies",
            policies.trained.iter().map(|t| t.samples).sum::<usize>(),
            options.episodes.len(),
            policies.trained.len()
        ),
        seconds: started.elapsed().as_secs_f64(),
        figure: format!(
            "mean training action accuracy {}",
            percent(accuracy.iter().sum::<f64>() / accuracy.len().max(1) as f64)
        ),
    })
}

impl QuickstartConfig {
    /// The stages of [`train_agent`](crate::train_agent) this configuration asks for, the
    /// flat baseline among them when `flat` and it has epochs.
    pub fn recipe(&self, flat: bool) -> AgentRecipe {
        let recipe = AgentRecipe {
            seed: self.seed,
            threads: self.threads,
            excluded_scenes: Vec::new(),
            language_preset: LanguagePreset::Fast,
            language_epochs: self.language_epochs,
            encoder: EncoderStage {
                trajectories: self.encoder_episodes,
                procedural: 0,
                every: 2,
                held_out: (self.encoder_episodes / 4).max(2),
                epochs: self.encoder_epochs,
            },
            masker: MaskerStage {
                trajectories: self.masker_episodes,
                epochs: self.masker_epochs,
                region_trajectories: self.masker_episodes,
                region_epochs: 4 * self.masker_epochs,
                navigation_every: self.masker_navigation_every,
            },
            master: LevelStage {
                trajectories: self.master_episodes,
                epochs: self.master_epochs,
                sizes: self.master_sizes,
                copies: 1,
            },
            dagger: DaggerStage::off(),
            policies: PoliciesStage {
                memory: self.policy_memory,
                plan_object: self.policy_plan_object,
                perturbed: self.policy_perturbed,
                ..PoliciesStage::plain(LevelStage {
                    trajectories: self.policy_episodes,
                    epochs: self.policy_epochs,
                    sizes: self.policy_sizes,
                    copies: 2,
                })
            },
            gate: GateStage {
                trajectories: self.gate_episodes,
            },
            flat: None,
            resume: self.resume,
        };
        if flat && self.flat_epochs > 0 {
            recipe.with_flat(self.flat_episodes, self.flat_epochs)
        } else {
            recipe
        }
    }

    /// The data every level learns from: the procedural series and its language.
    pub fn data(&self) -> AgentData {
        AgentData::Procedural {
            series: self.series,
            language_episodes: self.language_episodes,
        }
    }
}

/// Trains every level of the agent into `run` as `config` says, through the stages of
/// [`train_levels`](crate::train_levels) on the procedural series (the PCC and OEM on its
/// template language, then the encoder, the masker, the master and the seven policies), and
/// the flat baseline into `run/flat` when `flat`.
pub fn train_agent(
    run: &Path,
    config: &QuickstartConfig,
    flat: bool,
    progress: &dyn Progress,
) -> Result<Vec<LevelTrained>, OrchestratorError> {
    let report =
        crate::train_agent::train_agent(run, &config.data(), &config.recipe(flat), progress)?;
    Ok(report
        .stages
        .into_iter()
        .map(|s| LevelTrained {
            level: if s.stage == "flat" {
                "flat baseline".into()
            } else {
                s.stage
            },
            data: s.data,
            seconds: s.seconds,
            figure: s.figure,
        })
        .collect())
}

/// The agent of `runs` (with the learned masker of `masker_run`, else the simulator's instances
/// under ALFRED's choice rule) scored closed-loop as
/// `agent` says on the evaluation series of `config`, into `dir/episodes.jsonl` (resumed with
/// `config.resume`, else replaced); returns the outcome and its seconds.
pub fn evaluate_agent(
    runs: &LevelRuns,
    masker_run: Option<&Path>,
    agent: &AgentConfig,
    config: &QuickstartConfig,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<(EvalOutcome, f64), OrchestratorError> {
    let started = Instant::now();
    let eval_source = Source::procedural(config.eval_series());
    let masker = match masker_run {
        Some(run) => AnyMasker::learned(run).map_err(|e| level_error(run, "the masker", e))?,
        None => AnyMasker::Oracle(OracleMasker),
    };
    let levels = load_levels(runs, Some(masker), agent)?;
    let items = eval_items(
        &eval_source,
        &eval_source.first(Some(config.eval_episodes), 0),
        None,
    )?;
    let file = episodes_file(dir, None);
    if !config.resume {
        // A fresh quickstart replaces the episodes of an earlier one in the same folder.
        for old in [file.clone(), meta_file(&file)] {
            if old.exists() {
                std::fs::remove_file(&old).map_err(|e| OrchestratorError::Episodes {
                    path: old.clone(),
                    message: format!("removing an earlier quickstart's episodes: {e}"),
                })?;
            }
        }
    }
    let job = EvalJob {
        source: &eval_source,
        expected: items.len(),
        items,
        levels: &levels,
        config: agent,
        episodes_file: file,
        resume: config.resume,
        workers: config.workers,
    };
    let outcome = run_eval(&job, progress)?;
    Ok((outcome, started.elapsed().as_secs_f64()))
}

/// The agent the quickstart scores: the `paper` preset with the configuration's seed.
pub fn quickstart_agent(config: &QuickstartConfig) -> AgentConfig {
    AgentConfig {
        seed: config.seed,
        ..AgentConfig::preset(Preset::Paper)
    }
}

/// Trains every level into `run` as `config` says ([`train_agent`]) and the flat baseline into
/// `run/flat`, and evaluates the whole agent closed-loop on procedural episodes of another
/// series, once with the simulator's instances as masks (ALFRED's choice rule) and once with
/// the learned masker, and the flat baseline with the simulator's instances.
pub fn quickstart(
    run: &Path,
    config: &QuickstartConfig,
    progress: &dyn Progress,
) -> Result<QuickstartReport, OrchestratorError> {
    let levels = train_agent(run, config, true, progress)?;
    let flat_run = run.join("flat");
    let dir = run.join("eval-procedural");
    let eval_source = Source::procedural(config.eval_series());
    let agent = quickstart_agent(config);
    let runs = LevelRuns::all_in(run);
    let (outcome, oracle_s) = evaluate_agent(&runs, None, &agent, config, &dir, progress)?;
    // The learned masker's gate at the threshold the run's own gate events chose, if any.
    let (calibration, _) = run_calibration(run, &eval_source.name())?;
    let learned_agent = AgentConfig {
        gate_min_score: calibration.map_or(agent.gate_min_score, |c| c.threshold),
        ..agent.clone()
    };
    let (learned_masker, learned_s) = evaluate_agent(
        &runs,
        Some(run),
        &learned_agent,
        config,
        &run.join("eval-procedural-learned-masker"),
        progress,
    )?;
    let mut eval_s = oracle_s + learned_s;
    let flat = if config.flat_epochs > 0 {
        let runs = LevelRuns {
            flat: Some(flat_run),
            ..LevelRuns::default()
        };
        let agent = AgentConfig {
            flat: true,
            ..agent.clone()
        };
        let dir = run.join("eval-procedural-flat");
        let (outcome, flat_s) = evaluate_agent(&runs, None, &agent, config, &dir, progress)?;
        eval_s += flat_s;
        Some(outcome)
    } else {
        None
    };
    let charts = write_plots(&dir, &outcome.report, &outcome.records)?;
    let gif = match outcome.chosen(&[])?.first() {
        Some(record) => {
            let path = dir.join(format!("{}-{}.gif", record.task_id, record.annotation));
            write_episode_gif(&eval_source, record, &path, 250)?;
            Some(path)
        }
        None => None,
    };
    Ok(QuickstartReport {
        run: run.to_path_buf(),
        levels,
        outcome,
        learned_masker,
        flat,
        eval_s,
        charts,
        gif,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_keep_their_evaluation_unless_told() {
        let tiny = QuickstartConfig::sized(true, None, 3, 5);
        assert_eq!(tiny.eval_episodes, QuickstartConfig::tiny().eval_episodes);
        assert_eq!((tiny.workers, tiny.threads), (3, 5));
        assert_eq!(tiny.master_sizes, NavSizes::TINY);
        let standard = QuickstartConfig::sized(false, Some(7), 2, 2);
        assert_eq!(standard.eval_episodes, 7);
        assert_eq!(
            standard.master_epochs,
            QuickstartConfig::standard().master_epochs
        );
    }
}
