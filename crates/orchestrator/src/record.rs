//! What one episode leaves behind: one line of `episodes.jsonl`, enough to score it, to see
//! where it failed and to replay its actions.

use serde::{Deserialize, Serialize};

use hacr_sim::EpisodeResult;
use hacr_types::TaskType;

use crate::LookAround;

/// Why an episode ended: exactly one reason each (P5), and every episode counts in SR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum EndReason {
    /// Every goal condition holds at the end.
    Success,
    /// The PCC's plan breaks the grammar (with `pcc_grammar = off`), or no plan keeps it.
    InvalidPlan,
    /// The step cap came while the master's last MANIPULATE had been turned back by the gate.
    GateMiss,
    /// The failure cap came with a last failure for want of an instance of the asked class.
    NoInstance,
    /// The step cap (ALFRED: 1,000).
    StepCap,
    /// The failure cap (ALFRED: 10 failed actions).
    FailCap,
    /// Every subtask was done (for the flat baseline: its policy said STOP) and the goal is
    /// not met.
    PlanExhausted,
    /// An error of a level or of the harness, recorded with its message.
    Internal,
}

impl EndReason {
    /// Every reason, in report order.
    pub const ALL: [EndReason; 8] = [
        EndReason::Success,
        EndReason::InvalidPlan,
        EndReason::GateMiss,
        EndReason::NoInstance,
        EndReason::StepCap,
        EndReason::FailCap,
        EndReason::PlanExhausted,
        EndReason::Internal,
    ];
}

/// How one invocation of an interaction policy ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum InvocationEnd {
    /// The policy said STOP: control returns to the plan as a success (A.1; the simulator's
    /// verdict is recorded beside it).
    Stopped,
    /// An action failed in the simulator.
    ActionFailed,
    /// No instance of the asked class was found.
    NoInstance,
    /// The ego features did not change (`nochange_fail`).
    NoChange,
    /// The invocation's own step cap.
    Cap,
    /// The episode's budget ran out during the invocation.
    Budget,
}

/// One invocation of an interaction policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InvocationRecord {
    /// The plan item (instruction index) it ran for.
    pub item: usize,
    /// The subgoal type.
    pub kind: String,
    /// The subtask it belongs to.
    pub subtask: usize,
    /// Its position in the MANIPULATE's chain (0 first).
    pub link: usize,
    /// The class of the object the agent carried when it started, by the agent's own record
    /// (its Pickups and Puts that did not fail), as the policy was told; `None` empty-handed.
    #[serde(default)]
    pub held: Option<String>,
    /// The plan's object the policy was told: the OEM's class of the subtask (or its
    /// oracle's); `None` without one.
    #[serde(default)]
    pub object: Option<String>,
    /// Actions it sent.
    pub steps: usize,
    /// How it ended.
    pub end: InvocationEnd,
    /// Whether the expert's subgoal of this item holds in the world afterwards (the
    /// simulator's outcome, P9); `None` when the item matches no subgoal of the expert's plan.
    pub condition_met: Option<bool>,
}

/// The first thing that went wrong in an episode.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum FirstFailure {
    /// A MANIPULATE turned back by the gate.
    GateMiss,
    /// An interaction found no instance of its class (a mask failure).
    NoInstance,
    /// An interaction's mask chose another object than the expert's (a mask failure).
    OtherObject,
    /// A navigation action failed.
    NavigationFailed,
    /// An interaction action failed in the simulator.
    InteractionFailed,
}

impl FirstFailure {
    /// Whether the failure is the masker's (another object chosen, no instance).
    pub fn is_mask(&self) -> bool {
        matches!(self, FirstFailure::NoInstance | FirstFailure::OtherObject)
    }
}

/// One action as the simulator received it, with the object it acted on: what ALFRED's
/// leaderboard files hold.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ApiAction {
    /// ALFRED's name of the action (`MoveAhead`, `PickupObject`, ...).
    pub action: String,
    /// The objectId an interaction resolved to, when it resolved to one (the receptacle of a
    /// PutObject).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_id: Option<String>,
    /// The subtask being worked on.
    #[serde(default)]
    pub subtask: usize,
    /// The plan item (instruction index) an interaction served; `None` for navigation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub item: Option<usize>,
    /// The held object's objectId, for a PutObject.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held: Option<String>,
    /// Why the simulator refused it, if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// Seconds an episode spent in each level: a measurement of the machine, not a result, so
/// records that differ only here are equal (a resumed run equals an uninterrupted one).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct LevelTimes {
    /// Walking the expert (once per trajectory, charged to its first episode run).
    pub expert: f64,
    /// Rendering the four side views of the panorama.
    pub render: f64,
    /// Encoding the five views for the master.
    pub encode: f64,
    /// The master's steps.
    pub master: f64,
    /// The PCC and the OEM.
    pub language: f64,
    /// The interaction policies' steps (their own ego encoding included).
    pub policies: f64,
    /// The masker (and resolving its masks to objects for the record).
    pub masker: f64,
    /// The simulator's steps (each renders the new ego view).
    pub simulator: f64,
}

impl PartialEq for LevelTimes {
    fn eq(&self, _: &LevelTimes) -> bool {
        true
    }
}

impl LevelTimes {
    /// The sum of two.
    pub fn add(&self, o: &LevelTimes) -> LevelTimes {
        LevelTimes {
            expert: self.expert + o.expert,
            render: self.render + o.render,
            encode: self.encode + o.encode,
            master: self.master + o.master,
            language: self.language + o.language,
            policies: self.policies + o.policies,
            masker: self.masker + o.masker,
            simulator: self.simulator + o.simulator,
        }
    }

    /// Each level's name and seconds.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("expert walk", self.expert),
            ("rendering (side views)", self.render),
            ("encoding (master's views)", self.encode),
            ("master", self.master),
            ("PCC + OEM", self.language),
            ("interaction policies", self.policies),
            ("masker", self.masker),
            ("simulator steps", self.simulator),
        ]
    }
}

/// The target pixels under which an object counts as small (masker.md's 1,600, 29% of
/// ALFRED's interactions).
pub const SMALL_TARGET_PIXELS: usize = 1600;

/// The masker's misses in one episode, each judged against the simulator's own instances: the
/// attribution the learned masker's row is read by.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MaskMisses {
    /// Gates a learned masker passed while the simulator's frame shows no instance of the
    /// subtask's object.
    pub gate_false_positive: usize,
    /// Gates a learned masker turned back while the simulator's frame shows one.
    pub gate_false_negative: usize,
    /// Interactions whose chosen mask selects another object than the expert's target.
    pub wrong_instance: usize,
    /// Of the wrong instances, those whose object is of another class than the one asked for
    /// (the masker named something else that class); the rest are another instance of the
    /// right class, which may still do.
    #[serde(default)]
    pub other_class: usize,
    /// Interactions for which no instance of the class was found.
    pub no_instance: usize,
    /// Of the wrong and missing instances, those whose expert target shows in the frame but
    /// covers fewer than [`SMALL_TARGET_PIXELS`] pixels.
    pub small_target: usize,
}

impl MaskMisses {
    /// The counts in [`MaskMisses::NAMES`]' order.
    pub fn counts(&self) -> [usize; 6] {
        [
            self.gate_false_positive,
            self.gate_false_negative,
            self.wrong_instance,
            self.other_class,
            self.no_instance,
            self.small_target,
        ]
    }

    /// The names of [`MaskMisses::counts`].
    pub const NAMES: [&'static str; 6] = [
        "gate false positive",
        "gate false negative",
        "wrong instance",
        "of another class",
        "no instance",
        "small target",
    ];

    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &MaskMisses) {
        self.gate_false_positive += other.gate_false_positive;
        self.gate_false_negative += other.gate_false_negative;
        self.wrong_instance += other.wrong_instance;
        self.other_class += other.other_class;
        self.no_instance += other.no_instance;
        self.small_target += other.small_target;
    }
}

/// Everything recorded of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// `<key>#<annotation>`: unique in a split.
    pub id: String,
    /// The trajectory key.
    pub key: String,
    /// ALFRED's task id (`trial_...`), what leaderboard files name.
    pub task_id: String,
    /// Its index in the split (or procedural series).
    pub index: usize,
    /// The annotation read.
    pub annotation: usize,
    /// The task type (ALFRED's name).
    pub task_type: Option<String>,
    /// The episode's own seed, from the global one (P7).
    pub seed: u64,
    /// Why it ended.
    pub end: EndReason,
    /// The error of an `Internal` end, or the broken rule of an `InvalidPlan`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// Goal conditions met at the end (`s`).
    pub satisfied: usize,
    /// Goal conditions of the task (`ts`).
    pub total: usize,
    /// The expert's actions (`L*`).
    pub expert_steps: usize,
    /// Actions the agent sent, side views included when they are counted (`T`).
    pub actions: usize,
    /// The budget's step count (actions, +1 per MANIPULATE, +2 per gate miss, side views when
    /// counted).
    pub steps: usize,
    /// Failed actions.
    pub failures: usize,
    /// The plan the agent ran (one label per instruction).
    pub plan: Vec<String>,
    /// The ground-truth plan.
    pub plan_truth: Vec<String>,
    /// The object class of each subtask the master read.
    pub objects: Vec<String>,
    /// The ground-truth object class of each GotoLocation.
    pub objects_truth: Vec<String>,
    /// Subtasks completed.
    pub subtasks_done: usize,
    /// Every interaction invocation.
    pub invocations: Vec<InvocationRecord>,
    /// The master's MANIPULATE requests.
    pub manipulates: usize,
    /// MANIPULATEs the gate turned back.
    pub gate_misses: usize,
    /// Loop detections of the loop escape module.
    pub loops: usize,
    /// Steps obstruction evasion changed.
    pub evasions: usize,
    /// The first thing that went wrong, if anything did.
    pub first_failure: Option<FirstFailure>,
    /// The masker's misses (episodes recorded before the field existed read none).
    #[serde(default)]
    pub mask_misses: MaskMisses,
    /// Every gate's score with a learned masker, what [`crate::GateCalibration`] chooses the
    /// threshold on (none recorded with the simulator's instances).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gate_scores: Vec<crate::GateScore>,
    /// How the side views were paid for (reported with every result, P15).
    pub look_around: LookAround,
    /// Every action sent, in order.
    pub api_actions: Vec<ApiAction>,
    /// Seconds spent per level (ignored by equality).
    #[serde(default)]
    pub timing: LevelTimes,
}

impl EpisodeRecord {
    /// Whether the episode succeeded.
    pub fn success(&self) -> bool {
        self.end == EndReason::Success
    }

    /// The episode as ALFRED's metrics read it (`None` without a task type).
    pub fn result(&self) -> Option<EpisodeResult> {
        let task_type = self
            .task_type
            .as_deref()
            .and_then(|n| TaskType::from_alfred(n).ok())?;
        Some(EpisodeResult {
            task_type,
            satisfied: self.satisfied,
            total: self.total,
            expert_steps: self.expert_steps,
            steps: self.actions,
        })
    }
}
