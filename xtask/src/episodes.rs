//! Expert episodes for the perception commands: ALFRED's replayed experts by split, or the
//! expert planner in procedural episodes when no ALFRED root is given.

use hacr_sim::{replay_observing, replay_visiting, World};
use hacr_types::{InteractionTarget, ObjectClass};

use std::sync::Arc;

use crate::common::{load_replicas, resolve_data};

/// What a state of an expert episode is followed by.
#[derive(Debug, Clone, Copy)]
pub struct StateInfo {
    /// Index of the action taken from this state (the number of actions at the final state).
    pub step: usize,
    /// The class of the next interaction's target (for a navigation state, the object the
    /// OEM is asked for), `None` after the last interaction.
    pub next_target: Option<ObjectClass>,
    /// Whether the action taken from this state is a navigation action.
    pub navigating: bool,
}

/// For each action and the final state: the class of the next interaction's target at or
/// after it.
fn next_targets(targets: &[Option<ObjectClass>]) -> Vec<Option<ObjectClass>> {
    let mut out = vec![None; targets.len() + 1];
    for i in (0..targets.len()).rev() {
        out[i] = targets[i].or(out[i + 1]);
    }
    out
}

/// One expert episode, ready to run.
enum Episode<'a> {
    Replica {
        plan: &'a hacr_sim::FloorPlan,
        t: &'a hacr_alfred::Trajectory,
    },
    Procedural {
        world: World,
        /// The expert's actions with the index of the subgoal each belongs to.
        actions: Vec<(usize, hacr_types::Action)>,
    },
}

/// Where expert frames come from: the replayed experts of an ALFRED split, or the expert
/// planner in procedural episodes (without `--alfred`).
pub enum Source {
    Replicas {
        replicas: Arc<hacr_sim::Replicas>,
        split: String,
    },
    Procedural {
        seed: u64,
    },
}

impl Source {
    pub fn open(
        alfred: Option<&std::path::Path>,
        split: &str,
        seed: u64,
    ) -> anyhow::Result<Source> {
        if alfred.is_none() && std::env::var_os("ALFRED_ROOT").is_none() {
            eprintln!(
                "note: no --alfred and no ALFRED_ROOT: using procedural episodes (series seed \
                 {seed}) and the expert planner instead of ALFRED's replayed experts"
            );
            return Ok(Source::Procedural { seed });
        }
        let data = resolve_data(alfred, false)?;
        Ok(Source::Replicas {
            replicas: Arc::new(load_replicas(&data)?),
            split: split.to_string(),
        })
    }

    /// The same episodes' source for another split (procedural: another series).
    pub fn other_split(&self, split: &str, seed: u64) -> Source {
        match self {
            Source::Replicas { replicas, .. } => Source::Replicas {
                replicas: Arc::clone(replicas),
                split: split.to_string(),
            },
            Source::Procedural { .. } => Source::Procedural { seed },
        }
    }

    /// Whether the episodes are ALFRED's.
    pub fn is_alfred(&self) -> bool {
        matches!(self, Source::Replicas { .. })
    }

    /// A name for episode `k`: the trajectory key, or `procedural-<series>-<k>`.
    pub fn key(&self, k: usize) -> String {
        match self {
            Source::Replicas { replicas, split } => replicas
                .trajectories(split)
                .map(|all| all[k].key.clone())
                .unwrap_or_default(),
            Source::Procedural { seed } => format!("procedural-{seed}-{k}"),
        }
    }

    /// `n` episodes spread evenly over the source (all of them for 0, which a procedural
    /// series refuses), so every floor plan and task type is represented.
    pub fn spread(&self, n: usize) -> anyhow::Result<Vec<usize>> {
        Ok(match (n, self.len()?) {
            (0, None) => anyhow::bail!("0 (all) episodes needs --alfred"),
            (n, None) => (0..n).collect(),
            (n, Some(all)) => spread_over(&(0..all).collect::<Vec<_>>(), n),
        })
    }

    /// Episodes available; `None` for a procedural series, which is as long as asked.
    pub fn len(&self) -> anyhow::Result<Option<usize>> {
        Ok(match self {
            Source::Replicas { replicas, split } => Some(replicas.trajectories(split)?.len()),
            Source::Procedural { .. } => None,
        })
    }

    pub fn describe(&self) -> String {
        match self {
            Source::Replicas { split, .. } => format!("trajectories of {split}"),
            Source::Procedural { seed } => format!("procedural episodes of series {seed}"),
        }
    }

    /// Episode `k`: a recorded trajectory in its rebuilt floor plan, or a procedural world
    /// with the expert planner's actions (`None` when the planner fails).
    fn episode(&self, k: usize) -> Option<Episode<'_>> {
        match self {
            Source::Replicas { replicas, split } => {
                let t = &replicas.trajectories(split).ok()?[k];
                let plan = replicas
                    .plan(t.scene.scene_num)
                    .expect("every trajectory's floor plan is rebuilt");
                Some(Episode::Replica { plan, t })
            }
            Source::Procedural { seed } => {
                let episode = hacr_sim::procedural_episode(*seed, k)?;
                let mut planned = episode.world.clone();
                let expert = hacr_sim::run_expert(&mut planned, &episode.task).ok()?;
                Some(Episode::Procedural {
                    world: episode.world,
                    actions: expert.actions,
                })
            }
        }
    }

    /// Runs episode `k` and calls `visit(world, subgoal, target)` before each of its
    /// interactions, with the index of the subgoal the interaction belongs to (one invocation of
    /// an interaction policy) and the object the expert aims at (`None` when a replay finds none
    /// of the recorded class).
    pub fn visit_interactions(
        &self,
        k: usize,
        mut visit: impl FnMut(&World, usize, Option<hacr_sim::ObjectHandle>),
    ) {
        match self.episode(k) {
            Some(Episode::Replica { plan, t }) => {
                replay_visiting(plan, t, t.low_actions.len(), |world, step, aimed| {
                    visit(world, t.low_actions[step].high_idx, aimed)
                });
            }
            Some(Episode::Procedural { mut world, actions }) => {
                for (subgoal, action) in &actions {
                    if let Some(InteractionTarget::ObjectId(id)) = &action.target {
                        visit(&world, *subgoal, world.find(id));
                    }
                    let _ = world.step(action);
                }
            }
            None => {}
        }
    }

    /// Runs episode `k` and calls `visit(world, info)` at every state the expert acts from and
    /// at the final one.
    pub fn visit_states(&self, k: usize, mut visit: impl FnMut(&World, StateInfo)) {
        match self.episode(k) {
            Some(Episode::Replica { plan, t }) => {
                let targets: Vec<Option<ObjectClass>> = t
                    .low_actions
                    .iter()
                    .map(|s| {
                        s.target_id()
                            .filter(|_| !s.action.is_navigation())
                            .and_then(|id| ObjectClass::from_object_id(id).ok())
                    })
                    .collect();
                let next = next_targets(&targets);
                replay_observing(plan, t, |world, step| {
                    let navigating = t
                        .low_actions
                        .get(step)
                        .is_some_and(|s| s.action.is_navigation());
                    visit(
                        world,
                        StateInfo {
                            step,
                            next_target: next[step],
                            navigating,
                        },
                    );
                });
            }
            Some(Episode::Procedural { mut world, actions }) => {
                let targets: Vec<Option<ObjectClass>> = actions
                    .iter()
                    .map(|(_, a)| match &a.target {
                        Some(InteractionTarget::ObjectId(id)) => {
                            world.find(id).map(|h| world.object(h).class)
                        }
                        _ => None,
                    })
                    .collect();
                let next = next_targets(&targets);
                for (step, (_, action)) in actions.iter().enumerate() {
                    let navigating = action.kind.is_navigation();
                    visit(
                        &world,
                        StateInfo {
                            step,
                            next_target: next[step],
                            navigating,
                        },
                    );
                    let _ = world.step(action);
                }
                let step = actions.len();
                visit(
                    &world,
                    StateInfo {
                        step,
                        next_target: None,
                        navigating: false,
                    },
                );
            }
            None => {}
        }
    }
}

/// `n` of `pool` spread evenly (all of it for 0).
pub fn spread_over(pool: &[usize], n: usize) -> Vec<usize> {
    let take = if n == 0 {
        pool.len()
    } else {
        n.min(pool.len())
    };
    (0..take).map(|j| pool[j * pool.len() / take]).collect()
}
