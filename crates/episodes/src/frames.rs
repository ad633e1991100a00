//! The frames path: the five views of a state rendered at the side the encoder reads, then
//! encoded; and its benchmark against the first path's settings (five 300x300 frames with
//! depth and instance ids, box-averaged to the encoder's input, encoded through candle's graph),
//! which share today's renderer (one face list per panorama, frustum culling): the ratio leaves
//! out what the renderer itself gained.

use std::time::Instant;

use hacr_sim::{panorama, panorama_rgb, World};
use hacr_types::{Panorama, RgbFrame, FRAME_SIZE};
use hacr_vision::{
    encoder_pixels, Backbone, ChannelShuffle, EncoderConfig, Sampling, VisualEncoder,
};
use rayon::prelude::*;
use serde::Serialize;

use crate::{EpisodeError, Progress, Source};

/// The five views of the agent's pose in `world`, rendered at the side `encoder` reads (the
/// RGB only), in hacr-types' one view order.
pub fn encoder_views(world: &World, encoder: &Backbone) -> Panorama<RgbFrame> {
    panorama_rgb(world, encoder.view_side())
}

/// What the frames benchmark measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FramesBenchConfig {
    /// States timed (their five views each).
    pub states: usize,
    /// Take every N-th state of an episode.
    pub every: usize,
    /// Frames encoded per batch.
    pub batch: usize,
    /// Timed passes over the states, after one untimed pass.
    pub repeats: usize,
}

impl Default for FramesBenchConfig {
    fn default() -> FramesBenchConfig {
        FramesBenchConfig {
            states: 400,
            every: 3,
            batch: 80,
            repeats: 2,
        }
    }
}

/// Frames per second of one path: rendering alone, encoding alone (frames rendered before),
/// and both as a cache build does them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathTiming {
    /// The side views are rendered at.
    pub side: usize,
    /// Rendering alone.
    pub render_fps: f64,
    /// Encoding alone.
    pub encode_fps: f64,
    /// Rendering and encoding together.
    pub frames_fps: f64,
}

/// The frames benchmark's result: today's path and the first one, measured in one run.
#[derive(Debug, Clone, Serialize)]
pub struct FramesBench {
    /// Where the states came from.
    pub source: String,
    /// States timed.
    pub states: usize,
    /// Episodes that could not be walked (their states are not timed).
    pub skipped: usize,
    /// Frames per pass (five per state).
    pub frames: usize,
    /// Threads of the pool.
    pub threads: usize,
    /// The path the pipeline takes: views rendered at the encoder's input side (RGB only, the
    /// faces shared by the five views), [`Sampling::Point`], encoded frame by frame by the
    /// frozen encoder.
    pub path: PathTiming,
    /// The first path: 300x300 frames with depth and instance ids, [`Sampling::Box`], the
    /// batch encoded through candle's graph.
    pub baseline: PathTiming,
}

impl FramesBench {
    /// Today's path's render-and-encode rate over the first path's.
    pub fn ratio(&self) -> f64 {
        self.path.frames_fps / self.baseline.frames_fps
    }

    /// What `bench frames` prints: the states, the table of both paths and the ratio, for
    /// the best of `repeats` passes.
    pub fn summary(&self, repeats: usize) -> String {
        format!(
            "{} states of {} ({} frames per pass, {} episodes skipped), {} threads, best of {repeats} passes\n{}\ntoday's path renders and encodes {:.0} frames/s, {:.2}x the first path's {:.0}\n",
            self.states,
            self.source,
            self.frames,
            self.skipped,
            self.threads,
            self.table(),
            self.path.frames_fps,
            self.ratio(),
            self.baseline.frames_fps
        )
    }

    /// The JSON of `bench frames`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "bench": "frames",
            "source": self.source,
            "states": self.states,
            "frames": self.frames,
            "threads": self.threads,
            "side": self.path.side,
            "render_fps": self.path.render_fps,
            "encode_fps": self.path.encode_fps,
            "frames_fps": self.path.frames_fps,
            "baseline_side": self.baseline.side,
            "baseline_render_fps": self.baseline.render_fps,
            "baseline_encode_fps": self.baseline.encode_fps,
            "baseline_frames_fps": self.baseline.frames_fps,
            "ratio": self.ratio(),
        })
    }

    /// The human table: one row per path.
    pub fn table(&self) -> hacr_types::Table {
        let mut table = hacr_types::Table::new(&[
            "path",
            "side",
            "render frames/s",
            "encode frames/s",
            "render + encode frames/s",
        ]);
        for (name, t) in [
            ("today's (RGB at the input side, point sampling)", self.path),
            (
                "first settings (300x300, depth, ids, box, graph)",
                self.baseline,
            ),
        ] {
            table.row(vec![
                name.to_string(),
                t.side.to_string(),
                format!("{:.0}", t.render_fps),
                format!("{:.0}", t.encode_fps),
                format!("{:.0}", t.frames_fps),
            ]);
        }
        table
    }
}

/// How one path renders a state's five views.
type Render = fn(&World) -> Vec<RgbFrame>;

fn render_now(world: &World) -> Vec<RgbFrame> {
    panorama_rgb(world, hacr_vision::ENCODER_INPUT)
        .into_array()
        .to_vec()
}

fn render_first(world: &World) -> Vec<RgbFrame> {
    panorama(world, FRAME_SIZE)
        .into_array()
        .into_iter()
        .map(|f| f.into_rgb_frame())
        .collect()
}

/// Times rendering and encoding the five views of states of `episodes` of `source`, by
/// today's path and by the first one, on the current thread pool. The encoders are untrained:
/// the cost does not depend on the weights.
pub fn bench_frames(
    source: &Source,
    episodes: &[usize],
    config: FramesBenchConfig,
    progress: &dyn Progress,
) -> Result<FramesBench, EpisodeError> {
    let (worlds, skipped) = collect_worlds(source, episodes, config, progress);
    if worlds.is_empty() {
        return Err(EpisodeError::Invalid(
            "no state to time: the episodes could not be walked".into(),
        ));
    }
    let point = Backbone::Compact(VisualEncoder::untrained(EncoderConfig::default(), 1)?);
    let first = VisualEncoder::untrained(
        EncoderConfig {
            sampling: Sampling::Box,
            ..EncoderConfig::default()
        },
        1,
    )?;
    // The first path: each frame box-averaged, then the batch through candle's graph.
    let encode_first = |frames: &[&RgbFrame]| -> Result<(), EpisodeError> {
        let pixels = frames
            .iter()
            .map(|f| encoder_pixels(f, ChannelShuffle::IDENTITY, Sampling::Box))
            .collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&[u8]> = pixels.iter().map(Vec::as_slice).collect();
        std::hint::black_box(first.encode_pixels_graph(&refs)?);
        Ok(())
    };
    let encode_now = |frames: &[&RgbFrame]| -> Result<(), EpisodeError> {
        std::hint::black_box(point.encode(frames, ChannelShuffle::IDENTITY)?);
        Ok(())
    };
    progress.phase("timing the frames path", 2);
    let path = time_path(&worlds, render_now, &encode_now, config)?;
    progress.advance(1);
    let baseline = time_path(&worlds, render_first, &encode_first, config)?;
    progress.advance(1);
    Ok(FramesBench {
        source: source.describe(),
        states: worlds.len(),
        skipped,
        frames: worlds.len() * 5,
        threads: rayon::current_num_threads(),
        path,
        baseline,
    })
}

/// The worlds of every `every`-th state of the episodes, up to `states` of them, and how many
/// episodes could not be walked.
fn collect_worlds(
    source: &Source,
    episodes: &[usize],
    config: FramesBenchConfig,
    progress: &dyn Progress,
) -> (Vec<World>, usize) {
    progress.phase("walking the episodes", config.states as u64);
    let mut worlds = Vec::with_capacity(config.states);
    let mut skipped = 0;
    for &k in episodes {
        if worlds.len() >= config.states {
            break;
        }
        let walked = source.walk(k, |state| {
            if worlds.len() < config.states && state.step.is_multiple_of(config.every.max(1)) {
                worlds.push(state.world.clone());
                progress.advance(1);
            }
            Ok::<(), std::convert::Infallible>(())
        });
        skipped += usize::from(walked.is_err());
    }
    (worlds, skipped)
}

/// One path's three rates over `worlds`: the best of `repeats` timed passes each, after an
/// untimed one.
fn time_path(
    worlds: &[World],
    render: Render,
    encode: &(dyn Fn(&[&RgbFrame]) -> Result<(), EpisodeError> + Sync),
    config: FramesBenchConfig,
) -> Result<PathTiming, EpisodeError> {
    let frames = (worlds.len() * 5) as f64;
    let per_batch = (config.batch / 5).max(1);
    let best = |run: &dyn Fn() -> Result<(), EpisodeError>| -> Result<f64, EpisodeError> {
        run()?;
        let mut best = f64::INFINITY;
        for _ in 0..config.repeats.max(1) {
            let started = Instant::now();
            run()?;
            best = best.min(started.elapsed().as_secs_f64());
        }
        Ok(frames / best)
    };
    let render_all = || -> Vec<RgbFrame> { worlds.par_iter().flat_map_iter(render).collect() };
    let render_fps = best(&|| {
        std::hint::black_box(render_all());
        Ok(())
    })?;
    let rendered = render_all();
    let encode_fps = best(&|| {
        for chunk in rendered.chunks(per_batch * 5) {
            let refs: Vec<&RgbFrame> = chunk.iter().collect();
            encode(&refs)?;
        }
        Ok(())
    })?;
    let frames_fps = best(&|| {
        worlds
            .par_chunks(per_batch)
            .try_for_each(|chunk| -> Result<(), EpisodeError> {
                let views: Vec<RgbFrame> = chunk.iter().flat_map(render).collect();
                let refs: Vec<&RgbFrame> = views.iter().collect();
                encode(&refs)
            })
    })?;
    Ok(PathTiming {
        side: worlds.first().map_or(0, |w| render(w)[0].size),
        render_fps,
        encode_fps,
        frames_fps,
    })
}
