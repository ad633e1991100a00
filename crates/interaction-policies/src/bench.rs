//! What `cargo xtask bench policies` measures: the resident memory of a process holding 1..n
//! policies, and the time of one policy step (encoding the ego frame included).

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use hacr_language::Vocab;
use hacr_types::{Observation, RgbFrame, SubgoalKind};
use hacr_vision::{Backbone, EncoderConfig, VisualEncoder};

use crate::{
    InteractionPolicy, LearnedPolicy, PolicyConfig, PolicyError, PolicyKind, PolicyModel, Preset,
    Sizes,
};

/// The figures of one benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyBench {
    /// The preset and sizes measured.
    pub preset: String,
    /// Parameters of one policy.
    pub parameters: usize,
    /// Bytes of one policy's f32 weights.
    pub weight_bytes: usize,
    /// Resident bytes of the process with 0, 1, ..., n policies loaded.
    pub resident: Vec<u64>,
    /// Milliseconds of each timed step (encoding the frame and one network step), sorted.
    pub step_ms: Vec<f64>,
}

impl PolicyBench {
    /// The median step time.
    pub fn median_step_ms(&self) -> f64 {
        self.step_ms
            .get(self.step_ms.len() / 2)
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// The mean growth of resident memory per policy loaded.
    pub fn resident_per_policy(&self) -> f64 {
        match (self.resident.first(), self.resident.last()) {
            (Some(&a), Some(&b)) if self.resident.len() > 1 => {
                (b as f64 - a as f64) / (self.resident.len() - 1) as f64
            }
            _ => f64::NAN,
        }
    }
}

/// The process's resident set in bytes (Linux's `/proc/self/statm`; 0 where there is none).
pub fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| pages * 4096)
}

/// Loads `policies` fresh policies of `sizes` and `preset` (a vocabulary of `vocab_words`
/// words, the compact encoder's 64 channels), measuring resident memory after each, then times
/// `steps` steps of one of them on a 300x300 frame.
pub fn bench_policies(
    preset: Preset,
    sizes: Sizes,
    vocab_words: usize,
    policies: usize,
    steps: usize,
) -> Result<PolicyBench, PolicyError> {
    let words: Vec<String> = (0..vocab_words).map(|i| format!("w{i}")).collect();
    let vocab = Vocab::build(words.iter().map(String::as_str), 1);
    let mut resident = vec![resident_bytes()];
    let mut loaded = Vec::new();
    for (i, kind) in SubgoalKind::INTERACTIONS
        .iter()
        .cycle()
        .take(policies)
        .enumerate()
    {
        let config = PolicyConfig::new(PolicyKind::One(*kind), preset, sizes, vocab.len(), 64);
        loaded.push(Arc::new(PolicyModel::untrained(
            &config,
            vocab.clone(),
            i as u64,
        )?));
        resident.push(resident_bytes());
    }
    let first = loaded
        .first()
        .cloned()
        .ok_or_else(|| PolicyError::Invalid("no policies to time (policies 0)".into()))?;
    let parameters: usize = first.varmap.all_vars().iter().map(|v| v.elem_count()).sum();
    let encoder = Arc::new(Backbone::Compact(VisualEncoder::untrained(
        EncoderConfig::default(),
        1,
    )?));
    let mut policy = LearnedPolicy::new(first, encoder)?;
    let observation = Observation {
        rgb: RgbFrame {
            size: 300,
            pixels: (0..300 * 300)
                .map(|i| [(i % 256) as u8, (i / 300 % 256) as u8, 90])
                .collect(),
        },
        failure: None,
        instances: None,
    };
    let instruction: String = words.iter().take(16).cloned().collect::<Vec<_>>().join(" ");
    let mut step_ms = Vec::with_capacity(steps);
    for step in 0..steps + 2 {
        if step % 8 == 0 {
            policy.reset(crate::Invocation::bare(&instruction))?;
        }
        let started = Instant::now();
        policy.act(&observation)?;
        if step >= 2 {
            step_ms.push(started.elapsed().as_secs_f64() * 1e3);
        }
    }
    step_ms.sort_by(f64::total_cmp);
    Ok(PolicyBench {
        preset: format!(
            "{} preset, {} sizes",
            preset.name(),
            if sizes == Sizes::PAPER {
                "paper"
            } else if sizes == Sizes::SMALL {
                "small"
            } else {
                "other"
            }
        ),
        parameters,
        weight_bytes: parameters * 4,
        resident,
        step_ms,
    })
}
