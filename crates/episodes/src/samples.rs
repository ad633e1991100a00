//! The samples the perception levels train on, built from expert episodes: the segmenter's
//! interaction frames, the region classifier's proposals and choices, the encoder's
//! pre-training views and the presence probe's navigation frames.

use std::collections::BTreeSet;

use rayon::prelude::*;

use hacr_mask_rcnn_adapter::regions::{region_query, region_samples, RegionQuery, RegionSample};
use hacr_mask_rcnn_adapter::segmenter::cell_labels;
use hacr_mask_rcnn_adapter::{LearnedMasker, SegSample};
use hacr_sim::{resolve_mask, Frame, World};
use hacr_types::{SeededRng, View};
use hacr_vision::{
    encoder_pixels, occupancy, AuxSample, ChannelShuffle, ProbeFrame, Sampling, CELLS,
};

use crate::{EpisodeError, Progress, Skipped, Source, State, WalkError};

/// Items built from some episodes, and the episodes that could not be walked.
#[derive(Debug, Clone)]
pub struct Built<T> {
    /// What was built, episode after episode in the order asked.
    pub items: Vec<T>,
    /// The episodes skipped, with their reasons.
    pub skipped: Vec<Skipped>,
}

/// Runs `per_episode` on each of `episodes` in parallel and gathers the results in order,
/// advancing `progress` after each episode. An episode that cannot be walked is listed in the
/// skipped ones with its reason; a visitor's error stops the whole job.
pub(crate) fn each_episode<T: Send, E: Send>(
    source: &Source,
    episodes: &[usize],
    progress: &dyn Progress,
    per_episode: impl Fn(usize) -> Result<T, WalkError<E>> + Sync,
) -> Result<(Vec<T>, Vec<Skipped>), E> {
    let results: Vec<Result<Result<T, String>, E>> = episodes
        .par_iter()
        .map(|&k| {
            let out = match per_episode(k) {
                Ok(t) => Ok(Ok(t)),
                Err(WalkError::Episode(e)) => Ok(Err(e.to_string())),
                Err(WalkError::Visit(e)) => Err(e),
            };
            progress.advance(1);
            out
        })
        .collect();
    let mut items = Vec::new();
    let mut skipped = Vec::new();
    for (&k, result) in episodes.iter().zip(results) {
        match result? {
            Ok(t) => items.push(t),
            Err(reason) => skipped.push(Skipped {
                key: source.key(k),
                reason,
            }),
        }
    }
    Ok((items, skipped))
}

/// What `pick` makes of each state of `episodes` (in a phase named `phase`), flattened in
/// order; `pick` is given the episode's index and the state.
fn per_state<T: Send>(
    source: &Source,
    episodes: &[usize],
    phase: &str,
    progress: &dyn Progress,
    pick: impl Fn(usize, &State<'_>) -> Option<T> + Sync,
) -> Built<T> {
    progress.phase(phase, episodes.len() as u64);
    let built = each_episode(source, episodes, progress, |k| {
        let mut out = Vec::new();
        source.walk(k, |state| {
            out.extend(pick(k, state));
            Ok::<(), std::convert::Infallible>(())
        })?;
        Ok(out)
    });
    match built {
        Ok((items, skipped)) => Built {
            items: items.into_iter().flatten().collect(),
            skipped,
        },
        Err(never) => match never {},
    }
}

/// Whether the masker trains on `state`'s ego view: every interaction's, and with
/// `navigation_every` above 0 every that-many-th navigation state's too (views like those the
/// agent's gate asks about, most of them without the object it looks for).
fn masker_frame(state: &State<'_>, navigation_every: usize) -> bool {
    state.interaction.is_some()
        || (navigation_every > 0
            && state.navigating()
            && state.step.is_multiple_of(navigation_every))
}

/// The segmenter's training frames: the ego view at every interaction of `episodes` (and at
/// every `navigation_every`-th navigation state, 0 for none), with its per-cell classes and,
/// when `boundaries`, which cells border another instance of their class.
pub fn segmenter_samples(
    source: &Source,
    episodes: &[usize],
    (boundaries, navigation_every): (bool, usize),
    progress: &dyn Progress,
) -> Built<SegSample> {
    per_state(
        source,
        episodes,
        "rendering frames",
        progress,
        |_, state| {
            if !masker_frame(state, navigation_every) {
                return None;
            }
            let frame = state.frame();
            let truth = frame.instance_frame(state.world);
            Some(SegSample::new(frame.into_rgb_frame(), &truth, boundaries))
        },
    )
}

/// The region classifier's training set: every proposal the segmenter of `masker` makes at the
/// interactions of some episodes, and one choice per interaction whose target some proposal
/// selects.
#[derive(Debug, Clone)]
pub struct RegionSet {
    /// The proposals, episode after episode.
    pub samples: Vec<RegionSample>,
    /// The choices, their proposals indexing `samples`.
    pub queries: Vec<RegionQuery>,
    /// The episodes skipped.
    pub skipped: Vec<Skipped>,
}

/// The proposals of one state the masker trains on ([`masker_frame`]), and the choice of an
/// interaction's.
fn state_regions(
    (masker, navigation_every): (&LearnedMasker, usize),
    state: &State<'_>,
    samples: &mut Vec<RegionSample>,
    queries: &mut Vec<RegionQuery>,
) -> Result<(), hacr_mask_rcnn_adapter::MaskerError> {
    if !masker_frame(state, navigation_every) {
        return Ok(());
    }
    let frame = state.frame();
    let rgb = frame.rgb_frame();
    let (probs, regions) = masker.proposals(&rgb)?;
    let truth = frame.instance_frame(state.world);
    let first = samples.len();
    samples.extend(region_samples(&probs, &rgb, &regions, &cell_labels(&truth)));
    if let Some(target) = state.interaction.and_then(|i| i.target) {
        let selects = |m: &hacr_types::Mask| resolve_mask(state.world, m, &frame) == Some(target);
        let target = (target.instance_id(), state.world.object(target).class);
        queries.extend(region_query(
            &truth,
            target,
            &regions,
            &samples[first..],
            first,
            selects,
        ));
    }
    Ok(())
}

/// [`RegionSet`] of `episodes`: the proposals at every interaction (and every
/// `navigation_every`-th navigation state, 0 for none).
pub fn region_set(
    source: &Source,
    episodes: &[usize],
    masker: (&LearnedMasker, usize),
    progress: &dyn Progress,
) -> Result<RegionSet, EpisodeError> {
    progress.phase("proposing regions", episodes.len() as u64);
    let (per_episode, skipped) = each_episode(source, episodes, progress, |k| {
        let (mut samples, mut queries) = (Vec::new(), Vec::new());
        source.walk(k, |state| {
            state_regions(masker, state, &mut samples, &mut queries).map_err(|e| {
                EpisodeError::Masker {
                    key: state.episode.key.clone(),
                    source: Box::new(e),
                }
            })
        })?;
        Ok((samples, queries))
    })?;
    let (mut samples, mut queries) = (Vec::new(), Vec::new());
    for (episode_samples, episode_queries) in per_episode {
        let offset = samples.len();
        queries.extend(episode_queries.into_iter().map(|q| RegionQuery {
            proposals: q.proposals.iter().map(|j| j + offset).collect(),
            ..q
        }));
        samples.extend(episode_samples);
    }
    Ok(RegionSet {
        samples,
        queries,
        skipped,
    })
}

/// The object class (vocabulary index, 0 for none) at every pixel of a frame of `world`.
fn pixel_classes(world: &World, frame: &Frame) -> Vec<u32> {
    frame.instance_frame(world).pixel_classes()
}

/// The view drawn for state `step` of episode `k`.
fn drawn_view(seed: u64, k: usize, step: usize) -> View {
    View::ALL[SeededRng::derive(seed, (k as u64) << 20 | step as u64).below(5)]
}

/// The encoder's pre-training frames: at every `every`-th state of each episode, one of the
/// five views (drawn from `seed`), brought to the encoder's input by `sampling`, with the
/// per-cell class occupancy of its instances.
pub fn aux_samples(
    source: &Source,
    episodes: &[usize],
    every: usize,
    seed: u64,
    sampling: Sampling,
    progress: &dyn Progress,
) -> Built<AuxSample> {
    let phase = format!("rendering {}", source.describe());
    per_state(source, episodes, &phase, progress, |k, state| {
        if !state.step.is_multiple_of(every.max(1)) {
            return None;
        }
        let frame = state.view(drawn_view(seed, k, state.step));
        Some(AuxSample {
            pixels: encoder_pixels(&frame.rgb_frame(), ChannelShuffle::IDENTITY, sampling)
                .expect("rendered frames are 300x300"),
            occupied: occupancy(&pixel_classes(state.world, &frame), frame.size),
        })
    })
}

/// The presence probe's frames: the ego view at every `every`-th navigation state of each
/// episode (brought to the encoder's input by `sampling`), the classes present in it and the
/// class of the next interaction's target.
pub fn probe_frames(
    source: &Source,
    episodes: &[usize],
    every: usize,
    sampling: Sampling,
    progress: &dyn Progress,
) -> Built<ProbeFrame> {
    let phase = format!("probe frames of {}", source.describe());
    per_state(source, episodes, &phase, progress, |_, state| {
        if !state.navigating() || !state.step.is_multiple_of(every.max(1)) {
            return None;
        }
        let frame = state.frame();
        let occupied = occupancy(&pixel_classes(state.world, &frame), frame.size);
        let present: BTreeSet<u16> = occupied.iter().map(|&i| i / CELLS as u16).collect();
        Some(ProbeFrame {
            pixels: encoder_pixels(&frame.rgb_frame(), ChannelShuffle::IDENTITY, sampling)
                .expect("rendered frames are 300x300"),
            present: present.into_iter().collect(),
            target: state.next_target.map(|c| c.index() as u16),
        })
    })
}
