//! ALFRED's subgoal evaluation of GotoLocation (the ALFRED repository's
//! `models/eval/eval_subgoals.py` and `env/reward.py`, as `alfred-facts.md` §4.1 restates
//! them) for the navigation policy: the expert's prefix is replayed (and teacher-forced into
//! the navigator, so its state is the one the prefix leaves), then the navigator acts, with the
//! loop escape module and obstruction evasion (hacr-model.md §8), until MANIPULATE, 100 steps
//! or 10 failed actions. The subgoal is done when, after an action, the shortest path from the
//! agent's pose to the expert's end pose of the GotoLocation is shorter than 3 actions.

use std::collections::BTreeMap;

use candle_core::Tensor;
use hacr_alfred::Reading;
use serde::{Deserialize, Serialize};

use hacr_loop_escape::{
    episode_seed, evade_obstruction, LoopDetector, LoopEscapeConfig, Similarity,
};
use hacr_master_policy::{NavAction, NavDecision, NavEpisode, NavPreset, Navigator, Oem};
use hacr_sim::{is_visible, render, within_reach, ObjectHandle, World};
use hacr_types::{
    fnv1a_64, percent, Action, LowAction, ObjectClass, Pose, SubgoalKind, Table, FRAME_SIZE,
};
use hacr_vision::{Backbone, ChannelShuffle};

use crate::frames::encoder_views;
use crate::navigation::{label_walk, predict_objects, Labelled, Seen};
use crate::samples::each_episode;
use crate::vision::episode_stacks;
use crate::{EpisodeError, Progress, Skipped, Source, WalkError};

/// How the navigation subgoals are evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct NavEvalConfig {
    /// Navigation steps the navigator may take (ALFRED's subgoal evaluation: 100 here).
    pub max_steps: usize,
    /// Failed actions that end an invocation.
    pub max_failures: usize,
    /// The loop escape module, or `None` (`--no-lem`).
    pub lem: Option<LoopEscapeConfig>,
    /// Obstruction evasion's threshold on the ego features' L2 change (hacr-model.md §14:
    /// 1.0); `None` turns it off.
    pub obstruction_threshold: Option<f64>,
    /// Seeds the loop escape draws (one stream per invocation).
    pub seed: u64,
    /// Annotations evaluated per GotoLocation (0: all).
    pub annotations: usize,
    /// Replay the expert's own actions of each GotoLocation instead of the navigator's (then
    /// MANIPULATE): the ceiling the replicas allow.
    pub expert: bool,
    /// The subgoal monitor's gate with a perfect detector: a MANIPULATE while no object of the
    /// subtask's class is in the ego view costs a step and navigation goes on (off: every
    /// MANIPULATE ends the invocation, ALFRED's strict protocol).
    pub gate: bool,
    /// What the master reads of each annotation: the reading it was trained with
    /// ([`crate::nav_jobs::RunMaster::reading`]); the OEM reads the code's subtask texts.
    pub reading: Reading,
}

impl Default for NavEvalConfig {
    fn default() -> NavEvalConfig {
        NavEvalConfig {
            max_steps: 100,
            max_failures: 10,
            lem: Some(LoopEscapeConfig {
                similarity: Similarity::Exact,
                ..LoopEscapeConfig::default()
            }),
            obstruction_threshold: Some(1.0),
            seed: 1,
            annotations: 0,
            expert: false,
            gate: false,
            reading: Reading::Subtasks,
        }
    }
}

/// How an evaluated GotoLocation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum GotoEnd {
    /// Within reach of the expert's end pose after an action: a success.
    Reached,
    /// MANIPULATE out of reach.
    Manipulated,
    /// The step cap.
    StepCap,
    /// 10 failed actions.
    FailedActions,
}

/// One evaluated GotoLocation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GotoOutcome {
    /// The episode.
    pub key: String,
    /// The GotoLocation's index in the plan.
    pub subgoal: usize,
    /// Its subtask (rank among the plan's GotoLocations).
    pub subtask: usize,
    /// The annotation read.
    pub annotation: usize,
    /// The episode's task type.
    pub task_type: Option<String>,
    /// How it ended.
    pub end: GotoEnd,
    /// Navigation actions taken (failed ones included).
    pub steps: usize,
    /// Failed actions among them.
    pub failures: usize,
    /// The expert's actions of the GotoLocation.
    pub expert_steps: usize,
    /// At MANIPULATE (when the navigator asked for it): whether the subtask's object class was
    /// in the ego view.
    pub object_visible: Option<bool>,
    /// At MANIPULATE: whether the next interaction's target was visible (in reach).
    pub target_visible: Option<bool>,
    /// Loop detections.
    pub loops: usize,
    /// Steps obstruction evasion changed.
    pub evasions: usize,
    /// MANIPULATEs the gate turned back (with `gate`).
    pub gate_misses: usize,
}

impl GotoOutcome {
    /// Whether the GotoLocation was done.
    pub fn success(&self) -> bool {
        self.end == GotoEnd::Reached
    }

    /// ALFRED's path weight: min(1, expert length / navigator length).
    pub fn path_weight(&self) -> f64 {
        (self.expert_steps as f64 / self.steps.max(1) as f64).min(1.0)
    }
}

/// A GotoLocation counted apart (the expert's prefix failed), with the reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GotoApart {
    /// The episode.
    pub key: String,
    /// The GotoLocation.
    pub subgoal: usize,
    /// Why.
    pub reason: String,
}

/// Figures over a set of outcomes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GotoFigures {
    /// Evaluations.
    pub evals: usize,
    /// Successes.
    pub successes: usize,
    /// Success rate.
    pub sr: f64,
    /// Path-length-weighted success rate.
    pub plw_sr: f64,
    /// End reasons.
    pub ends: BTreeMap<GotoEnd, usize>,
    /// Share of MANIPULATE requests with the subtask's class in view.
    pub object_visible: Option<f64>,
    /// Share of MANIPULATE requests with the next target visible.
    pub target_visible: Option<f64>,
    /// Mean loop detections per evaluation.
    pub loops_per_eval: f64,
    /// Mean obstruction evasions per evaluation.
    pub evasions_per_eval: f64,
    /// Mean MANIPULATEs the gate turned back per evaluation.
    pub gate_misses_per_eval: f64,
}

impl GotoFigures {
    fn of<'a>(outcomes: impl Iterator<Item = &'a GotoOutcome>) -> GotoFigures {
        let mut f = GotoFigures::default();
        let (mut weighted, mut lengths) = (0.0, 0.0);
        let (mut obj, mut tgt, mut asked) = (0usize, 0usize, 0usize);
        let (mut loops, mut evasions, mut gate_misses) = (0usize, 0usize, 0usize);
        for o in outcomes {
            f.evals += 1;
            *f.ends.entry(o.end).or_default() += 1;
            lengths += o.expert_steps as f64;
            if o.success() {
                f.successes += 1;
                weighted += o.path_weight() * o.expert_steps as f64;
            }
            if let (Some(a), Some(b)) = (o.object_visible, o.target_visible) {
                asked += 1;
                obj += usize::from(a);
                tgt += usize::from(b);
            }
            loops += o.loops;
            evasions += o.evasions;
            gate_misses += o.gate_misses;
        }
        let n = f.evals.max(1) as f64;
        f.sr = f.successes as f64 / n;
        f.plw_sr = weighted / lengths.max(1.0);
        if asked > 0 {
            f.object_visible = Some(obj as f64 / asked as f64);
            f.target_visible = Some(tgt as f64 / asked as f64);
        }
        f.loops_per_eval = loops as f64 / n;
        f.evasions_per_eval = evasions as f64 / n;
        f.gate_misses_per_eval = gate_misses as f64 / n;
        f
    }
}

/// The navigation evaluation's report.
#[derive(Debug, Clone, Serialize)]
pub struct NavReport {
    /// The split (`None` for procedural episodes).
    pub split: Option<String>,
    /// All outcomes' figures.
    pub overall: GotoFigures,
    /// Per task type.
    pub per_task_type: BTreeMap<String, GotoFigures>,
    /// Every outcome.
    pub outcomes: Vec<GotoOutcome>,
    /// GotoLocations counted apart.
    pub apart: Vec<GotoApart>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

impl NavReport {
    fn new(
        split: Option<String>,
        outcomes: Vec<GotoOutcome>,
        apart: Vec<GotoApart>,
        skipped: Vec<Skipped>,
    ) -> NavReport {
        let tasks: std::collections::BTreeSet<String> = outcomes
            .iter()
            .filter_map(|o| o.task_type.clone())
            .collect();
        let per_task_type = tasks
            .into_iter()
            .map(|t| {
                let f =
                    GotoFigures::of(outcomes.iter().filter(|o| o.task_type.as_ref() == Some(&t)));
                (t, f)
            })
            .collect();
        NavReport {
            split,
            overall: GotoFigures::of(outcomes.iter()),
            per_task_type,
            outcomes,
            apart,
            skipped,
        }
    }

    /// Per task type and overall: evaluations, SR, PLW SR, ends, what MANIPULATE saw, loops.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "task type",
            "evals",
            "SR",
            "PLW SR",
            "reached / MANIPULATE out of reach / cap / failed actions",
            "class in view at MANIPULATE",
            "target visible at MANIPULATE",
            "loops per eval",
            "evasions per eval",
            "gate misses per eval",
        ]);
        let row = |name: &str, f: &GotoFigures| {
            let end = |e: GotoEnd| f.ends.get(&e).copied().unwrap_or(0).to_string();
            vec![
                name.to_string(),
                f.evals.to_string(),
                percent(f.sr),
                percent(f.plw_sr),
                [
                    GotoEnd::Reached,
                    GotoEnd::Manipulated,
                    GotoEnd::StepCap,
                    GotoEnd::FailedActions,
                ]
                .map(end)
                .join(" / "),
                f.object_visible.map_or("-".into(), percent),
                f.target_visible.map_or("-".into(), percent),
                format!("{:.2}", f.loops_per_eval),
                format!("{:.2}", f.evasions_per_eval),
                format!("{:.2}", f.gate_misses_per_eval),
            ]
        };
        for (task, f) in &self.per_task_type {
            table.row(row(task, f));
        }
        table.row(row("all", &self.overall));
        table
    }

    /// `{"split", "evals", "sr", "plw_sr", "per_task_type": {...}, "overall": {...},
    /// "apart", "skipped", "outcomes"}`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "split": self.split,
            "evals": self.overall.evals,
            "sr": self.overall.sr,
            "plw_sr": self.overall.plw_sr,
            "overall": self.overall,
            "per_task_type": self.per_task_type,
            "apart": self.apart,
            "skipped": self.skipped,
            "outcomes": self.outcomes,
        })
    }
}

/// A fresh navigator per worker.
pub type NavigatorFactory<'a> = dyn Fn() -> Result<Box<dyn Navigator>, EpisodeError> + Sync + 'a;

/// One GotoLocation to evaluate.
pub(crate) struct GotoCase {
    pub(crate) subgoal: usize,
    pub(crate) subtask: usize,
    pub(crate) start: World,
    pub(crate) goal: Pose,
    pub(crate) expert: Vec<LowAction>,
    pub(crate) prefix_failure: Option<String>,
    /// The next interaction's target.
    pub(crate) target: Option<ObjectHandle>,
}

/// Evaluates every GotoLocation of `episodes` with navigators from `navigator`, features by
/// `encoder`, the navigator given each subtask's ground-truth class, or `oem`'s prediction from
/// the annotation's subtask text.
pub fn eval_nav(
    source: &Source,
    episodes: &[usize],
    navigator: &NavigatorFactory<'_>,
    encoder: &Backbone,
    oem: Option<&Oem>,
    config: &NavEvalConfig,
    progress: &dyn Progress,
) -> Result<NavReport, EpisodeError> {
    progress.phase("evaluating GotoLocation subgoals", episodes.len() as u64);
    let per_episode = each_episode(source, episodes, progress, |k| {
        let (cases, labelled, task_type) =
            goto_cases(source, k, config.reading).map_err(WalkError::widen)?;
        let Some((mut episode, oem_texts)) = labelled else {
            return Ok((Vec::new(), Vec::new()));
        };
        if let Some(oem) = oem {
            predict_objects(std::slice::from_mut(&mut episode), &[oem_texts], oem)
                .map_err(WalkError::Visit)?;
        }
        let stacks = episode_stacks(source, k, encoder, &[ChannelShuffle::IDENTITY])
            .map_err(WalkError::Visit)?;
        let stack = &stacks[0];
        let mut nav = navigator().map_err(WalkError::Visit)?;
        let mut outcomes = Vec::new();
        let mut apart = Vec::new();
        for case in &cases {
            if let Some(reason) = &case.prefix_failure {
                apart.push(GotoApart {
                    key: episode.key.clone(),
                    subgoal: case.subgoal,
                    reason: reason.clone(),
                });
                continue;
            }
            let annotations = match config.annotations {
                0 => episode.annotations.len(),
                n => n.min(episode.annotations.len()),
            };
            for a in 0..annotations {
                let outcome = run_goto(
                    &episode,
                    case,
                    a,
                    task_type.clone(),
                    stack,
                    nav.as_mut(),
                    encoder,
                    config,
                )
                .map_err(WalkError::Visit)?;
                outcomes.push(outcome);
            }
        }
        Ok((outcomes, apart))
    });
    let (per_episode, skipped) = per_episode?;
    let (mut outcomes, mut apart) = (Vec::new(), Vec::new());
    for (o, a) in per_episode {
        outcomes.extend(o);
        apart.extend(a);
    }
    if outcomes.is_empty() && apart.is_empty() {
        return Err(EpisodeError::Invalid(format!(
            "{} holds no GotoLocation subgoal to evaluate in the {} episodes asked for",
            source.describe(),
            episodes.len()
        )));
    }
    Ok(NavReport::new(
        source.split().map(str::to_string),
        outcomes,
        apart,
        skipped,
    ))
}

/// An episode's GotoLocations, the episode labelled for the master with the OEM's texts, and
/// its task type.
pub(crate) type GotoCases = (Vec<GotoCase>, Option<Labelled>, Option<String>);

/// Walks episode `k`: its GotoLocations with the worlds they start in and their end poses, and
/// the episode labelled for a master reading `reading` (`None` when it cannot be).
pub(crate) fn goto_cases(
    source: &Source,
    k: usize,
    reading: Reading,
) -> Result<GotoCases, WalkError<std::convert::Infallible>> {
    let mut cases: Vec<GotoCase> = Vec::new();
    let mut first_failure: Option<String> = None;
    let mut gotos = 0usize;
    let mut open: Option<usize> = None;
    let mut seen = Vec::new();
    let mut task_type = None;
    source.walk(k, |state| {
        task_type = state.episode.task_type.map(|t| t.alfred_name().to_string());
        seen.push(Seen::of(state));
        // The case before this state ends here: its end pose is this state's.
        if let Some(i) = open {
            if state.subgoal != cases[i].subgoal {
                cases[i].goal = state.pose();
                open = None;
            }
        }
        if let Some(i) = cases.iter().position(|c| c.subgoal + 1 == state.subgoal) {
            if cases[i].target.is_none() {
                cases[i].target = state.interaction.and_then(|x| x.target);
            }
        }
        if state.subgoal_kind == SubgoalKind::Goto && state.action.is_some() {
            if open.is_none() {
                cases.push(GotoCase {
                    subgoal: state.subgoal,
                    subtask: gotos,
                    start: state.world.clone(),
                    goal: state.pose(),
                    expert: Vec::new(),
                    prefix_failure: first_failure.clone(),
                    target: None,
                });
                gotos += 1;
                open = Some(cases.len() - 1);
            }
            if let (Some(c), Some(a)) = (cases.last_mut(), state.action) {
                c.expert.push(a);
            }
        }
        if let Err(why) = state.try_action() {
            let action = state.action.map_or("end".to_string(), |a| format!("{a:?}"));
            first_failure.get_or_insert(format!("step {} ({action}): {why}", state.step));
        }
        Ok(())
    })?;
    let instructions = source.instructions(k)?;
    let goals = source.goals(k)?;
    let (episode, _) = label_walk(
        source.key(k),
        &seen,
        &instructions,
        &goals,
        NavPreset::Paper,
        reading,
    );
    Ok((cases, episode, task_type))
}

/// Runs one GotoLocation with annotation `a`.
#[allow(clippy::too_many_arguments)]
fn run_goto(
    episode: &NavEpisode,
    case: &GotoCase,
    a: usize,
    task_type: Option<String>,
    stack: &Tensor,
    nav: &mut dyn Navigator,
    encoder: &Backbone,
    config: &NavEvalConfig,
) -> Result<GotoOutcome, EpisodeError> {
    let internal = |what: &str, e: &dyn std::fmt::Display| {
        EpisodeError::Invalid(format!(
            "{} GotoLocation {}: {what}: {e}",
            episode.key, case.subgoal
        ))
    };
    let objects = episode.predicted.get(a).unwrap_or(&episode.objects);
    nav.reset(&episode.annotations[a], objects)
        .map_err(|e| internal("navigator reset", &e))?;
    teacher_force_prefix(episode, case.subgoal, stack, nav)
        .map_err(|(what, e)| internal(what, &e))?;
    let key = format!("{}#{}#{a}", episode.key, case.subgoal);
    let mut lem = loop_detector(config, &key).map_err(|e| internal("loop escape", &e))?;
    let mut walk = GotoWalk::new(case, config);
    let end = loop {
        if walk.steps >= config.max_steps {
            break GotoEnd::StepCap;
        }
        let (views, ego) = observe(&walk.world, encoder).map_err(|(what, e)| internal(what, &e))?;
        let mut decision = nav.act(&views).map_err(|e| internal("navigator", &e))?;
        if config.expert {
            decision.action = case
                .expert
                .get(walk.steps)
                .map_or(NavAction::Manipulate, |&a| NavAction::Move(a));
        }
        let ended = if decision.action == NavAction::Manipulate {
            walk.manipulate(objects[case.subtask], nav, ego)
        } else {
            let action = walk.choose(&decision, &ego, lem.as_mut());
            walk.step(action, nav, ego)
        };
        if let Some(end) = ended {
            break end;
        }
    };
    Ok(GotoOutcome {
        key: episode.key.clone(),
        subgoal: case.subgoal,
        subtask: case.subtask,
        annotation: a,
        task_type,
        end,
        steps: walk.steps,
        failures: walk.failures,
        expert_steps: case.expert.len(),
        object_visible: walk.seen_at_manipulate.0,
        target_visible: walk.seen_at_manipulate.1,
        loops: lem.map_or(0, |l| l.stats().detections as usize),
        evasions: walk.evasions,
        gate_misses: walk.gate_misses,
    })
}

/// The loop escape module of one invocation known as `key` (its draws seeded by the key), or
/// `None` when `config` runs without it.
pub(crate) fn loop_detector(
    config: &NavEvalConfig,
    key: &str,
) -> Result<Option<LoopDetector<Vec<f32>, NavAction>>, hacr_loop_escape::ConfigError> {
    match config.lem.filter(|_| !config.expert) {
        Some(c) => {
            let rng_seed = episode_seed(config.seed, fnv1a_64(key.as_bytes()));
            LoopDetector::new(LoopEscapeConfig { rng_seed, ..c }).map(Some)
        }
        None => Ok(None),
    }
}

/// What failed in a step of a walk (the navigator, the encoder, the features), and why.
pub(crate) type Failed = (&'static str, Box<dyn std::error::Error>);

/// Feeds `nav` the expert's prefix before subgoal `subgoal`, teacher-forced: each state the
/// expert navigated from, with the action it took (the subtask advanced after MANIPULATE). An
/// error names what failed.
fn teacher_force_prefix(
    episode: &NavEpisode,
    subgoal: usize,
    stack: &Tensor,
    nav: &mut dyn Navigator,
) -> Result<(), Failed> {
    for step in episode.steps.iter().filter(|s| s.subgoal < subgoal) {
        if step.action == NavAction::Stop {
            continue;
        }
        let views = stack_views(stack, step.state).map_err(|e| ("features", e.into()))?;
        nav.act(&views).map_err(|e| ("navigator", e.into()))?;
        nav.executed(step.action);
        if step.action == NavAction::Manipulate {
            nav.next_subtask();
        }
    }
    Ok(())
}

/// The five views of `world` encoded by `encoder`, (5, C, K), and the ego view's features as
/// plain numbers; an error names what failed.
pub(crate) fn observe(world: &World, encoder: &Backbone) -> Result<(Tensor, Vec<f32>), Failed> {
    let frames = encoder_views(world, encoder).into_array();
    let refs: Vec<&hacr_types::RgbFrame> = frames.iter().collect();
    let views = encoder
        .encode(&refs, ChannelShuffle::IDENTITY)
        .and_then(|t| {
            let (v, c, h, w) = t.dims4()?;
            Ok(t.reshape((v, c, h * w))?)
        })
        .map_err(|e| ("encoder", e.into()))?;
    let ego: Vec<f32> = views
        .get(0)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1())
        .map_err(|e| ("features", e.into()))?;
    Ok((views, ego))
}

/// One GotoLocation walk under way after the prefix: the world, what the outcome counts, and
/// the previous step, which obstruction evasion compares with.
pub(crate) struct GotoWalk<'a> {
    case: &'a GotoCase,
    config: &'a NavEvalConfig,
    /// The actions the loop escape module may take instead.
    escapes: Vec<NavAction>,
    pub(crate) world: World,
    pub(crate) steps: usize,
    pub(crate) failures: usize,
    evasions: usize,
    gate_misses: usize,
    pub(crate) previous_ego: Option<Vec<f32>>,
    pub(crate) previous_action: Option<NavAction>,
    /// Whether the subtask's class and the target were in view at MANIPULATE.
    seen_at_manipulate: (Option<bool>, Option<bool>),
}

impl<'a> GotoWalk<'a> {
    pub(crate) fn new(case: &'a GotoCase, config: &'a NavEvalConfig) -> GotoWalk<'a> {
        GotoWalk {
            case,
            config,
            escapes: LowAction::NAVIGATION
                .iter()
                .map(|&a| NavAction::Move(a))
                .collect(),
            world: case.start.clone(),
            steps: 0,
            failures: 0,
            evasions: 0,
            gate_misses: 0,
            previous_ego: None,
            previous_action: None,
            seen_at_manipulate: (None, None),
        }
    }

    /// The navigator asks for MANIPULATE, seeing `ego`: the walk ends, unless the subgoal
    /// monitor's gate finds `class` out of view.
    fn manipulate(
        &mut self,
        class: ObjectClass,
        nav: &mut dyn Navigator,
        ego: Vec<f32>,
    ) -> Option<GotoEnd> {
        let in_view = class_in_view(&self.world, class);
        let target = self.case.target;
        self.seen_at_manipulate = (
            Some(in_view),
            Some(target.is_some_and(|t| is_visible(&self.world, t))),
        );
        nav.executed(NavAction::Manipulate);
        if !self.config.gate || in_view {
            return Some(GotoEnd::Manipulated);
        }
        // The subgoal monitor's gate (paper §3.2.2) with a perfect detector: the class is not
        // in view, so navigation goes on; the attempt costs a step, as in the orchestrator's
        // budget (hacr-model.md §11).
        self.gate_misses += 1;
        self.steps += 1;
        self.previous_ego = Some(ego);
        self.previous_action = Some(NavAction::Manipulate);
        None
    }

    /// The action taken for `decision` seeing `ego`: the loop escape module's, then obstruction
    /// evasion's substitute when the view barely changed.
    pub(crate) fn choose(
        &mut self,
        decision: &NavDecision,
        ego: &[f32],
        lem: Option<&mut LoopDetector<Vec<f32>, NavAction>>,
    ) -> NavAction {
        let mut action = decision.action;
        if let Some(lem) = lem {
            action = lem.step(ego.to_vec(), action, &self.escapes).action;
        }
        let evasion = self
            .config
            .obstruction_threshold
            .filter(|_| !self.config.expert);
        if let (Some(threshold), Some(prev)) = (evasion, &self.previous_ego) {
            let moves: Vec<NavAction> = decision
                .ranked
                .iter()
                .copied()
                .filter(|a| matches!(a, NavAction::Move(_)))
                .collect();
            if let Some(other) =
                evade_obstruction(l2(ego, prev), threshold, self.previous_action, &moves)
            {
                if other != action {
                    self.evasions += 1;
                }
                action = other;
            }
        }
        action
    }

    /// Takes the navigation action `action` (chosen seeing `ego`) in the world; the walk ends
    /// when the goal is within reach or too many actions failed.
    fn step(
        &mut self,
        action: NavAction,
        nav: &mut dyn Navigator,
        ego: Vec<f32>,
    ) -> Option<GotoEnd> {
        let NavAction::Move(low) = action else {
            unreachable!("only navigation actions reach the simulator here")
        };
        self.steps += 1;
        if self.world.step(&Action::plain(low)).is_err() {
            self.failures += 1;
        }
        nav.executed(action);
        self.previous_ego = Some(ego);
        self.previous_action = Some(action);
        if within_reach(&self.world, self.world.agent.pose, self.case.goal) {
            return Some(GotoEnd::Reached);
        }
        if self.failures >= self.config.max_failures {
            return Some(GotoEnd::FailedActions);
        }
        None
    }
}

/// The (5, C, K) views of feature row `state` of an episode's stack (states, 5, C, 7, 7).
fn stack_views(stack: &Tensor, state: usize) -> candle_core::Result<Tensor> {
    let row = stack.get(state)?;
    let (v, c, h, w) = row.dims4()?;
    row.reshape((v, c, h * w))
}

/// Whether an object of `class` shows in the ego view.
fn class_in_view(world: &World, class: ObjectClass) -> bool {
    let frame = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
    let instances = frame.instance_frame(world);
    instances
        .pixel_classes()
        .iter()
        .any(|&c| c == class.index() as u32)
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
