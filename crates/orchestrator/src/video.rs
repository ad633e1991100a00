//! Episodes as animated GIFs: a recorded episode's actions replayed in its replica (by the
//! objectIds its masks resolved to, so the world goes exactly as it went), each frame with the
//! step, the action, the subtask or plan item it served and the object its mask chose tinted.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgba, RgbaImage};

use hacr_episodes::Source;
use hacr_sim::{render, SimEnvironment};
use hacr_types::{Action, Budget, Environment, InteractionTarget, LowAction, Mask, FRAME_SIZE};

use crate::record::{ApiAction, EpisodeRecord};
use crate::truth::EpisodeTruth;
use crate::OrchestratorError;

/// Rows of the caption band under each frame.
const BAND: u32 = 36;

/// The classic 5x7 LCD glyphs (public domain), one byte per column, bit 0 the top row, for
/// ASCII 32 (space) to 95 (`_`); lower case is drawn as upper case.
const GLYPHS: [[u8; 5]; 64] = [
    [0x00, 0x00, 0x00, 0x00, 0x00],
    [0x00, 0x00, 0x5F, 0x00, 0x00],
    [0x00, 0x07, 0x00, 0x07, 0x00],
    [0x14, 0x7F, 0x14, 0x7F, 0x14],
    [0x24, 0x2A, 0x7F, 0x2A, 0x12],
    [0x23, 0x13, 0x08, 0x64, 0x62],
    [0x36, 0x49, 0x55, 0x22, 0x50],
    [0x00, 0x05, 0x03, 0x00, 0x00],
    [0x00, 0x1C, 0x22, 0x41, 0x00],
    [0x00, 0x41, 0x22, 0x1C, 0x00],
    [0x08, 0x2A, 0x1C, 0x2A, 0x08],
    [0x08, 0x08, 0x3E, 0x08, 0x08],
    [0x00, 0x50, 0x30, 0x00, 0x00],
    [0x08, 0x08, 0x08, 0x08, 0x08],
    [0x00, 0x60, 0x60, 0x00, 0x00],
    [0x20, 0x10, 0x08, 0x04, 0x02],
    [0x3E, 0x51, 0x49, 0x45, 0x3E],
    [0x00, 0x42, 0x7F, 0x40, 0x00],
    [0x42, 0x61, 0x51, 0x49, 0x46],
    [0x21, 0x41, 0x45, 0x4B, 0x31],
    [0x18, 0x14, 0x12, 0x7F, 0x10],
    [0x27, 0x45, 0x45, 0x45, 0x39],
    [0x3C, 0x4A, 0x49, 0x49, 0x30],
    [0x01, 0x71, 0x09, 0x05, 0x03],
    [0x36, 0x49, 0x49, 0x49, 0x36],
    [0x06, 0x49, 0x49, 0x29, 0x1E],
    [0x00, 0x36, 0x36, 0x00, 0x00],
    [0x00, 0x56, 0x36, 0x00, 0x00],
    [0x00, 0x08, 0x14, 0x22, 0x41],
    [0x14, 0x14, 0x14, 0x14, 0x14],
    [0x41, 0x22, 0x14, 0x08, 0x00],
    [0x02, 0x01, 0x51, 0x09, 0x06],
    [0x32, 0x49, 0x79, 0x41, 0x3E],
    [0x7E, 0x11, 0x11, 0x11, 0x7E],
    [0x7F, 0x49, 0x49, 0x49, 0x36],
    [0x3E, 0x41, 0x41, 0x41, 0x22],
    [0x7F, 0x41, 0x41, 0x22, 0x1C],
    [0x7F, 0x49, 0x49, 0x49, 0x41],
    [0x7F, 0x09, 0x09, 0x01, 0x01],
    [0x3E, 0x41, 0x41, 0x51, 0x32],
    [0x7F, 0x08, 0x08, 0x08, 0x7F],
    [0x00, 0x41, 0x7F, 0x41, 0x00],
    [0x20, 0x40, 0x41, 0x3F, 0x01],
    [0x7F, 0x08, 0x14, 0x22, 0x41],
    [0x7F, 0x40, 0x40, 0x40, 0x40],
    [0x7F, 0x02, 0x04, 0x02, 0x7F],
    [0x7F, 0x04, 0x08, 0x10, 0x7F],
    [0x3E, 0x41, 0x41, 0x41, 0x3E],
    [0x7F, 0x09, 0x09, 0x09, 0x06],
    [0x3E, 0x41, 0x51, 0x21, 0x5E],
    [0x7F, 0x09, 0x19, 0x29, 0x46],
    [0x46, 0x49, 0x49, 0x49, 0x31],
    [0x01, 0x01, 0x7F, 0x01, 0x01],
    [0x3F, 0x40, 0x40, 0x40, 0x3F],
    [0x1F, 0x20, 0x40, 0x20, 0x1F],
    [0x7F, 0x20, 0x18, 0x20, 0x7F],
    [0x63, 0x14, 0x08, 0x14, 0x63],
    [0x03, 0x04, 0x78, 0x04, 0x03],
    [0x61, 0x51, 0x49, 0x45, 0x43],
    [0x00, 0x7F, 0x41, 0x41, 0x00],
    [0x02, 0x04, 0x08, 0x10, 0x20],
    [0x00, 0x41, 0x41, 0x7F, 0x00],
    [0x04, 0x02, 0x01, 0x02, 0x04],
    [0x40, 0x40, 0x40, 0x40, 0x40],
];

/// Draws `text` at (`x`, `y`) in white, each glyph pixel a 1x1 dot, 6 pixels per character.
pub fn draw_text(image: &mut RgbaImage, x: u32, y: u32, text: &str) {
    for (i, ch) in text.chars().enumerate() {
        let code = ch.to_ascii_uppercase() as u32;
        let glyph = GLYPHS[(code.clamp(32, 95) - 32) as usize];
        for (col, bits) in glyph.iter().enumerate() {
            for row in 0..7 {
                if bits >> row & 1 == 1 {
                    let (px, py) = (x + 6 * i as u32 + col as u32, y + row);
                    if px < image.width() && py < image.height() {
                        image.put_pixel(px, py, Rgba([255, 255, 255, 255]));
                    }
                }
            }
        }
    }
}

/// What one action served, for its caption.
fn serving(record: &EpisodeRecord, a: &ApiAction) -> String {
    match a.item {
        Some(item) => format!(
            "plan item {item}: {}",
            record.plan.get(item).map_or("?", String::as_str)
        ),
        None => format!("subtask {}: navigation", a.subtask),
    }
}

/// The frames of `record`'s episode (of `source`): the start, then the state after each action.
pub fn episode_frames(
    source: &Source,
    record: &EpisodeRecord,
) -> Result<Vec<RgbaImage>, OrchestratorError> {
    let truth = EpisodeTruth::of(source, record.index)?;
    let mut env = SimEnvironment::new(FRAME_SIZE).with_budget(Budget {
        max_steps: usize::MAX,
        max_failures: usize::MAX,
    });
    let bad = |e: hacr_sim::EnvError| OrchestratorError::Config(format!("{}: {e}", record.id));
    env.reset(&truth.episode).map_err(bad)?;
    let mut frames = vec![picture(
        &env,
        [
            format!("{} start", record.id),
            record.task_type.clone().unwrap_or_default(),
        ],
        None,
    )];
    let total = record.api_actions.len();
    for (t, a) in record.api_actions.iter().enumerate() {
        env.step(&replayed_action(record, a)?).map_err(bad)?;
        let object = a
            .object_id
            .as_deref()
            .map(|id| id.split('|').next().unwrap_or(id));
        let first = format!(
            "{}/{total} {}{}{}",
            t + 1,
            a.action,
            object.map_or(String::new(), |o| format!(" {o}")),
            if a.failure.is_some() { " FAILED" } else { "" }
        );
        frames.push(picture(
            &env,
            [first, serving(record, a)],
            a.object_id.as_deref(),
        ));
    }
    Ok(frames)
}

/// The action `a` of `record` as the simulator takes it: by the objectId its mask resolved to.
fn replayed_action(record: &EpisodeRecord, a: &ApiAction) -> Result<Action, OrchestratorError> {
    let kind = LowAction::ALL
        .iter()
        .copied()
        .find(|k| crate::api_name(*k) == a.action)
        .ok_or_else(|| {
            OrchestratorError::Config(format!("{}: unknown action {}", record.id, a.action))
        })?;
    Ok(match (&a.object_id, kind.is_navigation()) {
        (_, true) => Action::plain(kind),
        (Some(id), false) => Action::on_object(kind, id.clone()),
        // A mask that matched nothing: the action fails and changes nothing.
        (None, false) => Action {
            kind,
            target: Some(InteractionTarget::Mask(Mask::empty(FRAME_SIZE))),
        },
    })
}

/// The agent's view in `env` over the two lines of `caption`, the object with id `object`
/// tinted.
fn picture(env: &SimEnvironment, caption: [String; 2], object: Option<&str>) -> RgbaImage {
    let size = FRAME_SIZE as u32;
    let world = env.oracle().expect("the episode runs");
    let frame = render(world, world.agent.pose, FRAME_SIZE, &world.palette());
    let chosen = object
        .and_then(|id| world.find(id))
        .map(|h| h.instance_id());
    let mut image = RgbaImage::from_pixel(size, size + BAND, Rgba([0, 0, 0, 255]));
    let instances = frame.instance_frame(world);
    for (i, p) in frame.rgb_frame().pixels.iter().enumerate() {
        let mut c = [p[0], p[1], p[2]];
        // The object the mask chose, tinted yellow.
        if chosen.is_some_and(|id| instances.ids[i] == id) {
            c = [c[0] / 2 + 127, c[1] / 2 + 127, c[2] / 2];
        }
        image.put_pixel(
            (i % FRAME_SIZE) as u32,
            (i / FRAME_SIZE) as u32,
            Rgba([c[0], c[1], c[2], 255]),
        );
    }
    draw_text(&mut image, 4, size + 6, &caption[0]);
    draw_text(&mut image, 4, size + 20, &caption[1]);
    image
}

/// Writes `record`'s episode as an animated GIF at `path` (to a temporary name, then renamed),
/// `delay_ms` per frame; returns the frames written.
pub fn write_episode_gif(
    source: &Source,
    record: &EpisodeRecord,
    path: &Path,
    delay_ms: u32,
) -> Result<usize, OrchestratorError> {
    let frames = episode_frames(source, record)?;
    let failed = |message: String| OrchestratorError::Episodes {
        path: path.to_path_buf(),
        message,
    };
    let tmp = path.with_extension("gif.tmp");
    {
        let file = std::fs::File::create(&tmp).map_err(|e| failed(e.to_string()))?;
        let mut encoder = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
        encoder
            .set_repeat(Repeat::Infinite)
            .map_err(|e| failed(e.to_string()))?;
        let delay = Delay::from_numer_denom_ms(delay_ms, 1);
        for image in &frames {
            encoder
                .encode_frame(Frame::from_parts(image.clone(), 0, 0, delay))
                .map_err(|e| failed(e.to_string()))?;
        }
    }
    std::fs::rename(&tmp, path).map_err(|e| failed(e.to_string()))?;
    Ok(frames.len())
}
