//! A linear probe on frozen features: one logistic regression per object class on the
//! flattened feature map (standardised with the training set's statistics), answering "is a
//! `class` in view?". It measures what the frozen encoder's features carry, nothing more.

use candle_core::{Device, Tensor, Var};
use hacr_nn::{Adam, AdamConfig};
use hacr_types::{SeededRng, N_OBJECT_CLASSES};

use crate::encoder::logistic_loss;
use crate::VisionError;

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
