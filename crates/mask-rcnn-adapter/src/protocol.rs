//! The JSON-lines messages between the adapter and a detector process.

use base64::Engine;
use serde::{Deserialize, Serialize};

use hacr_types::RgbFrame;

/// One frame to segment, for one class.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Request {
    /// Increases by one per request; the reply must carry it back.
    pub id: u64,
    /// The class wanted, by its vocabulary name.
    pub class: String,
    /// Frame side in pixels.
    pub size: usize,
    /// The frame: base64 of `size * size * 3` bytes, row-major RGB.
    pub rgb: String,
}

impl Request {
    /// The request for `class` in `frame`.
    pub fn new(id: u64, class: &str, frame: &RgbFrame) -> Request {
        let bytes: Vec<u8> = frame.pixels.iter().flatten().copied().collect();
        Request {
            id,
            class: class.to_string(),
            size: frame.size,
            rgb: base64::engine::general_purpose::STANDARD.encode(bytes),
        }
    }

    /// The frame this request carries, or why it cannot be decoded.
    pub fn frame(&self) -> Result<RgbFrame, String> {
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&self.rgb)
            .map_err(|e| format!("field rgb is not base64: {e}"))?;
        if bytes.len() != self.size * self.size * 3 {
            return Err(format!(
                "field rgb holds {} bytes, a {}x{} frame needs {}",
                bytes.len(),
                self.size,
                self.size,
                self.size * self.size * 3
            ));
        }
        Ok(RgbFrame {
            size: self.size,
            pixels: bytes.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        })
    }
}

/// A detector's answer to one request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The request's id.
    pub id: u64,
    /// The instances found (absent when `error` is given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instances: Option<Vec<ReplyInstance>>,
    /// Why the detector could not answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// One instance in a reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplyInstance {
    /// Its class, by vocabulary name.
    pub class: String,
    /// Confidence in [0, 1].
    pub score: f32,
    /// Its pixels as `[start, length]` runs over the row-major frame.
    pub runs: Vec<[usize; 2]>,
}
