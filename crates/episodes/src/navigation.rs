//! The navigation policy's data: every expert episode's navigation steps, one MANIPULATE on
//! the frame of the first interaction after each GotoLocation (hacr-model.md §6; the other
//! interaction steps are dropped), the stop label on the final frame for `mcr_parity`, each
//! subtask's object class and each annotation's subtask texts (hacr-alfred's §4 builder under
//! the ground-truth plan). Features come from the feature cache (ALFRED) or are encoded on the
//! spot (procedural episodes).

use std::collections::BTreeMap;

use hacr_alfred::{subtasks, Reading};
use hacr_master_policy::{trains_stop, MemoryFeatures, NavAction, NavEpisode, NavPreset, NavStep};
use hacr_types::{ObjectClass, SubgoalKind};
use hacr_vision::{Backbone, ChannelShuffle};

use crate::policies::LeftOut;
use crate::samples::each_episode;
use crate::vision::episode_stacks;
use crate::{EpisodeError, Progress, Skipped, Source, State, WalkError};

/// The master's episodes, and everything left out.
#[derive(Debug, Clone, Default)]
pub struct NavEpisodes {
    /// One per walked episode with at least one usable annotation.
    pub episodes: Vec<NavEpisode>,
    /// Annotations (and episodes) left out, with their reasons.
    pub left_out: Vec<LeftOut>,
    /// Episodes that could not be walked.
    pub skipped: Vec<Skipped>,
    /// Per episode, each annotation's subtask texts by the code's rule: what the OEM reads,
    /// whatever [`Reading`] the master reads.
    pub oem_texts: Vec<Vec<Vec<String>>>,
}

impl NavEpisodes {
    /// Labelled steps over all episodes.
    pub fn steps(&self) -> usize {
        self.episodes.iter().map(|e| e.steps.len()).sum()
    }

    /// Annotations over all episodes.
    pub fn annotations(&self) -> usize {
        self.episodes.iter().map(|e| e.annotations.len()).sum()
    }
}

/// What one state of a walk tells the master's labels.
pub(crate) struct Seen {
    step: usize,
    subgoal: usize,
    kind: SubgoalKind,
    navigating: bool,
    acts: bool,
    action: Option<hacr_types::LowAction>,
    next_target: Option<ObjectClass>,
}

impl Seen {
    pub(crate) fn of(state: &State<'_>) -> Seen {
        Seen {
            step: state.step,
            subgoal: state.subgoal,
            kind: state.subgoal_kind,
            navigating: state.navigating(),
            acts: state.action.is_some(),
            action: state.action,
            next_target: state.next_target,
        }
    }
}

/// Walks `episodes` of `source` and labels them for a master of `preset` reading `reading`.
pub fn nav_episodes(
    source: &Source,
    episodes: &[usize],
    preset: NavPreset,
    reading: Reading,
    progress: &dyn Progress,
) -> Result<NavEpisodes, EpisodeError> {
    progress.phase("labelling the experts' navigation", episodes.len() as u64);
    let (per_episode, skipped) = each_episode(source, episodes, progress, |k| {
        let mut seen = Vec::new();
        source
            .walk(k, |state| {
                seen.push(Seen::of(state));
                Ok::<(), std::convert::Infallible>(())
            })
            .map_err(WalkError::widen)?;
        let instructions = source.instructions(k)?;
        let goals = source.goals(k)?;
        Ok::<_, WalkError<EpisodeError>>(label_walk(
            source.key(k),
            &seen,
            &instructions,
            &goals,
            preset,
            reading,
        ))
    })?;
    let mut out = NavEpisodes {
        skipped,
        ..NavEpisodes::default()
    };
    for (episode, left_out) in per_episode {
        out.left_out.extend(left_out);
        if let Some((episode, texts)) = episode {
            out.episodes.push(episode);
            out.oem_texts.push(texts);
        }
    }
    Ok(out)
}

/// An episode labelled for the master, with each annotation's subtask texts by the code's rule
/// (what the OEM reads).
pub(crate) type Labelled = (NavEpisode, Vec<Vec<String>>);

/// Turns one walked episode into a [`NavEpisode`], or says why it cannot be one: each
/// annotation's subtask texts are cut by the code's rule, checked, then read as `reading` says
/// (with the annotation's goal sentence from `goals`). Beside the episode, each kept
/// annotation's texts by the code's rule (what the OEM reads).
pub(crate) fn label_walk(
    key: String,
    seen: &[Seen],
    instructions: &[Vec<Option<String>>],
    goals: &[String],
    preset: NavPreset,
    reading: Reading,
) -> (Option<Labelled>, Vec<LeftOut>) {
    let leave = |subgoal: usize, reason: String| LeftOut {
        key: key.clone(),
        subgoal,
        kind: SubgoalKind::Goto.short_name().into(),
        reason,
    };
    let (plan, gotos) = match plan_of(seen) {
        Ok(plan) => plan,
        Err(reason) => return (None, vec![leave(0, reason.into())]),
    };
    let (objects, steps) = label_steps(seen, &plan, &gotos, preset);
    let mut left_out = Vec::new();
    let objects: Vec<ObjectClass> = objects
        .iter()
        .enumerate()
        .map(|(j, o)| {
            o.unwrap_or_else(|| {
                left_out.push(leave(
                    gotos[j],
                    "no interaction follows the GotoLocation: its object is background".into(),
                ));
                ObjectClass::BACKGROUND
            })
        })
        .collect();
    let read = read_annotations(instructions, &plan, gotos.len(), goals, reading);
    left_out.extend(
        read.refused
            .into_iter()
            .map(|reason| leave(gotos[0], reason)),
    );
    if read.annotations.is_empty() {
        left_out.push(leave(gotos[0], "no usable annotation".into()));
        return (None, left_out);
    }
    let episode = NavEpisode {
        key,
        states: seen.len(),
        subgoals: plan.len(),
        steps,
        objects,
        annotations: read.annotations,
        predicted: Vec::new(),
    };
    (Some((episode, read.oem_texts)), left_out)
}

/// The plan of a walk (each subgoal's type, from the states that belong to it) and the indices
/// of its GotoLocations; or why the walk has none to learn from.
fn plan_of(seen: &[Seen]) -> Result<(Vec<SubgoalKind>, Vec<usize>), &'static str> {
    let mut kinds: BTreeMap<usize, SubgoalKind> = BTreeMap::new();
    for s in seen.iter().filter(|s| s.acts) {
        kinds.entry(s.subgoal).or_insert(s.kind);
    }
    let plan: Vec<SubgoalKind> = kinds.values().copied().collect();
    if kinds.keys().copied().ne(0..plan.len()) {
        return Err("a subgoal of the plan has no state");
    }
    let gotos: Vec<usize> = (0..plan.len())
        .filter(|&i| plan[i] == SubgoalKind::Goto)
        .collect();
    if gotos.is_empty() {
        return Err("the plan has no GotoLocation");
    }
    Ok((plan, gotos))
}

/// The master's labelled steps of a walk of `plan` (whose GotoLocations are `gotos`), and each
/// subtask's object class: the next interaction's target as its GotoLocation begins (`None`
/// when no interaction follows).
fn label_steps(
    seen: &[Seen],
    plan: &[SubgoalKind],
    gotos: &[usize],
    preset: NavPreset,
) -> (Vec<Option<ObjectClass>>, Vec<NavStep>) {
    // The subtask a state reads: the last GotoLocation at or before its subgoal.
    let subtask_of = |subgoal: usize| gotos.iter().filter(|&&g| g <= subgoal).count().max(1) - 1;
    let mut objects = vec![None; gotos.len()];
    let mut steps = Vec::new();
    let mut previous_kind = None;
    for s in seen {
        let j = subtask_of(s.subgoal);
        if s.kind == SubgoalKind::Goto && objects[j].is_none() {
            objects[j] = s.next_target;
        }
        let step = |action: NavAction| NavStep {
            state: s.step,
            action,
            subtask: j,
            subgoal: s.subgoal,
            executed: None,
        };
        if s.navigating && s.kind == SubgoalKind::Goto {
            let action = s.action.expect("a navigating state acts");
            steps.push(step(NavAction::Move(action)));
        } else if s.acts && !s.navigating && previous_kind == Some(SubgoalKind::Goto) {
            steps.push(step(NavAction::Manipulate));
        } else if !s.acts && trains_stop(preset) {
            steps.push(NavStep {
                state: s.step,
                action: NavAction::Stop,
                subtask: gotos.len() - 1,
                subgoal: s.subgoal.min(plan.len().saturating_sub(1)),
                executed: None,
            });
        }
        previous_kind = Some(s.kind);
    }
    (objects, steps)
}

/// The annotations of a walk as the master reads them.
struct ReadAnnotations {
    /// Per kept annotation, its subtask texts as `reading` says.
    annotations: Vec<Vec<String>>,
    /// Per kept annotation, its subtask texts by the code's rule (what the OEM reads).
    oem_texts: Vec<Vec<String>>,
    /// Why each of the others was left out.
    refused: Vec<String>,
}

/// Cuts each annotation's instructions (per subgoal of `plan`) into subtasks by the code's
/// rule and keeps those with one non-empty text per GotoLocation (`gotos` of them), read as
/// `reading` says with the annotation's goal sentence from `goals`.
fn read_annotations(
    instructions: &[Vec<Option<String>>],
    plan: &[SubgoalKind],
    gotos: usize,
    goals: &[String],
    reading: Reading,
) -> ReadAnnotations {
    let mut read = ReadAnnotations {
        annotations: Vec::new(),
        oem_texts: Vec::new(),
        refused: Vec::new(),
    };
    for (a, per_subgoal) in instructions.iter().enumerate() {
        let (texts, text_kinds): (Vec<String>, Vec<SubgoalKind>) = per_subgoal
            .iter()
            .zip(plan)
            .filter_map(|(t, &k)| t.clone().map(|t| (t, k)))
            .unzip();
        let cuts: Vec<hacr_alfred::Subtask> = subtasks(&texts, &text_kinds)
            .into_iter()
            .filter(|s| s.navigates)
            .collect();
        if cuts.len() == gotos && cuts.iter().all(|c| !c.text.trim().is_empty()) {
            let goal = goals.get(a).map_or("", String::as_str);
            read.annotations.push(
                cuts.iter()
                    .map(|c| reading.subtask_text(c, &texts, goal))
                    .collect(),
            );
            read.oem_texts
                .push(cuts.into_iter().map(|c| c.text).collect());
        } else {
            read.refused.push(format!(
                "annotation {a} gives {} GotoLocation instructions for {gotos} GotoLocations",
                cuts.len(),
            ));
        }
    }
    read
}

/// Fills every episode's `predicted` with `oem`'s class for each annotation's subtask texts
/// by the code's rule (`texts`, parallel to `episodes`).
pub fn predict_objects(
    episodes: &mut [NavEpisode],
    texts: &[Vec<Vec<String>>],
    oem: &hacr_master_policy::Oem,
) -> Result<(), EpisodeError> {
    for (e, texts) in episodes.iter_mut().zip(texts) {
        e.predicted = texts
            .iter()
            .map(|texts| oem.predict(texts))
            .collect::<Result<_, _>>()
            .map_err(|err| EpisodeError::Invalid(format!("the OEM on {}: {err}", e.key)))?;
    }
    Ok(())
}

/// The five views of every state of `episodes` encoded by `encoder`, the original and `copies`
/// channel-shuffled copies (drawn per trajectory from `seed`): the features of procedural
/// episodes, which no cache holds.
pub fn encode_episodes(
    source: &Source,
    episodes: &[usize],
    encoder: &Backbone,
    copies: usize,
    seed: u64,
    progress: &dyn Progress,
) -> Result<(MemoryFeatures, Vec<Skipped>), EpisodeError> {
    progress.phase("rendering and encoding five views", episodes.len() as u64);
    let (stacks, skipped) = each_episode(source, episodes, progress, |k| {
        let key = source.key(k);
        let shuffles: Vec<ChannelShuffle> = (0..=copies)
            .map(|copy| ChannelShuffle::for_trajectory(seed, &key, copy))
            .collect();
        // An episode that cannot be walked is skipped, as the labelling skips it.
        let stacks = episode_stacks(source, k, encoder, &shuffles).map_err(|e| match e {
            e @ EpisodeError::NoEpisode { .. } => WalkError::Episode(e),
            e => WalkError::Visit(e),
        })?;
        let stacks = stacks
            .into_iter()
            .map(|t| {
                let (s, v, c, h, w) = t.dims5()?;
                t.reshape((s, v, c, h * w))
            })
            .collect::<candle_core::Result<Vec<_>>>()
            .map_err(|e| WalkError::Visit(hacr_vision::VisionError::from(e).into()))?;
        Ok((key, stacks))
    })?;
    Ok((
        MemoryFeatures {
            channels: encoder.channels(),
            stacks: stacks.into_iter().collect(),
        },
        skipped,
    ))
}
