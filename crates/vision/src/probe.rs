//! A linear probe on frozen features: one logistic regression per object class on the
//! flattened feature map (standardised with the training set's statistics), answering "is a
//! `class` in view?". It measures what the frozen encoder's features carry, nothing more.

use candle_core::{Device, Tensor, Var};
use hacr_nn::{Adam, AdamConfig};
use hacr_types::{percent, SeededRng, Table, N_OBJECT_CLASSES};

use crate::encoder::logistic_loss;
use crate::{VisionError, VisualEncoder};

/// How to fit the probe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeConfig {
    /// Passes over the frames.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// L2 penalty on the weights.
    pub l2: f64,
    /// Seeds the weights and the order.
    pub seed: u64,
}

impl Default for ProbeConfig {
    fn default() -> ProbeConfig {
        ProbeConfig {
            epochs: 20,
            batch: 256,
            lr: 1e-3,
            l2: 1e-4,
            seed: 1,
        }
    }
}

/// A fitted probe: per-feature mean and scale, then weights (D, classes) and biases.
#[derive(Debug)]
pub struct PresenceProbe {
    mean: Tensor,
    scale: Tensor,
    weight: Tensor,
    bias: Tensor,
}

/// Frames (N, D) and, per frame, the classes present in it.
fn targets(present: &[Vec<u16>]) -> Result<Tensor, VisionError> {
    let mut data = vec![0f32; present.len() * N_OBJECT_CLASSES];
    for (i, classes) in present.iter().enumerate() {
        for &c in classes {
            data[i * N_OBJECT_CLASSES + usize::from(c)] = 1.0;
        }
    }
    Ok(Tensor::from_vec(
        data,
        (present.len(), N_OBJECT_CLASSES),
        &Device::Cpu,
    )?)
}

impl PresenceProbe {
    /// Fits the probe on `features` (N, D) with the classes present in each frame.
    pub fn fit(
        features: &Tensor,
        present: &[Vec<u16>],
        config: ProbeConfig,
    ) -> Result<PresenceProbe, VisionError> {
        let (n, d) = features.dims2()?;
        if n == 0 || n != present.len() {
            return Err(VisionError::Training(format!(
                "probe: {n} feature rows for {} label lists",
                present.len()
            )));
        }
        let mean = features.mean_keepdim(0)?;
        let centred = features.broadcast_sub(&mean)?;
        let scale = ((centred.sqr()?.mean_keepdim(0)? + 1e-6)?.sqrt()?).recip()?;
        let x = centred.broadcast_mul(&scale)?;
        let y = targets(present)?;
        let weight = Var::zeros((d, N_OBJECT_CLASSES), candle_core::DType::F32, &Device::Cpu)?;
        let bias = Var::zeros(N_OBJECT_CLASSES, candle_core::DType::F32, &Device::Cpu)?;
        let mut adam = Adam::new(
            vec![
                ("weight".into(), weight.clone()),
                ("bias".into(), bias.clone()),
            ],
            AdamConfig {
                lr: config.lr,
                ..AdamConfig::default()
            },
        )?;
        let mut rng = SeededRng::derive(config.seed, 31);
        let mut order: Vec<u32> = (0..n as u32).collect();
        for _ in 0..config.epochs {
            rng.shuffle(&mut order);
            for chunk in order.chunks(config.batch.max(1)) {
                let idx = Tensor::new(chunk, &Device::Cpu)?;
                let (xb, yb) = (x.index_select(&idx, 0)?, y.index_select(&idx, 0)?);
                let logits = xb
                    .matmul(weight.as_tensor())?
                    .broadcast_add(bias.as_tensor())?;
                let loss = (logistic_loss(&logits, &yb, 1.0)?
                    + (weight.as_tensor().sqr()?.sum_all()? * config.l2)?)?;
                adam.step(&loss.backward()?)?;
            }
        }
        Ok(PresenceProbe {
            mean,
            scale,
            weight: weight.as_tensor().detach(),
            bias: bias.as_tensor().detach(),
        })
    }

    /// Presence probabilities (N, classes) of `features` (N, D).
    pub fn probabilities(&self, features: &Tensor) -> Result<Tensor, VisionError> {
        let x = features
            .broadcast_sub(&self.mean)?
            .broadcast_mul(&self.scale)?;
        let logits = x.matmul(&self.weight)?.broadcast_add(&self.bias)?;
        Ok(candle_nn::ops::sigmoid(&logits)?)
    }
}

/// Flattens feature maps (N, C, H, W) to (N, C*H*W) rows for the probe.
pub fn flatten_features(maps: &Tensor) -> Result<Tensor, VisionError> {
    Ok(maps.flatten_from(1)?)
}

/// A probe frame: an ego view's encoder input, the classes present in it, and the class the
/// OEM would be asked for there (the next interaction's target), if any.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeFrame {
    /// The frame as the encoder reads it ([`crate::encoder_pixels`]).
    pub pixels: Vec<u8>,
    /// The classes present, ascending ([`crate::occupancy`]'s classes).
    pub present: Vec<u16>,
    /// The class of the next interaction's target.
    pub target: Option<u16>,
}

/// The probe's figures for "is the OEM's target class in view?" on held-out frames.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProbeReport {
    /// Which encoder's features were probed.
    pub encoder: String,
    /// Frames scored.
    pub test_frames: usize,
    /// Share of them where the target class is in view.
    pub positive_share: f64,
    /// Share answered right at a threshold of 0.5.
    pub accuracy: f64,
    /// The mean of the true positive and true negative rates.
    pub balanced_accuracy: f64,
    /// Area under the ROC curve.
    pub auc: f64,
}

/// Area under the ROC curve of scores against 0/1 truths (ties count half); 0.5 when either
/// class is absent.
pub fn auc(scored: &[(f32, bool)]) -> f64 {
    let mut sorted = scored.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut rank_sum, mut positives) = (0.0, 0usize);
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j < sorted.len() && sorted[j].0 == sorted[i].0 {
            j += 1;
        }
        let mean_rank = (i + j + 1) as f64 / 2.0;
        for s in &sorted[i..j] {
            if s.1 {
                rank_sum += mean_rank;
                positives += 1;
            }
        }
        i = j;
    }
    let negatives = sorted.len() - positives;
    if positives == 0 || negatives == 0 {
        return 0.5;
    }
    (rank_sum - (positives * (positives + 1)) as f64 / 2.0) / (positives * negatives) as f64
}

/// Accuracy and balanced accuracy (the mean of the true positive and true negative rates) of
/// scores against 0/1 truths at a threshold of 0.5 (a score above it says yes), and the share
/// of positives.
pub fn threshold_figures(scored: &[(f32, bool)]) -> (f64, f64, f64) {
    let (mut tp, mut tn, mut pos) = (0usize, 0usize, 0usize);
    for &(score, truth) in scored {
        pos += usize::from(truth);
        match (score > 0.5, truth) {
            (true, true) => tp += 1,
            (false, false) => tn += 1,
            _ => {}
        }
    }
    let n = scored.len().max(1);
    let neg = scored.len() - pos;
    (
        (tp + tn) as f64 / n as f64,
        0.5 * (tp as f64 / pos.max(1) as f64 + tn as f64 / neg.max(1) as f64),
        pos as f64 / n as f64,
    )
}

/// The flattened features (N, C*7*7) of probe frames, encoded 64 at a time.
fn features_of(encoder: &VisualEncoder, frames: &[ProbeFrame]) -> Result<Tensor, VisionError> {
    let parts = frames
        .chunks(64)
        .map(|chunk| {
            let pixels: Vec<&[u8]> = chunk.iter().map(|f| f.pixels.as_slice()).collect();
            flatten_features(&encoder.encode_pixels(&pixels)?)
        })
        .collect::<Result<Vec<_>, VisionError>>()?;
    Ok(Tensor::cat(&parts, 0)?)
}

/// Fits a probe on `fit` frames' features from `encoder` and scores it on `test` frames that
/// have a target: the probability it gives the target's class against whether that class is
/// present. `name` labels the report.
pub fn probe_report(
    name: &str,
    encoder: &VisualEncoder,
    fit: &[ProbeFrame],
    test: &[ProbeFrame],
    seed: u64,
) -> Result<ProbeReport, VisionError> {
    let x = features_of(encoder, fit)?;
    let present: Vec<Vec<u16>> = fit.iter().map(|f| f.present.clone()).collect();
    let probe = PresenceProbe::fit(
        &x,
        &present,
        ProbeConfig {
            seed,
            ..ProbeConfig::default()
        },
    )?;
    let test: Vec<ProbeFrame> = test
        .iter()
        .filter(|f| f.target.is_some())
        .cloned()
        .collect();
    let p: Vec<Vec<f32>> = probe
        .probabilities(&features_of(encoder, &test)?)?
        .to_vec2()?;
    let pairs: Vec<(f32, bool)> = test
        .iter()
        .zip(&p)
        .filter_map(|(f, row)| {
            let c = f.target?;
            Some((row[usize::from(c)], f.present.binary_search(&c).is_ok()))
        })
        .collect();
    let (accuracy, balanced_accuracy, positive_share) = threshold_figures(&pairs);
    Ok(ProbeReport {
        encoder: name.to_string(),
        test_frames: pairs.len(),
        positive_share,
        accuracy,
        balanced_accuracy,
        auc: auc(&pairs),
    })
}

/// The auxiliary task's figures on frames named `name`, as a one-row table.
pub fn aux_table(name: &str, r: &crate::AuxReport) -> Table {
    let mut table = Table::new(&[
        "frames",
        "count",
        "pairs right",
        "all-empty baseline",
        "precision",
        "recall",
        "F1",
    ]);
    let shares = [r.accuracy, r.all_empty_accuracy, r.precision, r.recall].map(percent);
    let first = vec![name.to_string(), r.frames.to_string()];
    table.row([first, shares.to_vec(), vec![format!("{:.3}", r.f1)]].concat());
    table
}

/// Probe reports as a table, one row each.
pub fn probe_table(reports: &[ProbeReport]) -> Table {
    let mut table = Table::new(&[
        "probe on features of",
        "test frames",
        "target in view",
        "accuracy",
        "balanced accuracy",
        "AUC",
    ]);
    for p in reports {
        let shares = [p.positive_share, p.accuracy, p.balanced_accuracy].map(percent);
        let first = vec![p.encoder.clone(), p.test_frames.to_string()];
        table.row([first, shares.to_vec(), vec![format!("{:.3}", p.auc)]].concat());
    }
    table
}
