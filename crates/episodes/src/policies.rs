//! The interaction policies' data and their evaluation: training samples from the experts'
//! runs of each interaction subgoal, and ALFRED's subgoal protocol (the ALFRED repository's
//! `models/eval/eval_subgoals.py`, as `alfred-facts.md` §4.1 restates it) run through the
//! environment and masker seams.
//!
//! A sample is one maximal run of a subgoal's low actions: the ego frame before each action
//! and the frame after the run (labelled STOP), each action's target class (the receptacle for
//! Put) and one annotation's instruction for the subgoal. An evaluation replays the expert up to
//! the subgoal, then lets the policy act until the subgoal's condition holds in the world
//! (checked after every action), STOP, its step cap or 10 failed actions.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::sync::Arc;

use serde::Serialize;

use hacr_alfred::Reading;
use hacr_interaction_policies::{
    flat_text, ExpertReplay, InteractionPolicy, Invocation, PolicyError, PolicySample, PolicyStep,
    RunFrames,
};
use hacr_mask_rcnn_adapter::{InstanceChoice, TargetMasker};
use hacr_sim::{
    render, resolve_mask, ObjectHandle, SimEnvironment, SimEpisode, SubgoalCondition, World,
};
use hacr_types::{
    percent, Action, ActionFailure, Budget, Environment, EpisodeStatus, InteractionTarget,
    LowAction, Mask, ObjectClass, ObjectMasker, Observation, RgbFrame, SubgoalKind, Table,
    TaskType, View, FRAME_SIZE,
};
use hacr_vision::{Backbone, ChannelShuffle};

use crate::perturb::Start;
use crate::samples::each_episode;
use crate::{skipped_lines, EpisodeError, Progress, Skipped, Source, State, WalkError};

/// A run, or one annotation's sample of it, that was left out of training, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LeftOut {
    /// The episode.
    pub key: String,
    /// The subgoal's index in the plan.
    pub subgoal: usize,
    /// Its type.
    pub kind: String,
    /// Why.
    pub reason: String,
}

/// The samples of the requested subgoal types, and everything left out.
#[derive(Debug, Clone, Default)]
pub struct PolicySamples {
    /// Per subgoal type, one sample per run and annotation.
    pub samples: BTreeMap<SubgoalKind, Vec<PolicySample>>,
    /// Runs kept.
    pub runs: usize,
    /// Frames encoded (per copy).
    pub frames: usize,
    /// Runs and samples left out, with their reasons.
    pub left_out: Vec<LeftOut>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

/// The class of the object the agent holds in `world` (background for none): what a policy
/// with memory is told it carries when an invocation starts there.
pub fn held_class(world: &World) -> ObjectClass {
    world
        .agent
        .held
        .map_or(ObjectClass::BACKGROUND, |h| world.object(h).class)
}

/// A run being collected during a walk; its frames are rendered at `side`, the side the
/// encoder reads.
struct OpenRun {
    side: usize,
    subgoal: usize,
    kind: SubgoalKind,
    frames: Vec<RgbFrame>,
    actions: Vec<LowAction>,
    classes: Vec<ObjectClass>,
    held: ObjectClass,
    /// The plan's object for the run's subtask.
    object: ObjectClass,
    problem: Option<String>,
}

impl PolicySamples {
    /// Adds `other`'s samples, runs, frames and left-outs to these.
    pub fn absorb(&mut self, other: PolicySamples) {
        self.runs += other.runs;
        self.frames += other.frames;
        self.left_out.extend(other.left_out);
        self.skipped.extend(other.skipped);
        for (kind, samples) in other.samples {
            self.samples.entry(kind).or_default().extend(samples);
        }
    }
}

impl OpenRun {
    fn new(state: &State<'_>, side: usize, object: ObjectClass) -> OpenRun {
        OpenRun {
            side,
            subgoal: state.subgoal,
            kind: state.subgoal_kind,
            frames: Vec::new(),
            actions: Vec::new(),
            classes: Vec::new(),
            held: held_class(state.world),
            object,
            problem: None,
        }
    }

    /// Adds the state's action, or notes why the run cannot be used.
    fn push(&mut self, state: &State<'_>, action: LowAction) {
        if self.problem.is_some() {
            return;
        }
        let class = state.interaction.map(|i| i.class);
        let problem = match (action.is_navigation(), class, state.try_action()) {
            (true, _, _) => Some(format!(
                "step {}: a navigation action in the run",
                state.step
            )),
            (false, None, _) => Some(format!(
                "step {}: the record names no usable target",
                state.step
            )),
            (false, Some(_), Err(why)) => Some(format!(
                "step {}: the expert's {action:?} fails: {why}",
                state.step
            )),
            (false, Some(class), Ok(())) => {
                self.frames.push(state.rgb_view(View::Ego, self.side));
                self.actions.push(action);
                self.classes.push(class);
                None
            }
        };
        self.problem = problem;
    }
}

/// The plan's object of the subtask a walk is in: the target class of the first interaction
/// after the last GotoLocation (what the OEM is trained to give for the subtask, and what its
/// oracle gives the agent).
#[derive(Debug, Default)]
struct SubtaskObject {
    last_goto: Option<Option<ObjectClass>>,
}

impl SubtaskObject {
    /// Notes a GotoLocation's state.
    fn see(&mut self, state: &State<'_>) {
        if state.subgoal_kind == SubgoalKind::Goto && state.action.is_some() {
            self.last_goto = Some(state.next_target);
        }
    }

    /// The object of the subtask `state` is in (before any GotoLocation, the next target).
    fn object(&self, state: &State<'_>) -> ObjectClass {
        self.last_goto
            .unwrap_or(state.next_target)
            .unwrap_or(ObjectClass::BACKGROUND)
    }
}

/// The runs of one episode, still as frames, and what was left out.
struct EpisodeRuns {
    key: String,
    runs: Vec<OpenRun>,
    instructions: Vec<Vec<Option<String>>>,
}

/// Walks episode `k`, collecting the runs of the subgoals of `kinds` with their STOP frames
/// and each annotation's instructions read as `reading` says.
fn collect_runs(
    source: &Source,
    k: usize,
    kinds: &[SubgoalKind],
    reading: Reading,
    side: usize,
) -> Result<EpisodeRuns, WalkError<Infallible>> {
    let mut runs: Vec<OpenRun> = Vec::new();
    let mut open: Option<OpenRun> = None;
    let mut subtask = SubtaskObject::default();
    source.walk(k, |state| {
        subtask.see(state);
        if open.as_ref().is_some_and(|r| r.subgoal != state.subgoal) {
            let mut run = open.take().expect("checked");
            // The first frame after the run is where STOP is the label.
            run.frames.push(state.rgb_view(View::Ego, side));
            runs.push(run);
        }
        if let Some(action) = state.action.filter(|_| kinds.contains(&state.subgoal_kind)) {
            open.get_or_insert_with(|| OpenRun::new(state, side, subtask.object(state)))
                .push(state, action);
        }
        Ok(())
    })?;
    if let Some(mut run) = open {
        run.problem
            .get_or_insert("the episode ends inside the run".into());
        run.frames.clear();
        runs.push(run);
    }
    let goals = source.goals(k)?;
    let instructions = source
        .instructions(k)?
        .into_iter()
        .enumerate()
        .map(|(a, per_subgoal)| {
            let goal = goals.get(a).map_or("", String::as_str);
            per_subgoal
                .into_iter()
                .map(|t| t.map(|t| reading.policy_text(&t, goal)))
                .collect()
        })
        .collect();
    Ok(EpisodeRuns {
        key: source.key(k),
        runs,
        instructions,
    })
}

/// The training samples of the subgoal types `kinds` from `episodes` of `source`: each run's
/// frames encoded by `encoder` once per copy (copy 0 the original frames, the others with the
/// trajectory's channel shuffles under `seed`), one sample per annotation with an instruction
/// of its own for the subgoal, read as `reading` says. From `Start::Expert` the runs are the
/// expert's own; from `Start::Perturbed` each subgoal's run starts where
/// [`crate::perturb::perturbed_case`] draws it, the expert's steps from there (its moves
/// included, their classes background, so they train only a policy that moves), and a case
/// whose start is refused, or whose expert's prefix fails, is left out. Every run and sample
/// left out is listed with its reason.
#[allow(clippy::too_many_arguments)]
pub fn policy_samples(
    source: &Source,
    episodes: &[usize],
    kinds: &[SubgoalKind],
    reading: Reading,
    encoder: &Backbone,
    copies: usize,
    seed: u64,
    start: Start,
    progress: &dyn Progress,
) -> Result<PolicySamples, EpisodeError> {
    let encoding = (encoder, copies, seed);
    match start {
        Start::Expert => {
            let phase = "rendering and encoding the experts' runs";
            let collect = |k, side| collect_runs(source, k, kinds, reading, side);
            encoded_samples(source, episodes, encoding, phase, progress, collect)
        }
        Start::Perturbed { seed: draws } => {
            let phase = "rendering and encoding the experts' runs from perturbed starts";
            let collect = |k, side| perturbed_runs(source, k, kinds, reading, draws, side);
            encoded_samples(source, episodes, encoding, phase, progress, collect)
        }
    }
}

/// The samples of the runs `collect(k, side)` gives for each of `episodes`, rendered at the
/// encoder's side and encoded once per copy under `seed`, after `phase` is announced.
fn encoded_samples(
    source: &Source,
    episodes: &[usize],
    (encoder, copies, seed): (&Backbone, usize, u64),
    phase: &str,
    progress: &dyn Progress,
    collect: impl Fn(usize, usize) -> Result<EpisodeRuns, WalkError<Infallible>> + Sync,
) -> Result<PolicySamples, EpisodeError> {
    progress.phase(phase, episodes.len() as u64);
    let walked = each_episode(source, episodes, progress, |k| {
        let runs = collect(k, encoder.view_side()).map_err(WalkError::widen)?;
        encode_runs(runs, encoder, copies.max(1), seed).map_err(WalkError::Visit)
    });
    let (per_episode, skipped) = walked?;
    Ok(gather(per_episode, skipped))
}

/// The runs of episode `k`'s subgoals of `kinds` from perturbed starts drawn under `seed`,
/// rendered at `side`, with each annotation's instructions read as `reading` says.
fn perturbed_runs(
    source: &Source,
    k: usize,
    kinds: &[SubgoalKind],
    reading: Reading,
    seed: u64,
    side: usize,
) -> Result<EpisodeRuns, WalkError<Infallible>> {
    let cases = subgoal_cases(source, k, kinds)?;
    let runs = cases
        .iter()
        .map(|case| perturbed_run(case, seed, side))
        .collect();
    let goals = source.goals(k)?;
    let instructions = (0..goals.len())
        .map(|a| {
            cases.iter().fold(Vec::new(), |mut per_subgoal, case| {
                per_subgoal.resize(case.subgoal + 1, None);
                per_subgoal[case.subgoal] = case
                    .instructions
                    .get(a)
                    .cloned()
                    .flatten()
                    .map(|t| reading.policy_text(&t, &goals[a]));
                per_subgoal
            })
        })
        .collect();
    Ok(EpisodeRuns {
        key: source.key(k),
        runs,
        instructions,
    })
}

/// The run of `case` from its perturbed start, rendered at `side`; a refused start is the run's
/// problem.
fn perturbed_run(case: &SubgoalCase, seed: u64, side: usize) -> OpenRun {
    let mut run = OpenRun {
        side,
        subgoal: case.subgoal,
        kind: case.kind,
        frames: Vec::new(),
        actions: Vec::new(),
        classes: Vec::new(),
        held: held_class(&case.start),
        object: case.object,
        problem: None,
    };
    let perturbed = match &case.prefix_failure {
        Some(failure) => Err(format!("the expert's prefix failed at {failure}")),
        None => crate::perturb::perturbed_case(case, seed),
    };
    let perturbed = match perturbed {
        Ok(p) => p,
        Err(why) => {
            run.problem = Some(format!("perturbed start: {why}"));
            return run;
        }
    };
    let mut world = perturbed.start.clone();
    let frame = |w: &World| hacr_sim::render_rgb(w, w.agent.pose, side, &w.palette());
    for (step, target) in &perturbed.expert {
        run.frames.push(frame(&world));
        run.actions.push(step.action);
        run.classes.push(step.class);
        let action = match target {
            Some(h) => Action::on_object(step.action, world.object(*h).id.clone()),
            None => Action::plain(step.action),
        };
        // Checked by `perturbed_case`: every step succeeds.
        let _ = world.step(&action);
    }
    run.frames.push(frame(&world));
    run
}

/// The samples of every episode's encoded runs, one per annotation with an instruction; an
/// annotation without one is left out with the reason.
fn gather(per_episode: Vec<EncodedRuns>, skipped: Vec<Skipped>) -> PolicySamples {
    let mut out = PolicySamples {
        skipped,
        ..PolicySamples::default()
    };
    for (runs, left_out) in per_episode {
        out.left_out.extend(left_out);
        for (run, instructions) in runs {
            out.runs += 1;
            out.frames += run.actions.len() + 1;
            let run = Arc::new(run);
            let samples = out.samples.entry(run.kind).or_default();
            for (a, instruction) in instructions.into_iter().enumerate() {
                match instruction {
                    Some(instruction) => samples.push(PolicySample {
                        run: Arc::clone(&run),
                        instruction,
                    }),
                    None => out.left_out.push(LeftOut {
                        key: run.key.clone(),
                        subgoal: run.subgoal,
                        kind: run.kind.short_name().into(),
                        reason: format!(
                            "annotation {a} has no instruction of its own for the subgoal"
                        ),
                    }),
                }
            }
        }
    }
    out
}

type EncodedRuns = (Vec<(RunFrames, Vec<Option<String>>)>, Vec<LeftOut>);

/// Encodes the usable runs of an episode; the others become [`LeftOut`]s.
fn encode_runs(
    episode: EpisodeRuns,
    encoder: &Backbone,
    copies: usize,
    seed: u64,
) -> Result<EncodedRuns, EpisodeError> {
    let mut kept = Vec::new();
    let mut left_out = Vec::new();
    for run in episode.runs {
        if let Some(reason) = run.problem {
            left_out.push(LeftOut {
                key: episode.key.clone(),
                subgoal: run.subgoal,
                kind: run.kind.short_name().into(),
                reason,
            });
            continue;
        }
        let frames: Vec<&RgbFrame> = run.frames.iter().collect();
        let features = (0..copies)
            .map(|copy| {
                let shuffle = ChannelShuffle::for_trajectory(seed, &episode.key, copy);
                let maps = encoder.encode(&frames, shuffle)?;
                Ok(maps
                    .flatten_all()
                    .and_then(|m| m.to_vec1::<f32>())
                    .map_err(PolicyError::from)?)
            })
            .collect::<Result<Vec<_>, EpisodeError>>()?;
        let instructions = episode
            .instructions
            .iter()
            .map(|a| a.get(run.subgoal).cloned().flatten())
            .collect();
        kept.push((
            RunFrames {
                key: episode.key.clone(),
                subgoal: run.subgoal,
                kind: run.kind,
                actions: run.actions,
                classes: run.classes,
                held: run.held,
                object: run.object,
                features,
            },
            instructions,
        ));
    }
    Ok((kept, left_out))
}

/// The flat baseline's training samples (the paper's Table 2b): one run per episode holding
/// every expert action, navigation included, with the ego frame before each action and after
/// the last (labelled STOP), and one sample per annotation whose instruction is the goal and
/// every step-by-step instruction concatenated ([`flat_text`]); all are filed under
/// `GotoLocation` in [`PolicySamples::samples`]. An episode with an interaction whose record
/// names no usable target, or whose expert action fails, is left out with the reason.
pub fn flat_samples(
    source: &Source,
    episodes: &[usize],
    encoder: &Backbone,
    copies: usize,
    seed: u64,
    progress: &dyn Progress,
) -> Result<PolicySamples, EpisodeError> {
    progress.phase(
        "rendering and encoding the experts' whole episodes",
        episodes.len() as u64,
    );
    let walked = each_episode(source, episodes, progress, |k| {
        let side = encoder.view_side();
        let mut run = OpenRun {
            side,
            subgoal: 0,
            kind: SubgoalKind::Goto,
            frames: Vec::new(),
            actions: Vec::new(),
            classes: Vec::new(),
            held: ObjectClass::BACKGROUND,
            object: ObjectClass::BACKGROUND,
            problem: None,
        };
        source
            .walk(k, |state| {
                if run.problem.is_some() {
                    return Ok::<(), Infallible>(());
                }
                let Some(action) = state.action else {
                    // The final state: where STOP is the label.
                    run.frames.push(state.rgb_view(View::Ego, side));
                    return Ok(());
                };
                if action.is_navigation() {
                    run.frames.push(state.rgb_view(View::Ego, side));
                    run.actions.push(action);
                    run.classes.push(ObjectClass::BACKGROUND);
                } else {
                    run.push(state, action);
                }
                Ok(())
            })
            .map_err(WalkError::widen)?;
        if run.problem.is_none() && run.frames.len() != run.actions.len() + 1 {
            run.problem = Some("the walk gave no final state".into());
        }
        let texts: Vec<Option<String>> = source
            .descriptions(k)
            .map_err(WalkError::Visit)?
            .iter()
            .map(|d| Some(flat_text(d)))
            .collect();
        let episode = EpisodeRuns {
            key: source.key(k),
            runs: vec![run],
            instructions: texts.into_iter().map(|t| vec![t]).collect(),
        };
        encode_runs(episode, encoder, copies.max(1), seed).map_err(WalkError::Visit)
    });
    let (per_episode, skipped) = walked?;
    Ok(gather(per_episode, skipped))
}

/// One interaction subgoal to evaluate: the world the expert's prefix leaves, the expert's own
/// run of it and the condition that judges it.
#[derive(Debug, Clone)]
pub struct SubgoalCase {
    /// The episode.
    pub key: String,
    /// The episode's task type.
    pub task_type: Option<TaskType>,
    /// The subgoal's index in the plan.
    pub subgoal: usize,
    /// Its type.
    pub kind: SubgoalKind,
    /// The world when the subgoal starts.
    pub start: World,
    /// The plan's object for the subgoal's subtask: the target class of the first interaction
    /// after its GotoLocation (what the OEM's oracle gives the agent).
    pub object: ObjectClass,
    /// The expert's steps of the subgoal, with the objects they aim at.
    pub expert: Vec<(PolicyStep, Option<ObjectHandle>)>,
    /// The first failed step of the expert's prefix, when one failed.
    pub prefix_failure: Option<String>,
    /// The subgoal's condition, or why it cannot be had from the expert's run.
    pub condition: Result<SubgoalCondition, String>,
    /// Each annotation's instruction for the subgoal.
    pub instructions: Vec<Option<String>>,
    /// Each annotation's goal sentence.
    pub goals: Vec<String>,
}

impl SubgoalCase {
    /// The invocation of the case's policy on `instruction`: the object the expert's prefix left
    /// in hand, and the subtask's object.
    pub fn invocation<'a>(&self, instruction: &'a str) -> Invocation<'a> {
        Invocation {
            instruction,
            held: held_class(&self.start),
            object: self.object,
        }
    }
}

/// Walks episode `k` and returns its subgoals of `kinds`, each with the world it starts in.
pub fn subgoal_cases(
    source: &Source,
    k: usize,
    kinds: &[SubgoalKind],
) -> Result<Vec<SubgoalCase>, WalkError<Infallible>> {
    let mut cases: Vec<SubgoalCase> = Vec::new();
    let mut first_failure: Option<String> = None;
    let key = source.key(k);
    let mut subtask = SubtaskObject::default();
    source.walk(k, |state| {
        subtask.see(state);
        let opens = cases.last().is_none_or(|c| c.subgoal != state.subgoal);
        if opens && kinds.contains(&state.subgoal_kind) && state.action.is_some() {
            cases.push(SubgoalCase {
                key: key.clone(),
                task_type: state.episode.task_type,
                subgoal: state.subgoal,
                kind: state.subgoal_kind,
                start: state.world.clone(),
                object: subtask.object(state),
                expert: Vec::new(),
                prefix_failure: first_failure.clone(),
                condition: Err(String::new()),
                instructions: Vec::new(),
                goals: Vec::new(),
            });
        }
        if let (Some(case), Some(action)) = (cases.last_mut(), state.action) {
            if case.subgoal == state.subgoal {
                let class = state
                    .interaction
                    .map_or(ObjectClass::BACKGROUND, |i| i.class);
                let target = state.interaction.and_then(|i| i.target);
                case.expert.push((PolicyStep { action, class }, target));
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
    for case in &mut cases {
        case.goals.clone_from(&goals);
        let run: Vec<(LowAction, Option<ObjectHandle>)> =
            case.expert.iter().map(|(s, t)| (s.action, *t)).collect();
        case.condition = SubgoalCondition::from_expert(case.kind, &case.start, &run);
        case.instructions = instructions
            .iter()
            .map(|a| a.get(case.subgoal).cloned().flatten())
            .collect();
    }
    Ok(cases)
}

/// How the masks of an evaluation are had.
#[derive(Debug, Clone)]
pub enum Masking<M> {
    /// Perfect perception and choice: for the predicted class, the instance the subgoal acts
    /// on; else the largest visible instance of the class. Isolates the policy.
    Target,
    /// A masker (the oracle, a learned or an external one), one clone per worker, with
    /// ALFRED's instance rule.
    Masker(M),
}

/// How an evaluated invocation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum SubgoalEnd {
    /// The subgoal's condition held after an action: a success.
    ConditionMet,
    /// The policy said STOP with the condition unmet.
    Stopped,
    /// The invocation's step cap.
    StepCap,
    /// 10 failed actions.
    FailedActions,
    /// 10 failed actions, every one for want of an instance of the predicted class.
    NoInstance,
}

/// Who failed, at a miss: the first place the policy left the expert's run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum Miss {
    /// STOP before the expert's run was over.
    EarlyStop,
    /// Another action than the expert's at that step.
    WrongAction,
    /// The expert's action, another class.
    WrongClass,
    /// The right action and class, but no instance of the class was found.
    NoInstance,
    /// The right action and class, but the mask selects another object than the expert's.
    OtherObject,
    /// The policy followed the expert's run and still missed (an action failed, say).
    Other,
}

/// The outcome of one evaluated invocation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubgoalOutcome {
    /// The episode.
    pub key: String,
    /// The subgoal's index in the plan.
    pub subgoal: usize,
    /// The annotation whose instruction the policy read.
    pub annotation: usize,
    /// The subgoal type.
    pub kind: String,
    /// The episode's task type.
    pub task_type: Option<String>,
    /// How it ended.
    pub end: SubgoalEnd,
    /// Who failed, for a miss.
    pub miss: Option<Miss>,
    /// Actions the policy took (failed ones included, STOP not).
    pub steps: usize,
    /// Failed actions among them.
    pub failures: usize,
    /// The expert's actions of the subgoal.
    pub expert_steps: usize,
    /// The policy's actions, with their classes.
    pub actions: Vec<String>,
}

impl SubgoalOutcome {
    /// Whether the subgoal was done.
    pub fn success(&self) -> bool {
        self.end == SubgoalEnd::ConditionMet
    }

    /// ALFRED's path weight: min(1, expert length / policy length).
    pub fn path_weight(&self) -> f64 {
        (self.expert_steps as f64 / self.steps.max(1) as f64).min(1.0)
    }
}

/// A case that was not evaluated, and why (the expert's prefix failed, no condition could be
/// had): counted apart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NotEvaluated {
    /// The episode.
    pub key: String,
    /// The subgoal.
    pub subgoal: usize,
    /// Its type.
    pub kind: String,
    /// Why.
    pub reason: String,
}

/// Runs one invocation of `policy` on `case` with `instruction`, masks from `masker`.
pub fn run_case<M: ObjectMasker>(
    case: &SubgoalCase,
    condition: &SubgoalCondition,
    annotation: usize,
    instruction: &str,
    policy: &mut dyn InteractionPolicy,
    masker: &mut M,
    max_failures: usize,
) -> Result<SubgoalOutcome, EpisodeError> {
    let internal = |what: &str, e: &dyn std::fmt::Display| {
        EpisodeError::Invalid(format!(
            "{} subgoal {}: {what}: {e}",
            case.key, case.subgoal
        ))
    };
    let (mut env, mut observation) = case_environment(case, policy.max_steps(), max_failures)
        .map_err(|e| internal("reset", &e))?;
    policy
        .reset(case.invocation(instruction))
        .map_err(|e| internal("policy reset", &e))?;
    let mut choice = InstanceChoice::new(0.0);
    let (mut steps, mut failures, mut no_instance) = (0, 0, 0);
    let mut miss = None;
    let mut actions = Vec::new();
    let end = loop {
        let step = policy
            .act(&observation)
            .map_err(|e| internal("policy", &e))?;
        let expert = case.expert.get(steps);
        if step.action == LowAction::Stop {
            if expert.is_some() {
                miss.get_or_insert(Miss::EarlyStop);
            }
            break SubgoalEnd::Stopped;
        }
        let world = env.oracle().map_err(|e| internal("world", &e))?;
        let aimed = aim(&step, expert, &observation, world, masker, &mut choice)
            .map_err(|e| internal("masker", &e))?;
        if let Some(first) = aimed.miss {
            miss.get_or_insert(first);
        }
        actions.push(aimed.text);
        let result = env.step(&aimed.action).map_err(|e| internal("step", &e))?;
        steps += 1;
        if let Some(failure) = &result.observation.failure {
            failures += 1;
            if aimed.no_mask && *failure == ActionFailure::MaskSelectsNothing {
                no_instance += 1;
            }
        }
        if condition.holds(env.oracle().map_err(|e| internal("world", &e))?) {
            break SubgoalEnd::ConditionMet;
        }
        match result.status {
            EpisodeStatus::Running => observation = result.observation,
            EpisodeStatus::OutOfSteps => break SubgoalEnd::StepCap,
            _ if no_instance == failures => break SubgoalEnd::NoInstance,
            _ => break SubgoalEnd::FailedActions,
        }
    };
    let success = end == SubgoalEnd::ConditionMet;
    Ok(SubgoalOutcome {
        key: case.key.clone(),
        subgoal: case.subgoal,
        annotation,
        kind: case.kind.short_name().into(),
        task_type: case.task_type.map(|t| t.alfred_name().to_string()),
        end,
        miss: (!success).then(|| miss.unwrap_or(Miss::Other)),
        steps,
        failures,
        expert_steps: case.expert.len(),
        actions,
    })
}

/// A policy's step as it goes to the environment.
struct Aimed {
    action: Action,
    /// No instance of the class was chosen.
    no_mask: bool,
    /// How the step departs from the expert's, if it does.
    miss: Option<Miss>,
    /// The step in words, for the outcome's actions.
    text: String,
}

/// `step` aimed in `world`: a move as it is (a policy that moves), an interaction through
/// `masker`'s instances of its class with ALFRED's choice rule.
fn aim<M: ObjectMasker>(
    step: &PolicyStep,
    expert: Option<&(PolicyStep, Option<ObjectHandle>)>,
    observation: &Observation,
    world: &World,
    masker: &mut M,
    choice: &mut InstanceChoice,
) -> Result<Aimed, M::Error> {
    if step.action.is_navigation() {
        return Ok(Aimed {
            action: Action::plain(step.action),
            no_mask: false,
            miss: step_miss(step, expert),
            text: format!("{:?}", step.action),
        });
    }
    let masks = masker.instances(observation, step.class)?;
    let mask = choice.choose(step.class, &masks);
    Ok(Aimed {
        miss: step_miss(step, expert).or_else(|| mask_miss(world, &mask, expert)),
        text: format!("{:?} {}", step.action, step.class.name()),
        no_mask: mask.is_none(),
        action: masked_action(step.action, &mask),
    })
}

/// An environment in the world the expert's prefix leaves for `case`, with the ground-truth
/// instances in its observations and a budget of `max_steps` steps and `max_failures` failed
/// actions, and its first observation.
fn case_environment(
    case: &SubgoalCase,
    max_steps: usize,
    max_failures: usize,
) -> Result<(SimEnvironment, Observation), hacr_sim::EnvError> {
    let budget = Budget {
        max_steps,
        max_failures,
    };
    let mut env = SimEnvironment::new(FRAME_SIZE)
        .with_budget(budget)
        .with_instances();
    let episode = SimEpisode {
        task_id: case.key.clone(),
        world: case.start.clone(),
        task: None,
        annotations: Vec::new(),
        expert: None,
    };
    let observation = env.reset(&episode)?;
    Ok((env, observation))
}

/// The interaction `kind` aimed at `mask` (an empty mask when no instance was chosen, which
/// the environment refuses as selecting nothing).
fn masked_action(kind: LowAction, mask: &Option<Mask>) -> Action {
    Action {
        kind,
        target: Some(InteractionTarget::Mask(
            mask.clone().unwrap_or_else(|| Mask::empty(FRAME_SIZE)),
        )),
    }
}

/// How a policy's step departs from the expert's at the same point, if it does: another
/// action (or any action past the expert's last), or another class.
fn step_miss(
    step: &PolicyStep,
    expert: Option<&(PolicyStep, Option<ObjectHandle>)>,
) -> Option<Miss> {
    match expert {
        Some((e, _)) if e.action != step.action => Some(Miss::WrongAction),
        Some((e, _)) if e.class != step.class && !e.action.is_navigation() => {
            Some(Miss::WrongClass)
        }
        None => Some(Miss::WrongAction),
        _ => None,
    }
}

/// How the mask chosen for a step misses the expert's target in `world`, if it does: no
/// instance chosen, or one that selects another object.
fn mask_miss(
    world: &World,
    mask: &Option<Mask>,
    expert: Option<&(PolicyStep, Option<ObjectHandle>)>,
) -> Option<Miss> {
    match (mask, expert) {
        (None, _) => Some(Miss::NoInstance),
        (Some(m), Some((_, target))) => {
            let frame = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
            (resolve_mask(world, m, &frame) != *target).then_some(Miss::OtherObject)
        }
        _ => None,
    }
}

/// The paper's Table 6: subgoal success rates (%) of its interaction policies in seen rooms, in
/// the order of [`SubgoalKind::INTERACTIONS`]; the mean is 86 seen and 75 unseen.
pub const PAPER_TABLE6_SEEN: [(SubgoalKind, f64); 7] = [
    (SubgoalKind::Pickup, 82.0),
    (SubgoalKind::Put, 90.0),
    (SubgoalKind::Cool, 95.0),
    (SubgoalKind::Heat, 85.0),
    (SubgoalKind::Clean, 81.0),
    (SubgoalKind::Slice, 73.0),
    (SubgoalKind::Toggle, 97.0),
];

/// The paper's Table 6 means: seen, unseen.
pub const PAPER_TABLE6_MEANS: (f64, f64) = (86.0, 75.0);

/// What an evaluation runs.
#[derive(Debug, Clone)]
pub struct SubgoalEvalOptions {
    /// The subgoal types evaluated.
    pub kinds: Vec<SubgoalKind>,
    /// Failed actions that end an invocation (ALFRED: 10).
    pub max_failures: usize,
    /// Annotations evaluated per subgoal (`None`: all, as ALFRED does).
    pub annotations: Option<usize>,
    /// What the policies read for their instruction: the reading they were trained with
    /// ([`crate::policy_jobs::RunPolicies::reading`]).
    pub reading: Reading,
    /// Where each subgoal starts: ALFRED's (the expert's pose) or perturbed.
    pub start: Start,
}

/// The figures of one group of invocations.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SubgoalFigures {
    /// Invocations evaluated.
    pub evals: usize,
    /// Invocations whose condition held.
    pub successes: usize,
    /// Successes over evaluations.
    pub sr: f64,
    /// Path-length-weighted SR: sum of success x weight x expert length over the sum of expert
    /// lengths.
    pub plw_sr: f64,
    /// How they ended.
    pub ends: BTreeMap<SubgoalEnd, usize>,
    /// Who failed at the misses.
    pub misses: BTreeMap<Miss, usize>,
    /// Cases not evaluated (the expert's prefix failed, ...).
    pub not_evaluated: usize,
}

impl SubgoalFigures {
    fn of<'a>(
        outcomes: impl Iterator<Item = &'a SubgoalOutcome>,
        not_evaluated: usize,
    ) -> SubgoalFigures {
        let mut f = SubgoalFigures {
            not_evaluated,
            ..SubgoalFigures::default()
        };
        let (mut weighted, mut lengths) = (0.0, 0.0);
        for o in outcomes {
            f.evals += 1;
            *f.ends.entry(o.end).or_default() += 1;
            if let Some(m) = o.miss {
                *f.misses.entry(m).or_default() += 1;
            }
            let length = o.expert_steps as f64;
            lengths += length;
            if o.success() {
                f.successes += 1;
                weighted += o.path_weight() * length;
            }
        }
        f.sr = f.successes as f64 / f.evals.max(1) as f64;
        f.plw_sr = weighted / lengths.max(1.0);
        f
    }
}

/// An evaluation's report: per subgoal type and per task type, every outcome, and every case
/// counted apart.
#[derive(Debug, Clone, Serialize)]
pub struct SubgoalReport {
    /// The split (`None` for procedural episodes).
    pub split: Option<String>,
    /// The masker mode.
    pub masker: String,
    /// Per subgoal type.
    pub per_type: BTreeMap<String, SubgoalFigures>,
    /// Per task type, then subgoal type.
    pub per_task_type: BTreeMap<String, BTreeMap<String, SubgoalFigures>>,
    /// Mean of the types' SR (types with evaluations).
    pub mean_sr: f64,
    /// Every evaluated invocation.
    pub outcomes: Vec<SubgoalOutcome>,
    /// Cases counted apart, with reasons.
    pub not_evaluated: Vec<NotEvaluated>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
}

impl SubgoalReport {
    /// Gathers outcomes into per-type figures.
    pub fn new(
        split: Option<String>,
        masker: String,
        outcomes: Vec<SubgoalOutcome>,
        not_evaluated: Vec<NotEvaluated>,
        skipped: Vec<Skipped>,
    ) -> SubgoalReport {
        let apart = |kind: &str| not_evaluated.iter().filter(|n| n.kind == kind).count();
        let mut per_type = BTreeMap::new();
        let mut per_task_type: BTreeMap<String, BTreeMap<String, SubgoalFigures>> = BTreeMap::new();
        for kind in SubgoalKind::INTERACTIONS {
            let name = kind.short_name();
            let of_kind = || outcomes.iter().filter(move |o| o.kind == name);
            if of_kind().next().is_none() && apart(name) == 0 {
                continue;
            }
            per_type.insert(name.to_string(), SubgoalFigures::of(of_kind(), apart(name)));
            let tasks: std::collections::BTreeSet<String> =
                of_kind().filter_map(|o| o.task_type.clone()).collect();
            for task in tasks {
                let figures = SubgoalFigures::of(
                    of_kind().filter(|o| o.task_type.as_ref() == Some(&task)),
                    0,
                );
                per_task_type
                    .entry(task)
                    .or_default()
                    .insert(name.to_string(), figures);
            }
        }
        let evaluated: Vec<f64> = per_type
            .values()
            .filter(|f| f.evals > 0)
            .map(|f| f.sr)
            .collect();
        SubgoalReport {
            split,
            masker,
            mean_sr: evaluated.iter().sum::<f64>() / evaluated.len().max(1) as f64,
            per_type,
            per_task_type,
            outcomes,
            not_evaluated,
            skipped,
        }
    }

    /// Per subgoal type: evaluations, SR, PLW-SR, the paper's Table 6 (seen), the end reasons
    /// and the misses' attribution.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "subgoal",
            "evals",
            "SR",
            "PLW SR",
            "paper (seen)",
            "condition met",
            "STOP unmet",
            "cap",
            "failed actions",
            "no instance",
            "misses: early STOP / action / class / no instance / other object / other",
            "not evaluated",
        ]);
        let paper: BTreeMap<&str, f64> = PAPER_TABLE6_SEEN
            .iter()
            .map(|(k, v)| (k.short_name(), *v))
            .collect();
        let ordered = SubgoalKind::INTERACTIONS
            .iter()
            .filter_map(|k| self.per_type.get_key_value(k.short_name()));
        for (name, f) in ordered {
            let end = |e: SubgoalEnd| f.ends.get(&e).copied().unwrap_or(0).to_string();
            let miss = |m: Miss| f.misses.get(&m).copied().unwrap_or(0).to_string();
            table.row([
                name.clone(),
                f.evals.to_string(),
                percent(f.sr),
                percent(f.plw_sr),
                paper
                    .get(name.as_str())
                    .map_or("-".into(), |v| format!("{v:.0}")),
                end(SubgoalEnd::ConditionMet),
                end(SubgoalEnd::Stopped),
                end(SubgoalEnd::StepCap),
                end(SubgoalEnd::FailedActions),
                end(SubgoalEnd::NoInstance),
                [
                    Miss::EarlyStop,
                    Miss::WrongAction,
                    Miss::WrongClass,
                    Miss::NoInstance,
                    Miss::OtherObject,
                    Miss::Other,
                ]
                .map(miss)
                .join(" / "),
                f.not_evaluated.to_string(),
            ]);
        }
        table.row([
            "mean".to_string(),
            self.per_type
                .values()
                .map(|f| f.evals)
                .sum::<usize>()
                .to_string(),
            percent(self.mean_sr),
            String::new(),
            format!("{:.0}", PAPER_TABLE6_MEANS.0),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            self.not_evaluated.len().to_string(),
        ]);
        table
    }

    /// SR per task type and subgoal type.
    pub fn task_table(&self) -> Table {
        let kinds: Vec<&str> = SubgoalKind::INTERACTIONS
            .iter()
            .map(|k| k.short_name())
            .filter(|k| self.per_type.contains_key(*k))
            .collect();
        let mut header = vec!["task type"];
        header.extend(kinds.iter().copied());
        let mut table = Table::new(&header);
        for (task, per) in &self.per_task_type {
            let mut row = vec![task.clone()];
            row.extend(kinds.iter().map(|k| {
                per.get(*k)
                    .map_or("-".into(), |f| format!("{} of {}", percent(f.sr), f.evals))
            }));
            table.row(row);
        }
        table
    }

    /// What `eval-subgoal` prints: the masks, SR per subgoal type and per task type.
    pub fn summary(&self) -> String {
        format!(
            "{}masks: {}\n{}\nSR per task type:\n{}",
            skipped_lines(&self.skipped),
            self.masker,
            self.table(),
            self.task_table()
        )
    }

    /// The JSON report: `{"split", "masker", "per_type": {"Pickup": {"evals", "successes",
    /// "sr", "plw_sr", ...}}, "mean_sr", "per_task_type", "paper_table6_seen", "not_evaluated",
    /// "skipped", "outcomes"}`.
    pub fn to_json(&self) -> serde_json::Value {
        let paper: BTreeMap<&str, f64> = PAPER_TABLE6_SEEN
            .iter()
            .map(|(k, v)| (k.short_name(), *v / 100.0))
            .collect();
        serde_json::json!({
            "split": self.split,
            "masker": self.masker,
            "per_type": self.per_type,
            "mean_sr": self.mean_sr,
            "per_task_type": self.per_task_type,
            "paper_table6_seen": paper,
            "paper_table6_means": {"seen": PAPER_TABLE6_MEANS.0 / 100.0, "unseen": PAPER_TABLE6_MEANS.1 / 100.0},
            "not_evaluated": self.not_evaluated,
            "skipped": self.skipped,
            "outcomes": self.outcomes,
        })
    }
}

/// A fresh policy for a case, one call per invocation (clones of a trained policy share its
/// weights; [`expert_policy`] replays the case's own expert run).
pub type PolicyFactory<'a> =
    dyn Fn(&SubgoalCase) -> Result<Box<dyn InteractionPolicy + Send>, EpisodeError> + Sync + 'a;

/// The expert's own run of a case as a policy: the ceiling the replicas allow.
pub fn expert_policy(
    case: &SubgoalCase,
) -> Result<Box<dyn InteractionPolicy + Send>, EpisodeError> {
    let steps = case.expert.iter().map(|(s, _)| *s).collect();
    Ok(Box::new(ExpertReplay::new(steps)))
}

/// ALFRED's subgoal evaluation of the subgoals of `options.kinds` in `episodes` of `source`:
/// for each subgoal and annotation, the expert's prefix replayed, then a fresh invocation of the
/// type's policy from `policy_for`, its masks from `masking`. Cases whose prefix failed are
/// counted apart with their reasons; every other one is an outcome.
pub fn eval_subgoals<M>(
    source: &Source,
    episodes: &[usize],
    options: &SubgoalEvalOptions,
    policy_for: &PolicyFactory<'_>,
    masking: &Masking<M>,
    masker_name: &str,
    progress: &dyn Progress,
) -> Result<SubgoalReport, EpisodeError>
where
    M: ObjectMasker + Clone + Send + Sync,
{
    progress.phase("evaluating subgoals", episodes.len() as u64);
    let per_episode = each_episode(source, episodes, progress, |k| {
        let cases = subgoal_cases(source, k, &options.kinds).map_err(WalkError::widen)?;
        let mut outcomes = Vec::new();
        let mut apart = Vec::new();
        for case in &cases {
            evaluate_case(
                case,
                options,
                policy_for,
                masking,
                &mut outcomes,
                &mut apart,
            )
            .map_err(WalkError::Visit)?;
        }
        Ok((outcomes, apart))
    });
    let (per_episode, skipped) = per_episode?;
    let (mut outcomes, mut apart) = (Vec::new(), Vec::new());
    for (o, a) in per_episode {
        outcomes.extend(o);
        apart.extend(a);
    }
    let absent: Vec<&str> = options
        .kinds
        .iter()
        .map(|k| k.short_name())
        .filter(|k| !outcomes.iter().any(|o| o.kind == *k) && !apart.iter().any(|n| n.kind == *k))
        .collect();
    // Asked for types none of which the episodes hold (a split without the type, say).
    if absent.len() == options.kinds.len() {
        return Err(EpisodeError::Invalid(format!(
            "{} of {} hold no {} subgoal to evaluate",
            episodes.len(),
            source.describe(),
            absent.join(", ")
        )));
    }
    Ok(SubgoalReport::new(
        source.split().map(str::to_string),
        masker_name.to_string(),
        outcomes,
        apart,
        skipped,
    ))
}

/// Evaluates every annotation of one case, or counts it apart.
fn evaluate_case<M>(
    case: &SubgoalCase,
    options: &SubgoalEvalOptions,
    policy_for: &PolicyFactory<'_>,
    masking: &Masking<M>,
    outcomes: &mut Vec<SubgoalOutcome>,
    apart: &mut Vec<NotEvaluated>,
) -> Result<(), EpisodeError>
where
    M: ObjectMasker + Clone,
{
    let not = |reason: String| NotEvaluated {
        key: case.key.clone(),
        subgoal: case.subgoal,
        kind: case.kind.short_name().into(),
        reason,
    };
    if let Some(failure) = &case.prefix_failure {
        apart.push(not(format!("the expert's prefix failed at {failure}")));
        return Ok(());
    }
    let condition = match &case.condition {
        Ok(c) => *c,
        Err(why) => {
            apart.push(not(format!("no condition: {why}")));
            return Ok(());
        }
    };
    let case = &match options.start.apply(case) {
        Ok(c) => c,
        Err(why) => {
            apart.push(not(format!("the perturbed start is refused: {why}")));
            return Ok(());
        }
    };
    let limit = options.annotations.unwrap_or(usize::MAX);
    for (a, instruction) in case.instructions.iter().enumerate().take(limit) {
        let Some(instruction) = instruction else {
            apart.push(not(format!(
                "annotation {a} has no instruction of its own for the subgoal"
            )));
            continue;
        };
        let goal = case.goals.get(a).map_or("", String::as_str);
        let instruction = &options.reading.policy_text(instruction, goal);
        let mut policy = policy_for(case)?;
        let outcome = match masking {
            Masking::Target => {
                let targets = case
                    .expert
                    .iter()
                    .filter_map(|(_, t)| t.map(|h| h.instance_id()));
                let mut masker = TargetMasker::new(targets.collect());
                run_case(
                    case,
                    &condition,
                    a,
                    instruction,
                    policy.as_mut(),
                    &mut masker,
                    options.max_failures,
                )?
            }
            Masking::Masker(m) => {
                let mut masker = m.clone();
                run_case(
                    case,
                    &condition,
                    a,
                    instruction,
                    policy.as_mut(),
                    &mut masker,
                    options.max_failures,
                )?
            }
        };
        outcomes.push(outcome);
    }
    Ok(())
}
