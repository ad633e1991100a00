//! Perturbed starts of interaction subgoals: the agent set down near, not on, the pose the
//! expert's walk leaves, as the learned master leaves it in the whole agent, and the expert's
//! steps from there (a shortest walk to a pose its first target is visible from, then its
//! interactions). Training samples and the subgoal protocol's `--start perturbed` share it.
//!
//! A start is drawn per case from the seed, the episode's key and the subgoal's index, so an
//! evaluation replays exactly; a start the expert cannot finish from is refused with its
//! reason, and the callers count it apart.

use hacr_interaction_policies::PolicyStep;
use hacr_sim::{is_visible, shortest_path_to};
use hacr_types::{fnv1a_64, Action, LowAction, ObjectClass, SeededRng};

use crate::policies::SubgoalCase;

/// Navigation actions a start is drawn with: up to this many random moves, turns and looks
/// away from the expert's pose.
pub const PERTURB_MOVES: usize = 3;

/// The deepest walk the expert is given back to a pose its first target is visible from.
const PATH_LIMIT: usize = 12;

/// Where the subgoals of an evaluation (or of training runs) start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Start {
    /// Where the expert's walk left the agent (ALFRED's subgoal protocol).
    #[default]
    Expert,
    /// Up to [`PERTURB_MOVES`] random navigation actions away from it, drawn from the seed.
    Perturbed {
        /// Seeds every case's draw (with its episode's key and subgoal).
        seed: u64,
    },
}

impl Start {
    /// `case` as this start gives it: unchanged, or [`perturbed_case`].
    pub fn apply(self, case: &SubgoalCase) -> Result<SubgoalCase, String> {
        match self {
            Start::Expert => Ok(case.clone()),
            Start::Perturbed { seed } => perturbed_case(case, seed),
        }
    }

    /// In words, for reports: `the expert's pose` or `perturbed (seed N)`.
    pub fn describe(self) -> String {
        match self {
            Start::Expert => "the expert's pose".into(),
            Start::Perturbed { seed } => format!("perturbed (seed {seed})"),
        }
    }
}

impl std::str::FromStr for Start {
    type Err = hacr_types::TypesError;

    /// Parses `expert`, `perturbed` (seed 1) or `perturbed:SEED`.
    fn from_str(name: &str) -> Result<Start, Self::Err> {
        let refuse = || {
            hacr_types::TypesError::unknown_option(
                "start",
                name,
                "expert, perturbed or perturbed:SEED",
            )
        };
        match name.split_once(':') {
            None if name == "expert" => Ok(Start::Expert),
            None if name == "perturbed" => Ok(Start::Perturbed { seed: 1 }),
            Some(("perturbed", seed)) => seed
                .parse()
                .map(|seed| Start::Perturbed { seed })
                .map_err(|_| refuse()),
            _ => Err(refuse()),
        }
    }
}

/// `case` from a start drawn under `seed`: the agent moved by one to [`PERTURB_MOVES`] random
/// navigation actions (a blocked one leaves it where it is; a draw that ends on the expert's
/// own pose is drawn again), and the expert's steps from there: the shortest walk to a pose its
/// first target is visible from, then its interactions. Refused, with the reason, when the
/// expert's steps name no first target, no such pose is near enough, or an interaction fails
/// or the subgoal's condition does not hold after them.
pub fn perturbed_case(case: &SubgoalCase, seed: u64) -> Result<SubgoalCase, String> {
    let condition = case.condition.as_ref().map_err(Clone::clone)?;
    let target = case
        .expert
        .first()
        .and_then(|(_, t)| *t)
        .ok_or("the expert's first step names no target")?;
    let stream = fnv1a_64(format!("{}/{}", case.key, case.subgoal).as_bytes());
    let mut rng = SeededRng::derive(seed, stream);
    let mut start = case.start.clone();
    for _ in 0..8 {
        start = case.start.clone();
        for _ in 0..=rng.below(PERTURB_MOVES) {
            let action = LowAction::NAVIGATION[rng.below(LowAction::NAVIGATION.len())];
            let _ = start.step(&Action::plain(action));
        }
        if start.agent.pose != case.start.agent.pose {
            break;
        }
    }
    if start.agent.pose == case.start.agent.pose {
        return Err("no draw left the expert's pose".into());
    }
    let mut scratch = start.clone();
    let walk = shortest_path_to(
        &start,
        start.agent.pose,
        |pose| {
            scratch.agent.pose = pose;
            is_visible(&scratch, target)
        },
        PATH_LIMIT,
    )
    .ok_or_else(|| {
        format!("no pose within {PATH_LIMIT} actions of the perturbed start sees the target")
    })?;
    let mut expert: Vec<_> = walk
        .into_iter()
        .map(|action| {
            let step = PolicyStep {
                action,
                class: ObjectClass::BACKGROUND,
            };
            (step, None)
        })
        .collect();
    expert.extend(case.expert.iter().cloned());
    let mut world = start.clone();
    for (i, (step, target)) in expert.iter().enumerate() {
        let action = match target {
            Some(h) => Action::on_object(step.action, world.object(*h).id.clone()),
            None => Action::plain(step.action),
        };
        world
            .step(&action)
            .map_err(|e| format!("the expert's step {i} ({:?}) fails: {e}", step.action))?;
    }
    if !condition.holds(&world) {
        return Err("the subgoal's condition does not hold after the expert's steps".into());
    }
    Ok(SubgoalCase {
        start,
        expert,
        ..case.clone()
    })
}
