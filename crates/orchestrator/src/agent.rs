//! The hierarchical agent's episode loop (hacr-model.md §11), in one place:
//!
//! 1. **Plan**: the PCC labels each instruction (or the ground truth does, `--oracle pcc`); the
//!    plan is decoded under `pcc_grammar` and checked, and a plan that breaks the grammar ends
//!    the episode as `InvalidPlan`.
//! 2. **Subtasks**: the instructions are cut at the plan's GotoLocations (the shared §4 builder,
//!    [`hacr_alfred::subtasks`]); the OEM gives each subtask's object (or the ground truth).
//! 3. **Navigation**: each step the master reads the five views' features and the subtask, the
//!    §14 masks apply (cooldown, history rules), then the loop escape module and obstruction
//!    evasion, and the executed action is fed back. With `--oracle nav` the planner's shortest
//!    path to the expert's end pose of the subtask's GotoLocation stands in.
//! 4. **MANIPULATE**: the gate asks the masker for the subtask's object in the ego view (its
//!    presence score above `gate_min_score`); a miss costs 2 steps and navigation goes on.
//!    Otherwise the policy of the plan's next item runs from a fresh state on its own
//!    instruction, chaining to the next GotoLocation (up to `max_chain` links), each link
//!    recorded with the simulator's verdict. When every link said STOP the subtask is done and
//!    the master reads the next one, its LSTM state kept; a failed link leaves the subtask open
//!    and the next MANIPULATE starts that link again from scratch.
//! 5. **Limits**: the budget counts every action (+1 per MANIPULATE, +2 per gate miss, the side
//!    views when counted) and every failed action; the episode ends when the plan is done, at
//!    a cap, or at an error, and the goal is evaluated on the final state.
//!
//! The flat baseline (`AgentConfig::flat`, the paper's Table 2b) replaces steps 1 to 4 by one
//! policy that reads the goal and every instruction concatenated and answers every low action
//! itself, an interaction going through the masker as a policy's does; the limits and the goal
//! check are the same.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::Arc;

use candle_core::{Device, Tensor};

use hacr_alfred::Reading;
use hacr_episodes::policies::SubgoalCase;
use hacr_interaction_policies::{
    flat_text, InteractionPolicy, Invocation, LearnedPolicy, PolicyModel, PolicyStep,
};
use hacr_loop_escape::{episode_seed, evade_obstruction, LoopDetector, LoopEscapeConfig};
use hacr_mask_rcnn_adapter::{AnyMasker, InstanceChoice, TargetMasker};
use hacr_master_policy::{LearnedNavigator, NavAction, NavModel, Navigator, Oem};
use hacr_pcc::Pcc;
use hacr_sim::{render, render_rgb, resolve_mask, shortest_path, SimEnvironment};
use hacr_types::{
    fnv1a_64, Action, ActionFailure, Budget, Environment, InteractionTarget, LowAction, Mask,
    ObjectClass, ObjectMasker, Observation, Pose, RgbFrame, ScoredMask, SubgoalKind,
    TaskDescription, View, FRAME_SIZE,
};
use hacr_vision::{Backbone, ChannelShuffle};

use crate::plan::{check_plan, constrained_plan};
use crate::record::{
    ApiAction, EndReason, EpisodeRecord, FirstFailure, InvocationEnd, InvocationRecord, LevelTimes,
    MaskMisses, SMALL_TARGET_PIXELS,
};
use crate::truth::EpisodeTruth;
use crate::{gate_passes, AgentConfig, GateScore, PccGrammar};

/// The trained levels an agent is assembled from. A level left `None` must be replaced by its
/// oracle in the [`AgentConfig`]; [`Levels::check`] says which is missing.
#[derive(Debug, Clone)]
pub struct Levels {
    /// The policy composition controller.
    pub pcc: Option<Arc<Pcc>>,
    /// The object encoding module.
    pub oem: Option<Arc<Oem>>,
    /// The master (navigation policy).
    pub master: Option<NavModel>,
    /// The interaction policies, by subgoal type.
    pub policies: BTreeMap<SubgoalKind, Arc<PolicyModel>>,
    /// The frozen encoder the master and the policies read (`None` when both are oracles).
    pub encoder: Option<Arc<Backbone>>,
    /// The masker (`None`: `target` masks, the oracle of `--oracle masks`).
    pub masker: Option<AnyMasker>,
    /// The flat baseline's policy, which acts whole episodes when the config says `flat`.
    pub flat: Option<Arc<PolicyModel>>,
    /// What the master reads of the plan's subtasks: what it read in training (the language
    /// ablations); the OEM reads the code's subtask texts whatever this says.
    pub master_reading: Reading,
    /// What the interaction policies read for their instruction, likewise.
    pub policy_reading: Reading,
}

impl Levels {
    /// The first level `config` needs that is not here, named.
    pub fn check(&self, config: &AgentConfig) -> Result<(), String> {
        let o = &config.oracles;
        if config.flat {
            if self.flat.is_none() || self.encoder.is_none() {
                return Err(
                    "no flat policy (train it with `cargo xtask train-subgoal flat`)".into(),
                );
            }
            if !o.masks && self.masker.is_none() {
                return Err("no masker (give --masker, or --oracle masks)".into());
            }
            return Ok(());
        }
        if !o.pcc && self.pcc.is_none() {
            return Err("no PCC (train one with `cargo xtask train-pcc`, or --oracle pcc)".into());
        }
        if !o.oem && !config.no_oem && self.oem.is_none() {
            return Err("no OEM (train one with `cargo xtask train-oem`, or --oracle oem)".into());
        }
        if !o.nav && self.master.is_none() {
            return Err(
                "no master (train one with `cargo xtask train-master`, or --oracle nav)".into(),
            );
        }
        if !o.interactions {
            if let Some(k) = SubgoalKind::INTERACTIONS
                .iter()
                .find(|k| !self.policies.contains_key(k))
            {
                return Err(format!(
                    "no {} policy (train it with `cargo xtask train-subgoal {}`, or --oracle interactions)",
                    k.alfred_name(),
                    k.short_name().to_lowercase()
                ));
            }
        }
        let reads_features = !o.nav || !o.interactions || config.nochange_fail.is_some();
        if reads_features && self.encoder.is_none() {
            return Err(
                "no encoder: the master, the policies and nochange_fail read its features".into(),
            );
        }
        if !o.masks && self.masker.is_none() {
            return Err("no masker (give --masker, or --oracle masks)".into());
        }
        Ok(())
    }
}

/// One item of the plan: an instruction and its label.
#[derive(Debug, Clone)]
struct Item {
    index: usize,
    kind: SubgoalKind,
    text: String,
    subtask: usize,
}

/// Why the loop stopped, before the goal is looked at.
enum Stop {
    PlanDone,
    StepCap,
    FailCap,
    Internal(String),
}

/// A failure of a level inside an episode: it ends the episode as `Internal`.
type Fallible<T> = Result<T, String>;

/// Turns a level's error into the message of an `Internal` end.
fn internal<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// Runs annotation `a` of `truth`'s episode with `levels` under `config`. Never fails: an error
/// of a level ends the episode as [`EndReason::Internal`] with its message.
pub fn run_episode(
    levels: &Levels,
    config: &AgentConfig,
    truth: &EpisodeTruth,
    a: usize,
) -> EpisodeRecord {
    let id = format!("{}#{a}", truth.key);
    let seed = episode_seed(config.seed, fnv1a_64(id.as_bytes()));
    // A panic inside a level is a crash of this episode, counted, not of the evaluation.
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_caught(levels, config, truth, a, id.clone(), seed)
    }));
    run.unwrap_or_else(|panic| {
        let message = panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "a panic without a message".into());
        Run::new(levels, config, truth, a, id, seed)
            .finish(EndReason::Internal, Some(format!("panic: {message}")))
    })
}

/// [`run_episode`] without its guard against panics.
fn run_caught(
    levels: &Levels,
    config: &AgentConfig,
    truth: &EpisodeTruth,
    a: usize,
    id: String,
    seed: u64,
) -> EpisodeRecord {
    let mut run = Run::new(levels, config, truth, a, id, seed);
    let stop = if config.flat {
        run.act_flat().unwrap_or_else(Stop::Internal)
    } else {
        match run.plan() {
            Ok(Ok(())) => run.act(),
            Ok(Err(reason)) => {
                return run.finish(EndReason::InvalidPlan, Some(reason));
            }
            Err(e) => Stop::Internal(e),
        }
    };
    let goal = run.env.goal_progress();
    match (stop, goal) {
        (Stop::Internal(e), _) => run.finish(EndReason::Internal, Some(e)),
        (_, Err(e)) => run.finish(EndReason::Internal, Some(format!("goal: {e}"))),
        (stop, Ok(goal)) => {
            run.satisfied = goal.satisfied;
            run.total = goal.total;
            let reason = if goal.total > 0 && goal.success() {
                EndReason::Success
            } else {
                match stop {
                    Stop::PlanDone => EndReason::PlanExhausted,
                    Stop::StepCap if run.last_manipulate_missed => EndReason::GateMiss,
                    Stop::StepCap => EndReason::StepCap,
                    Stop::FailCap if run.last_failure_no_instance => EndReason::NoInstance,
                    Stop::FailCap => EndReason::FailCap,
                    Stop::Internal(_) => unreachable!("handled above"),
                }
            };
            run.finish(reason, None)
        }
    }
}

/// One episode being run.
struct Run<'a> {
    levels: &'a Levels,
    config: &'a AgentConfig,
    truth: &'a EpisodeTruth,
    a: usize,
    id: String,
    seed: u64,
    env: SimEnvironment,
    observation: Observation,
    items: Vec<Item>,
    plan: Vec<SubgoalKind>,
    subtask_texts: Vec<String>,
    objects: Vec<ObjectClass>,
    /// The next plan item to run.
    pointer: usize,
    subtask: usize,
    steps: usize,
    actions: usize,
    failures: usize,
    satisfied: usize,
    total: usize,
    invocations: Vec<InvocationRecord>,
    manipulates: usize,
    gate_misses: usize,
    loops: usize,
    evasions: usize,
    first_failure: Option<FirstFailure>,
    /// The class of the object the agent carries by its own record: set by a Pickup that did
    /// not fail (the class the policy asked for), cleared by a Put that did not.
    held: ObjectClass,
    mask_misses: MaskMisses,
    /// Every gate's best score with a masker other than the simulator's instances, and whether
    /// the object showed.
    gate_scores: Vec<GateScore>,
    api_actions: Vec<ApiAction>,
    last_manipulate_missed: bool,
    last_failure_no_instance: bool,
    masker: Option<AnyMasker>,
    reset_error: Option<String>,
    timing: LevelTimes,
    /// Each camera pose's encoded view in the current world, keyed by the agent's pose too
    /// while it holds an object (cleared when an interaction changes the world).
    view_cache: HashMap<(Option<Pose>, Pose), Arc<Vec<f32>>>,
}

/// What the navigation loop carries from one step to the next.
struct NavState {
    /// The learned master; `None` with the oracle navigator.
    navigator: Option<LearnedNavigator>,
    /// The loop escape module, when enabled.
    lem: Option<LoopDetector<Vec<f32>, NavAction>>,
    /// The actions the loop escape module may choose from.
    escapes: Vec<NavAction>,
    /// The recent executed actions the §14 rules read.
    history: VecDeque<NavAction>,
    /// Navigation actions since the last MANIPULATE.
    since_manipulate: usize,
    /// The ego view's features before the last action.
    previous_ego: Option<Vec<f32>>,
    /// The last action executed.
    previous_action: Option<NavAction>,
}

/// Views kept before the cache starts afresh (about 12 KB each with the compact encoder).
const VIEW_CACHE_LIMIT: usize = 4096;

/// Seconds since `start`.
fn since(start: std::time::Instant) -> f64 {
    start.elapsed().as_secs_f64()
}

impl<'a> Run<'a> {
    fn new(
        levels: &'a Levels,
        config: &'a AgentConfig,
        truth: &'a EpisodeTruth,
        a: usize,
        id: String,
        seed: u64,
    ) -> Run<'a> {
        let budget = Budget {
            max_steps: usize::MAX,
            max_failures: usize::MAX,
        };
        let mut env = SimEnvironment::new(FRAME_SIZE)
            .with_budget(budget)
            .with_instances();
        let (observation, reset_error) = match env.reset(&truth.episode) {
            Ok(o) => (o, None),
            Err(e) => (
                Observation {
                    rgb: RgbFrame {
                        size: 0,
                        pixels: Vec::new(),
                    },
                    failure: None,
                    instances: None,
                },
                Some(format!("reset: {e}")),
            ),
        };
        Run {
            levels,
            config,
            truth,
            a,
            id,
            seed,
            env,
            observation,
            items: Vec::new(),
            plan: Vec::new(),
            subtask_texts: Vec::new(),
            objects: Vec::new(),
            pointer: 0,
            subtask: 0,
            steps: 0,
            actions: 0,
            failures: 0,
            satisfied: 0,
            total: 0,
            invocations: Vec::new(),
            manipulates: 0,
            gate_misses: 0,
            loops: 0,
            evasions: 0,
            first_failure: None,
            held: ObjectClass::BACKGROUND,
            mask_misses: MaskMisses::default(),
            gate_scores: Vec::new(),
            api_actions: Vec::new(),
            last_manipulate_missed: false,
            last_failure_no_instance: false,
            masker: levels.masker.clone(),
            reset_error,
            timing: LevelTimes::default(),
            view_cache: HashMap::new(),
        }
    }

    /// The annotation the episode reads, once the world was reset.
    fn description(&self) -> Fallible<&'a TaskDescription> {
        if let Some(e) = &self.reset_error {
            return Err(e.clone());
        }
        self.truth
            .episode
            .annotations
            .get(self.a)
            .ok_or_else(|| format!("the episode has no annotation {}", self.a))
    }

    /// Steps 1 and 2: the plan, its subtasks and their objects. `Ok(Err(reason))` for a plan
    /// that cannot be run.
    fn plan(&mut self) -> Fallible<Result<(), String>> {
        let description = self.description()?;
        let instructions = description.instructions.clone();
        let goal = description.goal.clone();
        let started = std::time::Instant::now();
        let plan = if self.config.oracles.pcc {
            self.truth.plan(self.a)
        } else {
            let pcc = self.levels.pcc.as_ref().ok_or("no PCC loaded")?;
            match self.config.pcc_grammar {
                PccGrammar::Off => pcc.classify(&instructions).map_err(internal("PCC"))?,
                PccGrammar::Constrained => {
                    let probabilities =
                        pcc.probabilities(&instructions).map_err(internal("PCC"))?;
                    match constrained_plan(&probabilities) {
                        Some(plan) => plan,
                        None => {
                            self.plan = pcc.classify(&instructions).map_err(internal("PCC"))?;
                            return Ok(Err(format!(
                                "no plan of {} instructions keeps the grammar",
                                instructions.len()
                            )));
                        }
                    }
                }
            }
        };
        self.plan = plan.clone();
        if let Err(reason) = check_plan(&plan) {
            return Ok(Err(reason));
        }
        let cuts = hacr_alfred::subtasks(&instructions, &plan);
        for (j, cut) in cuts.iter().enumerate() {
            for i in cut.instructions.clone() {
                if plan[i] != SubgoalKind::Goto {
                    self.items.push(Item {
                        index: i,
                        kind: plan[i],
                        text: self
                            .levels
                            .policy_reading
                            .policy_text(&instructions[i], &goal),
                        subtask: j,
                    });
                }
            }
        }
        self.subtask_texts = cuts
            .iter()
            .map(|c| {
                self.levels
                    .master_reading
                    .subtask_text(c, &instructions, &goal)
            })
            .collect();
        let oem_texts: Vec<String> = cuts.into_iter().map(|c| c.text).collect();
        self.objects = if self.config.no_oem {
            vec![ObjectClass::BACKGROUND; self.subtask_texts.len()]
        } else if self.config.oracles.oem {
            (0..self.subtask_texts.len())
                .map(|j| {
                    self.goto_truth(j)
                        .and_then(|g| g.object)
                        .unwrap_or(ObjectClass::BACKGROUND)
                })
                .collect()
        } else {
            let oem = self.levels.oem.as_ref().ok_or("no OEM loaded")?;
            oem.predict(&oem_texts).map_err(internal("OEM"))?
        };
        self.timing.language += since(started);
        Ok(Ok(()))
    }

    /// The expert's GotoLocation for subtask `j` (the last one past the end).
    fn goto_truth(&self, j: usize) -> Option<&crate::truth::GotoTruth> {
        let gotos = &self.truth.gotos;
        gotos.get(j).or(gotos.last())
    }

    /// Steps 3 to 6: navigation and interaction until the plan is done or a limit.
    fn act(&mut self) -> Stop {
        match self.act_inner() {
            Ok(stop) => stop,
            Err(e) => Stop::Internal(e),
        }
    }

    fn act_inner(&mut self) -> Fallible<Stop> {
        let mut nav = self.nav_state()?;
        loop {
            if let Some(stop) = self.limit_reached() {
                return Ok(stop);
            }
            let (views, ego) = match nav.navigator {
                Some(_) => self.views()?,
                None => (None, Vec::new()),
            };
            let (action, ranked) = self.decide(&mut nav, views)?;
            if action == NavAction::Manipulate {
                if let Some(stop) = self.manipulate_step(&mut nav, ego)? {
                    return Ok(stop);
                }
                continue;
            }
            let action = self.escape_or_evade(&mut nav, action, &ranked, &ego);
            self.move_step(&mut nav, action, ego)?;
        }
    }

    /// The navigation state at the start of the loop: the learned master (none with the
    /// oracle), the loop escape module, and an empty history.
    fn nav_state(&self) -> Fallible<NavState> {
        let config = self.config;
        let navigator: Option<LearnedNavigator> = match (&self.levels.master, config.oracles.nav) {
            (Some(model), false) => {
                let mut nav = LearnedNavigator::new(model.clone());
                nav.reset(&self.subtask_texts, &self.objects)
                    .map_err(internal("master"))?;
                Some(nav)
            }
            (None, false) => return Err("no master loaded".into()),
            (_, true) => None,
        };
        let lem = match config.lem_window {
            Some(w) => Some(
                LoopDetector::<Vec<f32>, NavAction>::new(LoopEscapeConfig {
                    rng_seed: self.seed,
                    ..LoopEscapeConfig::with_window(w)
                })
                .map_err(internal("loop escape"))?,
            ),
            None => None,
        };
        let escapes: Vec<NavAction> = LowAction::NAVIGATION
            .iter()
            .map(|&a| NavAction::Move(a))
            .collect();
        Ok(NavState {
            navigator,
            lem,
            escapes,
            history: VecDeque::new(),
            since_manipulate: 0,
            previous_ego: None,
            previous_action: None,
        })
    }

    /// The stop of a plan done or a budget spent, if one applies now.
    fn limit_reached(&self) -> Option<Stop> {
        if self.pointer >= self.items.len() {
            return Some(Stop::PlanDone);
        }
        if self.steps >= self.config.budget.max_steps {
            return Some(Stop::StepCap);
        }
        if self.failures >= self.config.budget.max_failures {
            return Some(Stop::FailCap);
        }
        None
    }

    /// The navigation decision and the master's ranking of every action: the master's best
    /// action the §14 rules allow on `views`, or the oracle's action (and no ranking).
    fn decide(
        &mut self,
        nav: &mut NavState,
        views: Option<Tensor>,
    ) -> Fallible<(NavAction, Vec<NavAction>)> {
        Ok(match (nav.navigator.as_mut(), views) {
            (Some(navigator), Some(views)) => {
                let started = std::time::Instant::now();
                let d = navigator.act(&views).map_err(internal("master"))?;
                self.timing.master += since(started);
                let masked = self.masked(&nav.history, nav.since_manipulate);
                let choice = d
                    .ranked
                    .iter()
                    .copied()
                    .find(|a| !masked.contains(a))
                    .unwrap_or(d.action);
                (choice, d.ranked)
            }
            _ => (self.oracle_nav(), Vec::new()),
        })
    }

    /// A MANIPULATE: the gate, then the plan's items of the subtask, and the master moved on
    /// to the subtask they reached. `Some` when a limit ended the episode during it.
    fn manipulate_step(&mut self, nav: &mut NavState, ego: Vec<f32>) -> Fallible<Option<Stop>> {
        if let Some(navigator) = nav.navigator.as_mut() {
            navigator.executed(NavAction::Manipulate);
        }
        nav.history.push_back(NavAction::Manipulate);
        nav.since_manipulate = 0;
        nav.previous_ego = Some(ego);
        nav.previous_action = Some(NavAction::Manipulate);
        self.manipulates += 1;
        if !self.gate()? {
            self.gate_misses += 1;
            self.steps += 2;
            self.last_manipulate_missed = true;
            self.first_failure.get_or_insert(FirstFailure::GateMiss);
            return Ok(None);
        }
        self.steps += 1;
        self.last_manipulate_missed = false;
        if let Some(stop) = self.manipulate()? {
            return Ok(Some(stop));
        }
        if self.pointer < self.items.len() && self.items[self.pointer].subtask > self.subtask {
            self.subtask = self.items[self.pointer].subtask;
            if let Some(navigator) = nav.navigator.as_mut() {
                while navigator.subtask() < self.subtask {
                    navigator.next_subtask();
                }
            }
        }
        Ok(None)
    }

    /// The master's move `action` after the loop escape module and obstruction evasion (both
    /// only for the learned master), counting the loops and evasions that changed it.
    fn escape_or_evade(
        &mut self,
        nav: &mut NavState,
        mut action: NavAction,
        ranked: &[NavAction],
        ego: &[f32],
    ) -> NavAction {
        if nav.navigator.is_none() {
            return action;
        }
        if let Some(lem) = nav.lem.as_mut() {
            let decided = lem.step(ego.to_vec(), action, &nav.escapes);
            if decided.action != action {
                self.loops += 1;
            }
            action = decided.action;
        }
        if let (Some(threshold), Some(prev)) =
            (self.config.obstruction_threshold, &nav.previous_ego)
        {
            let moves: Vec<NavAction> = ranked
                .iter()
                .copied()
                .filter(|a| matches!(a, NavAction::Move(_)))
                .collect();
            if let Some(other) =
                evade_obstruction(l2(ego, prev), threshold, nav.previous_action, &moves)
            {
                if other != action {
                    self.evasions += 1;
                }
                action = other;
            }
        }
        action
    }

    /// Executes the navigation `action` (counted as the look-around costs it) and feeds it back
    /// to the master and the history.
    fn move_step(&mut self, nav: &mut NavState, action: NavAction, ego: Vec<f32>) -> Fallible<()> {
        let config = self.config;
        let NavAction::Move(low) = action else {
            return Err(format!(
                "the master chose {action:?}, which cannot be executed"
            ));
        };
        self.steps += config.look_around.cost();
        self.actions += config.look_around.cost();
        let failed = self.send(&Action::plain(low), None, None)?;
        if failed {
            self.first_failure
                .get_or_insert(FirstFailure::NavigationFailed);
            self.last_failure_no_instance = false;
        }
        if let Some(navigator) = nav.navigator.as_mut() {
            navigator.executed(action);
        }
        nav.history.push_back(action);
        let window = config.history_rules.map_or(0, |h| h.window);
        while nav.history.len() > window.max(1) {
            nav.history.pop_front();
        }
        nav.since_manipulate += 1;
        nav.previous_ego = Some(ego);
        nav.previous_action = Some(action);
        Ok(())
    }

    /// The actions the §14 rules forbid at this step.
    fn masked(&self, history: &VecDeque<NavAction>, since_manipulate: usize) -> Vec<NavAction> {
        let mut masked = Vec::new();
        let cooldown = self.config.manipulate_cooldown;
        if cooldown > 0 && since_manipulate < cooldown {
            masked.push(NavAction::Manipulate);
        }
        if let Some(rules) = self.config.history_rules {
            if history.len() >= rules.window {
                let recent: Vec<NavAction> =
                    history.iter().rev().take(rules.window).copied().collect();
                let look = |a: &NavAction| {
                    matches!(
                        a,
                        NavAction::Manipulate
                            | NavAction::Move(LowAction::LookUp)
                            | NavAction::Move(LowAction::LookDown)
                    )
                };
                let turn = |a: &NavAction| {
                    matches!(
                        a,
                        NavAction::Move(LowAction::RotateLeft)
                            | NavAction::Move(LowAction::RotateRight)
                    )
                };
                if recent.iter().all(look) {
                    masked.extend([
                        NavAction::Manipulate,
                        NavAction::Move(LowAction::LookUp),
                        NavAction::Move(LowAction::LookDown),
                    ]);
                }
                if recent.iter().all(turn) {
                    masked.extend([
                        NavAction::Move(LowAction::RotateLeft),
                        NavAction::Move(LowAction::RotateRight),
                    ]);
                }
                let manipulates = recent
                    .iter()
                    .filter(|a| **a == NavAction::Manipulate)
                    .count();
                if manipulates > rules.max_manipulate {
                    masked.push(NavAction::Manipulate);
                }
            }
        }
        masked
    }

    /// The planner's next action towards the end pose of the subtask's GotoLocation;
    /// MANIPULATE there (or when no path is found).
    fn oracle_nav(&self) -> NavAction {
        let Ok(world) = self.env.oracle() else {
            return NavAction::Manipulate;
        };
        let Some(goal) = self.goto_truth(self.subtask) else {
            return NavAction::Manipulate;
        };
        match shortest_path(world, world.agent.pose, goal.end, 400) {
            Some(path) if !path.is_empty() => NavAction::Move(path[0]),
            _ => NavAction::Manipulate,
        }
    }

    /// The five views' features (views, channels, cells) and the ego view's as a vector. A
    /// view's features depend only on the world and the camera's pose, so they are kept per
    /// pose until an interaction changes the world: a turn re-renders three views, a revisited
    /// pose none.
    fn views(&mut self) -> Fallible<(Option<Tensor>, Vec<f32>)> {
        let encoder = self.encoder()?;
        let agent = self.env.oracle().map_err(internal("world"))?.agent;
        // A held object moves with the agent (it is drawn in the hand), so while one is held a
        // view belongs to the agent's pose as well as the camera's.
        let holder = agent.held.map(|_| agent.pose);
        let cameras = View::ALL.map(|v| (holder, v.pose(agent.pose)));
        let missing: Vec<usize> = (0..cameras.len())
            .filter(|&i| !self.view_cache.contains_key(&cameras[i]))
            .collect();
        if !missing.is_empty() {
            let started = std::time::Instant::now();
            let world = self.env.oracle().map_err(internal("world"))?;
            let palette = world.palette();
            let side = encoder.view_side();
            let frames: Vec<RgbFrame> = missing
                .iter()
                .map(|&i| match View::ALL[i] {
                    // The environment rendered the ego view with its last step.
                    View::Ego => self.observation.rgb.clone(),
                    _ => render_rgb(world, cameras[i].1, side, &palette),
                })
                .collect();
            self.timing.render += since(started);
            let started = std::time::Instant::now();
            let refs: Vec<&RgbFrame> = frames.iter().collect();
            let encoded: Vec<f32> = encoder
                .encode(&refs, ChannelShuffle::IDENTITY)
                .and_then(|t| Ok(t.flatten_all()?.to_vec1::<f32>()?))
                .map_err(internal("encoder"))?;
            let per_view = encoded.len() / missing.len();
            if self.view_cache.len() + missing.len() > VIEW_CACHE_LIMIT {
                self.view_cache.clear();
            }
            for (j, &i) in missing.iter().enumerate() {
                let features = encoded[j * per_view..(j + 1) * per_view].to_vec();
                self.view_cache.insert(cameras[i], Arc::new(features));
            }
            self.timing.encode += since(started);
        }
        let started = std::time::Instant::now();
        let rows: Vec<Arc<Vec<f32>>> = cameras
            .iter()
            .map(|c| Arc::clone(&self.view_cache[c]))
            .collect();
        let per_view = rows[0].len();
        let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        let cells = hacr_vision::CELLS;
        let views = Tensor::from_vec(flat, (rows.len(), per_view / cells, cells), &Device::Cpu)
            .map_err(internal("features"))?;
        self.timing.encode += since(started);
        Ok((Some(views), rows[0].to_vec()))
    }

    /// The masker's instances of `class` in the current view.
    fn instances(&mut self, class: ObjectClass, preferred: Vec<u32>) -> Fallible<Vec<ScoredMask>> {
        let started = std::time::Instant::now();
        let found = match (&mut self.masker, self.config.oracles.masks) {
            (Some(m), false) => m
                .instances(&self.observation, class)
                .map_err(internal("masker")),
            _ => TargetMasker::new(preferred)
                .instances(&self.observation, class)
                .map_err(internal("masker")),
        };
        self.timing.masker += since(started);
        found
    }

    /// The OEM's class of subtask `j` (or its oracle's; background past the plan or without).
    fn subtask_object(&self, j: usize) -> ObjectClass {
        self.objects
            .get(j)
            .copied()
            .unwrap_or(ObjectClass::BACKGROUND)
    }

    /// The gate: does the masker find the subtask's object in view? A learned masker answers
    /// with its presence score against the gate's threshold; target masks with whether the
    /// simulator's frame shows one.
    fn gate(&mut self) -> Fallible<bool> {
        if self.config.no_oem {
            // No object to look for: every MANIPULATE goes through.
            return Ok(true);
        }
        let object = self.subtask_object(self.subtask);
        let presence = match (&mut self.masker, self.config.oracles.masks) {
            (Some(m), false) => {
                let started = std::time::Instant::now();
                let answer = m.presence(&self.observation, object);
                self.timing.masker += since(started);
                answer.map_err(internal("masker"))?
            }
            _ => {
                let preferred = self.preferred(self.pointer);
                let found = self.instances(object, preferred)?;
                found.iter().any(|m| m.class == object).then_some(1.0)
            }
        };
        let passed = gate_passes(presence, self.config.gate_min_score);
        if self.masker.is_some() && !self.config.oracles.masks {
            // A learned masker's answer against the simulator's own instances.
            let shows = hacr_mask_rcnn_adapter::OracleMasker
                .instances(&self.observation, object)
                .map_err(internal("the simulator's instances"))?
                .iter()
                .any(|m| m.class == object);
            self.mask_misses.gate_false_positive += usize::from(passed && !shows);
            self.mask_misses.gate_false_negative += usize::from(!passed && shows);
            if !matches!(self.masker, Some(AnyMasker::Oracle(_))) {
                self.gate_scores.push(GateScore { presence, shows });
            }
        }
        Ok(passed)
    }

    /// Pixels of the current frame showing `handle` in the simulator's instances.
    fn pixels_of(&self, handle: hacr_sim::ObjectHandle) -> usize {
        let id = handle.instance_id();
        self.observation
            .instances
            .as_ref()
            .map_or(0, |f| f.ids.iter().filter(|&&i| i == id).count())
    }

    /// The instance ids of the expert's targets for plan item `p` first, then of every
    /// interaction of the episode: whom `target` masks prefer.
    fn preferred(&self, p: usize) -> Vec<u32> {
        let mut ids = Vec::new();
        let aligned = self
            .items
            .get(p)
            .and_then(|item| self.truth.aligned(self.a, item.index, item.kind));
        let cases = aligned
            .and_then(|s| self.truth.interactions.get(&s))
            .into_iter()
            .chain(self.truth.interactions.values());
        for case in cases {
            ids.extend(
                case.expert
                    .iter()
                    .filter_map(|(_, t)| t.map(|h| h.instance_id())),
            );
        }
        ids
    }

    /// Sends `action`; counts it. Returns whether it failed.
    fn send(
        &mut self,
        action: &Action,
        object_id: Option<String>,
        item: Option<usize>,
    ) -> Fallible<bool> {
        let held = match action.kind {
            LowAction::Put => {
                let world = self.env.oracle().map_err(internal("world"))?;
                world.agent.held.map(|h| world.object(h).id.clone())
            }
            _ => None,
        };
        let started = std::time::Instant::now();
        let step = self.env.step(action).map_err(internal("step"))?;
        self.timing.simulator += since(started);
        self.steps += 1;
        self.actions += 1;
        let failed = step.observation.failure.is_some();
        self.failures += usize::from(failed);
        if !failed && !action.kind.is_navigation() {
            // The world changed: every kept view may be stale.
            self.view_cache.clear();
        }
        self.api_actions.push(ApiAction {
            action: api_name(action.kind).to_string(),
            object_id,
            subtask: self.subtask,
            item: item.map(|p| self.items[p].index),
            held,
            failure: step.observation.failure.as_ref().map(|f| format!("{f:?}")),
        });
        self.observation = step.observation;
        Ok(failed)
    }

    /// Runs the plan's items from the pointer, chaining to the next GotoLocation. `Some` when a
    /// limit ended the episode during it.
    fn manipulate(&mut self) -> Fallible<Option<Stop>> {
        let subtask = self.items[self.pointer].subtask;
        let mut link = 0;
        while self.pointer < self.items.len() && self.items[self.pointer].subtask == subtask {
            if self.config.max_chain.is_some_and(|m| link >= m) {
                // The public code's depth limit: the rest of the chain is skipped.
                while self.pointer < self.items.len() && self.items[self.pointer].subtask == subtask
                {
                    self.pointer += 1;
                }
                break;
            }
            let end = self.invoke(self.pointer, link)?;
            match end {
                InvocationEnd::Stopped => {
                    self.pointer += 1;
                    link += 1;
                }
                InvocationEnd::Budget => {
                    return Ok(Some(if self.failures >= self.config.budget.max_failures {
                        Stop::FailCap
                    } else {
                        Stop::StepCap
                    }))
                }
                _ => return Ok(None),
            }
        }
        Ok(None)
    }

    /// One invocation of the policy of plan item `p`, from a fresh state.
    fn invoke(&mut self, p: usize, link: usize) -> Fallible<InvocationEnd> {
        let item = self.items[p].clone();
        let aligned = self.truth.aligned(self.a, item.index, item.kind);
        let case = aligned.and_then(|s| self.truth.interactions.get(&s));
        let preferred = self.preferred(p);
        let mut policy = self.policy_for(&item, case)?;
        let held = self.held;
        let object = self.subtask_object(item.subtask);
        let invocation = Invocation {
            instruction: &item.text,
            held,
            object,
        };
        policy.reset(invocation).map_err(internal("policy"))?;
        let (end, steps) = self.run_policy(policy.as_mut(), p, case, &preferred)?;
        let condition_met = match case {
            Some(c) => match &c.condition {
                Ok(condition) => {
                    let world = self.env.oracle().map_err(internal("world"))?;
                    Some(holds_here(condition, &c.start, world))
                }
                Err(_) => None,
            },
            None => None,
        };
        self.invocations.push(InvocationRecord {
            item: item.index,
            kind: item.kind.alfred_name().to_string(),
            subtask: item.subtask,
            link,
            held: (held != ObjectClass::BACKGROUND).then(|| held.name().to_string()),
            object: (object != ObjectClass::BACKGROUND).then(|| object.name().to_string()),
            steps,
            end,
            condition_met,
        });
        Ok(end)
    }

    /// The policy of `item`'s type: the expert's replay of `case` with the oracle, else the
    /// learned policy on the encoder.
    fn policy_for(
        &self,
        item: &Item,
        case: Option<&SubgoalCase>,
    ) -> Fallible<Box<dyn InteractionPolicy>> {
        if self.config.oracles.interactions {
            return Ok(Box::new(hacr_interaction_policies::ExpertReplay::new(
                case.map(|c| c.expert.iter().map(|(s, _)| *s).collect())
                    .unwrap_or_default(),
            )));
        }
        let model = self
            .levels
            .policies
            .get(&item.kind)
            .ok_or_else(|| format!("no {} policy loaded", item.kind.alfred_name()))?;
        Ok(Box::new(
            LearnedPolicy::new(
                Arc::clone(model),
                self.levels
                    .encoder
                    .clone()
                    .ok_or_else(|| "no encoder loaded".to_string())?,
            )
            .map_err(internal("policy"))?,
        ))
    }

    /// Runs `policy` for plan item `p` until it says STOP, an action fails or changes nothing,
    /// its step cap or a budget; returns how it ended and the steps it took.
    fn run_policy(
        &mut self,
        policy: &mut dyn InteractionPolicy,
        p: usize,
        case: Option<&SubgoalCase>,
        preferred: &[u32],
    ) -> Fallible<(InvocationEnd, usize)> {
        let mut choice = InstanceChoice::new(0.0);
        let cap = policy.max_steps();
        let (mut steps, mut interactions) = (0usize, 0usize);
        let end = loop {
            if self.steps >= self.config.budget.max_steps
                || self.failures >= self.config.budget.max_failures
            {
                break InvocationEnd::Budget;
            }
            if steps >= cap {
                break InvocationEnd::Cap;
            }
            let started = std::time::Instant::now();
            let step: PolicyStep = policy.act(&self.observation).map_err(internal("policy"))?;
            self.timing.policies += since(started);
            if step.action == LowAction::Stop {
                break InvocationEnd::Stopped;
            }
            if step.action.is_navigation() {
                // A policy that moves: the step goes as it is (a blocked one counts as a
                // failed action against the budget).
                steps += 1;
                self.send(&Action::plain(step.action), None, Some(p))?;
                continue;
            }
            // The expert's interactions line up with the policy's, its moves aside.
            let expert_target = case
                .and_then(|c| c.expert.get(interactions))
                .and_then(|(_, t)| *t);
            interactions += 1;
            let oracle_id = expert_target
                .zip(case)
                .map(|(h, c)| c.start.object(h).id.clone())
                .filter(|_| self.config.oracles.interactions);
            let (sent, object_id, no_instance) = if let Some(id) = oracle_id {
                // The expert's own target, by objectId, from wherever the agent stands.
                (Action::on_object(step.action, id.clone()), Some(id), false)
            } else {
                self.on_mask(step, &mut choice, preferred, expert_target)?
            };
            let before = match self.config.nochange_fail {
                Some(_) => Some(self.ego_features()?),
                None => None,
            };
            let failed = self.send(&sent, object_id, Some(p))?;
            steps += 1;
            match step.action {
                LowAction::Pickup if !failed => self.held = step.class,
                LowAction::Put if !failed => self.held = ObjectClass::BACKGROUND,
                _ => {}
            }
            if failed {
                self.interaction_failed(no_instance);
                break if no_instance {
                    InvocationEnd::NoInstance
                } else {
                    InvocationEnd::ActionFailed
                };
            }
            if let (Some(threshold), Some(before)) = (self.config.nochange_fail, before) {
                let after = self.ego_features()?;
                if l2(&before, &after) < threshold {
                    break InvocationEnd::NoChange;
                }
            }
        };
        Ok((end, steps))
    }

    /// `step`'s interaction aimed through the masker: its instances of the step's class, the
    /// one ALFRED's choice rule picks, and the object that mask resolves to (a first failure
    /// of `OtherObject` when it is not `expert_target`). Returns the action, the objectId and
    /// whether no instance was found.
    fn on_mask(
        &mut self,
        step: PolicyStep,
        choice: &mut InstanceChoice,
        preferred: &[u32],
        expert_target: Option<hacr_sim::ObjectHandle>,
    ) -> Fallible<(Action, Option<String>, bool)> {
        let masks = self.instances(step.class, preferred.to_vec())?;
        let mask = choice.choose(step.class, &masks);
        let started = std::time::Instant::now();
        let world = self.env.oracle().map_err(internal("world"))?;
        let resolved = mask.as_ref().and_then(|m| {
            let frame = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
            resolve_mask(world, m, &frame)
        });
        let wrong = matches!((resolved, expert_target), (Some(got), Some(want)) if got != want);
        if wrong {
            self.first_failure.get_or_insert(FirstFailure::OtherObject);
        }
        let missing = mask.is_none();
        self.mask_misses.wrong_instance += usize::from(wrong);
        let other_class = resolved.is_some_and(|got| world.object(got).class != step.class);
        self.mask_misses.other_class += usize::from(wrong && other_class);
        self.mask_misses.no_instance += usize::from(missing);
        if wrong || missing {
            let pixels = expert_target.map_or(0, |h| self.pixels_of(h));
            let small = pixels > 0 && pixels < SMALL_TARGET_PIXELS;
            self.mask_misses.small_target += usize::from(small);
        }
        let object_id = resolved.map(|h| world.object(h).id.clone());
        self.timing.masker += since(started);
        let no_instance = mask.is_none();
        let action = Action {
            kind: step.action,
            target: Some(InteractionTarget::Mask(
                mask.unwrap_or_else(|| Mask::empty(FRAME_SIZE)),
            )),
        };
        Ok((action, object_id, no_instance))
    }

    /// Records a refused interaction: the first failure (no instance, or the simulator's
    /// refusal) and whether the failure cap, should it come now, came on an empty mask.
    fn interaction_failed(&mut self, no_instance: bool) {
        let why = if no_instance {
            FirstFailure::NoInstance
        } else {
            FirstFailure::InteractionFailed
        };
        self.first_failure.get_or_insert(why);
        self.last_failure_no_instance =
            no_instance && self.observation.failure == Some(ActionFailure::MaskSelectsNothing);
    }

    /// The flat baseline's episode: one policy reads the goal and every instruction
    /// concatenated and acts until it says STOP or a limit ends the episode; a navigation
    /// action goes to the simulator as it is, an interaction through the masker's instance of
    /// the class it names (ALFRED's choice rule).
    fn act_flat(&mut self) -> Fallible<Stop> {
        let description = self.description()?;
        let model = self.levels.flat.as_ref().ok_or("no flat policy loaded")?;
        let encoder = self
            .levels
            .encoder
            .clone()
            .ok_or_else(|| "no encoder loaded".to_string())?;
        let mut policy =
            LearnedPolicy::new(Arc::clone(model), encoder).map_err(internal("flat policy"))?;
        policy
            .reset(Invocation::bare(&flat_text(description)))
            .map_err(internal("flat policy"))?;
        // With no plan, `target` masks prefer the targets of every expert interaction.
        let preferred = self.preferred(usize::MAX);
        let mut choice = InstanceChoice::new(0.0);
        loop {
            if self.steps >= self.config.budget.max_steps {
                return Ok(Stop::StepCap);
            }
            if self.failures >= self.config.budget.max_failures {
                return Ok(Stop::FailCap);
            }
            let started = std::time::Instant::now();
            let step = policy
                .act(&self.observation)
                .map_err(internal("flat policy"))?;
            self.timing.policies += since(started);
            if step.action == LowAction::Stop {
                return Ok(Stop::PlanDone);
            }
            if step.action.is_navigation() {
                if self.send(&Action::plain(step.action), None, None)? {
                    self.first_failure
                        .get_or_insert(FirstFailure::NavigationFailed);
                    self.last_failure_no_instance = false;
                }
                continue;
            }
            let (sent, object_id, no_instance) =
                self.on_mask(step, &mut choice, &preferred, None)?;
            if self.send(&sent, object_id, None)? {
                self.interaction_failed(no_instance);
            }
        }
    }

    /// The encoder, which the learned master and policies need.
    fn encoder(&self) -> Fallible<&'a Backbone> {
        self.levels
            .encoder
            .as_deref()
            .ok_or_else(|| "no encoder loaded".to_string())
    }

    /// The ego view's features now.
    fn ego_features(&self) -> Fallible<Vec<f32>> {
        self.encoder()?
            .encode(&[&self.observation.rgb], ChannelShuffle::IDENTITY)
            .and_then(|t| Ok(t.flatten_all()?.to_vec1::<f32>()?))
            .map_err(internal("encoder"))
    }

    fn finish(self, end: EndReason, message: Option<String>) -> EpisodeRecord {
        let names = |ks: &[SubgoalKind]| ks.iter().map(|k| k.alfred_name().to_string()).collect();
        EpisodeRecord {
            id: self.id,
            key: self.truth.key.clone(),
            task_id: self.truth.episode.task_id.clone(),
            index: self.truth.index,
            annotation: self.a,
            task_type: self.truth.task_type.map(|t| t.alfred_name().to_string()),
            seed: self.seed,
            end,
            message,
            satisfied: self.satisfied,
            total: self.total,
            expert_steps: self.truth.expert_steps,
            actions: self.actions,
            steps: self.steps,
            failures: self.failures,
            plan: names(&self.plan),
            plan_truth: names(&self.truth.plan(self.a)),
            objects: self.objects.iter().map(|o| o.name().to_string()).collect(),
            objects_truth: self
                .truth
                .gotos
                .iter()
                .map(|g| g.object.map_or("-".into(), |o| o.name().to_string()))
                .collect(),
            subtasks_done: self
                .items
                .get(self.pointer)
                .map_or(self.subtask_texts.len(), |i| i.subtask),
            invocations: self.invocations,
            manipulates: self.manipulates,
            gate_misses: self.gate_misses,
            loops: self.loops,
            evasions: self.evasions,
            first_failure: self.first_failure,
            mask_misses: self.mask_misses,
            gate_scores: self.gate_scores,
            look_around: self.config.look_around,
            api_actions: self.api_actions,
            timing: self.timing,
        }
    }
}

/// Whether the expert's `condition` (its objects named by the handles of the expert's world
/// `expert`) holds in the agent's `world`: the objects are found again by objectId, since an
/// object made during the episode (a slice) has another handle, or none yet, in the agent's
/// world. A missing object fails the condition.
fn holds_here(
    condition: &hacr_sim::SubgoalCondition,
    expert: &hacr_sim::World,
    world: &hacr_sim::World,
) -> bool {
    let find = |h: hacr_sim::ObjectHandle| {
        expert
            .objects
            .get(h.index())
            .and_then(|o| world.find_any(&o.id))
    };
    let Some(object) = find(condition.object) else {
        return false;
    };
    let receptacle = match condition.receptacle {
        Some(r) => match find(r) {
            Some(r) => Some(r),
            None => return false,
        },
        None => None,
    };
    hacr_sim::SubgoalCondition {
        object,
        receptacle,
        ..*condition
    }
    .holds(world)
}

/// ALFRED's API name of an action (`MoveAhead`, `RotateLeft`, `PickupObject`, ...): what its
/// leaderboard files hold.
pub fn api_name(action: LowAction) -> &'static str {
    match action {
        LowAction::MoveAhead => "MoveAhead",
        LowAction::RotateLeft => "RotateLeft",
        LowAction::RotateRight => "RotateRight",
        LowAction::LookUp => "LookUp",
        LowAction::LookDown => "LookDown",
        other => other.alfred_name(),
    }
}

fn l2(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
