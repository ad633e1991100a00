//! A text classifier (instruction encoder + MLP head) and its training loop, shared by the PCC
//! and the OEM, which differ only in their examples, label sets and head sizes.

use std::time::Instant;

use candle_core::{DType, Device, Result, Tensor, D};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use hacr_types::SeededRng;
use serde::{Deserialize, Serialize};

use crate::encoder::{instruction_encoder, EncoderConfig, InstructionEncoder, TokenBatch};
use crate::vocab::UNK_ID;
use crate::LanguageError;
use hacr_nn::{Adam, AdamConfig};

/// Sizes of a text classifier.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassifierConfig {
    /// The instruction encoder.
    pub encoder: EncoderConfig,
    /// Hidden widths of the head, ReLU between layers; empty = one linear layer.
    pub head_hidden: Vec<usize>,
    /// Number of classes.
    pub n_classes: usize,
}

/// Encoder plus head. Tensors: `encoder.*`, `head.0.*`, `head.1.*`, ...
#[derive(Debug, Clone)]
pub struct TextClassifier {
    encoder: InstructionEncoder,
    head: Vec<Linear>,
}

/// Builds a classifier under `vb`.
pub fn text_classifier(config: &ClassifierConfig, vb: VarBuilder) -> Result<TextClassifier> {
    let encoder = instruction_encoder(&config.encoder, vb.pp("encoder"))?;
    let mut head = Vec::new();
    let mut width = config.encoder.output_size();
    for (i, &next) in config
        .head_hidden
        .iter()
        .chain(std::iter::once(&config.n_classes))
        .enumerate()
    {
        head.push(candle_nn::linear(
            width,
            next,
            vb.pp("head").pp(i.to_string()),
        )?);
        width = next;
    }
    Ok(TextClassifier { encoder, head })
}

impl TextClassifier {
    /// Class logits (B, C).
    pub fn logits(&self, batch: &TokenBatch) -> Result<Tensor> {
        let mut x = self.encoder.forward(batch)?.pooled;
        for (i, layer) in self.head.iter().enumerate() {
            if i > 0 {
                x = x.relu()?;
            }
            x = layer.forward(&x)?;
        }
        Ok(x)
    }

    /// The encoder alone.
    pub fn encoder(&self) -> &InstructionEncoder {
        &self.encoder
    }
}

/// One training text: token ids and a class index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabeledText {
    /// Token ids (already truncated to the configured maximum).
    pub ids: Vec<u32>,
    /// Class index.
    pub label: u32,
}

/// How to train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Passes over the training set.
    pub epochs: usize,
    /// Texts per optimizer step.
    pub batch_size: usize,
    /// Adam settings (the learning rate is the starting one).
    pub adam: AdamConfig,
    /// Epochs (from 1) at whose start the learning rate is multiplied by `lr_decay`.
    pub lr_decay_epochs: Vec<usize>,
    /// Learning-rate factor at each decay epoch.
    pub lr_decay: f64,
    /// Seed of the initialisation and of the batch order.
    pub seed: u64,
    /// Texts longer than this many tokens are truncated.
    pub max_tokens: usize,
    /// Probability that a training token is replaced by `<unk>` (word dropout), drawn afresh for
    /// every batch from the seed; 0 turns it off.
    #[serde(default)]
    pub word_dropout: f64,
}

/// What one epoch did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochReport {
    /// Epoch number, from 1.
    pub epoch: usize,
    /// Mean training loss.
    pub loss: f64,
    /// Training accuracy on the batches as they were trained.
    pub train_accuracy: f64,
    /// Learning rate used.
    pub lr: f64,
    /// Wall time.
    pub seconds: f64,
    /// Texts per second.
    pub texts_per_second: f64,
}

/// The batches of one epoch: shuffled, then grouped by length within windows of 50 batches so
/// little padding is computed, then the batch order shuffled again. Deterministic per
/// (seed, epoch).
pub fn epoch_batches(
    examples: &[LabeledText],
    batch_size: usize,
    seed: u64,
    epoch: usize,
) -> Vec<Vec<usize>> {
    let mut rng = SeededRng::derive(seed, epoch as u64);
    let mut order: Vec<usize> = (0..examples.len()).collect();
    rng.shuffle(&mut order);
    let window = batch_size.max(1) * 50;
    let mut batches = Vec::new();
    for chunk in order.chunks_mut(window) {
        chunk.sort_by_key(|&i| examples[i].ids.len());
        batches.extend(chunk.chunks(batch_size.max(1)).map(<[usize]>::to_vec));
    }
    rng.shuffle(&mut batches);
    batches
}

/// One forward and backward pass and one Adam update; returns the loss and the correct count.
pub fn train_step(
    model: &TextClassifier,
    adam: &mut Adam,
    batch: &[&LabeledText],
    device: &Device,
) -> Result<(f32, usize)> {
    let ids: Vec<&[u32]> = batch.iter().map(|e| e.ids.as_slice()).collect();
    let tokens = TokenBatch::new(&ids, 0, device)?;
    let labels: Vec<u32> = batch.iter().map(|e| e.label).collect();
    let labels = Tensor::new(labels.as_slice(), device)?;
    let logits = model.logits(&tokens)?;
    let loss = candle_nn::loss::cross_entropy(&logits, &labels)?;
    let correct = logits
        .argmax(D::Minus1)?
        .eq(&labels)?
        .to_dtype(DType::U32)?
        .sum_all()?
        .to_scalar::<u32>()?;
    let grads = loss.backward()?;
    adam.step(&grads)?;
    Ok((loss.to_scalar::<f32>()?, correct as usize))
}

/// Stream tag of the word-dropout draws (kept apart from the batch order's stream).
const WORD_DROPOUT_STREAM: u64 = 0x776f_7264_6472_6f70;

/// A copy of `example` with each token replaced by `<unk>` with probability `p`.
fn word_dropout(example: &LabeledText, p: f64, rng: &mut SeededRng) -> LabeledText {
    let ids = example
        .ids
        .iter()
        .map(|&id| if rng.unit_f64() < p { UNK_ID } else { id })
        .collect();
    LabeledText {
        ids,
        label: example.label,
    }
}

/// Trains one epoch. `progress(done, total, loss)` is called after every step.
pub fn train_epoch(
    component: &str,
    model: &TextClassifier,
    adam: &mut Adam,
    examples: &[LabeledText],
    config: &TrainConfig,
    epoch: usize,
    progress: &mut dyn FnMut(usize, usize, f32),
) -> std::result::Result<EpochReport, LanguageError> {
    if examples.is_empty() {
        return Err(LanguageError::NoExamples {
            component: component.to_string(),
        });
    }
    let decays = config
        .lr_decay_epochs
        .iter()
        .filter(|&&e| e <= epoch)
        .count();
    adam.config.lr = config.adam.lr * config.lr_decay.powi(decays as i32);
    let start = Instant::now();
    let batches = epoch_batches(examples, config.batch_size, config.seed, epoch);
    let device = Device::Cpu;
    let (mut loss_sum, mut correct, mut seen) = (0f64, 0usize, 0usize);
    // Word dropout draws from its own stream per epoch, so a resumed epoch replays exactly.
    let mut dropout_rng = SeededRng::derive(config.seed ^ WORD_DROPOUT_STREAM, epoch as u64);
    for (b, batch) in batches.iter().enumerate() {
        let dropped: Vec<LabeledText>;
        let batch: Vec<&LabeledText> = if config.word_dropout > 0.0 {
            dropped = batch
                .iter()
                .map(|&i| word_dropout(&examples[i], config.word_dropout, &mut dropout_rng))
                .collect();
            dropped.iter().collect()
        } else {
            batch.iter().map(|&i| &examples[i]).collect()
        };
        let (loss, ok) = train_step(model, adam, &batch, &device)?;
        if !loss.is_finite() {
            return Err(LanguageError::NonFinite {
                component: component.to_string(),
                epoch,
                step: adam.steps(),
                loss,
            });
        }
        loss_sum += f64::from(loss) * batch.len() as f64;
        correct += ok;
        seen += batch.len();
        progress(b + 1, batches.len(), loss);
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(EpochReport {
        epoch,
        loss: loss_sum / seen as f64,
        train_accuracy: correct as f64 / seen as f64,
        lr: adam.config.lr,
        seconds,
        texts_per_second: seen as f64 / seconds.max(1e-9),
    })
}

/// Predicted class and softmax probability of every text, in batches of `batch_size` (sorted by
/// length internally; results come back in input order).
pub fn predict(
    model: &TextClassifier,
    texts: &[Vec<u32>],
    batch_size: usize,
) -> Result<Vec<(u32, f32)>> {
    let device = Device::Cpu;
    let mut order: Vec<usize> = (0..texts.len()).collect();
    order.sort_by_key(|&i| texts[i].len());
    let mut out = vec![(0u32, 0f32); texts.len()];
    for chunk in order.chunks(batch_size.max(1)) {
        let ids: Vec<&[u32]> = chunk.iter().map(|&i| texts[i].as_slice()).collect();
        let logits = model.logits(&TokenBatch::new(&ids, 0, &device)?)?;
        let probs = candle_nn::ops::softmax(&logits, D::Minus1)?;
        let best = probs.argmax(D::Minus1)?.to_vec1::<u32>()?;
        let best_p = probs.max(D::Minus1)?.to_vec1::<f32>()?;
        for (k, &i) in chunk.iter().enumerate() {
            out[i] = (best[k], best_p[k]);
        }
    }
    Ok(out)
}

/// Every class's probability for each of `texts`, in batches of `batch_size` (sorted by length,
/// so padding stays small; padding changes no output).
pub fn probabilities(
    model: &TextClassifier,
    texts: &[Vec<u32>],
    batch_size: usize,
) -> Result<Vec<Vec<f32>>> {
    let device = Device::Cpu;
    let mut order: Vec<usize> = (0..texts.len()).collect();
    order.sort_by_key(|&i| texts[i].len());
    let mut out = vec![Vec::new(); texts.len()];
    for chunk in order.chunks(batch_size.max(1)) {
        let ids: Vec<&[u32]> = chunk.iter().map(|&i| texts[i].as_slice()).collect();
        let logits = model.logits(&TokenBatch::new(&ids, 0, &device)?)?;
        let probs = candle_nn::ops::softmax(&logits, D::Minus1)?.to_vec2::<f32>()?;
        for (row, &i) in probs.into_iter().zip(chunk) {
            out[i] = row;
        }
    }
    Ok(out)
}

/// Builds a classifier with fresh weights seeded from `seed`, its tensors named
/// `<component>.encoder.*` and `<component>.head.*`.
pub fn init_classifier(
    config: &ClassifierConfig,
    component: &str,
    seed: u64,
) -> Result<(VarMap, TextClassifier)> {
    let varmap = VarMap::new();
    let vb = hacr_nn::seeded_var_builder(&varmap, seed, &Device::Cpu);
    let model = text_classifier(config, vb.pp(component))?;
    Ok((varmap, model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn word_dropout_replaces_about_p_of_the_tokens_and_replays() {
        let example = LabeledText {
            ids: (2..2002).collect(),
            label: 3,
        };
        let dropped = word_dropout(&example, 0.25, &mut SeededRng::new(7));
        let unk = dropped.ids.iter().filter(|&&id| id == UNK_ID).count();
        assert!((400..600).contains(&unk), "{unk} of 2000 replaced");
        // Kept tokens are unchanged and in place; the label is kept.
        for (a, b) in example.ids.iter().zip(&dropped.ids) {
            assert!(b == a || *b == UNK_ID);
        }
        assert_eq!(dropped.label, 3);
        assert_eq!(
            word_dropout(&example, 0.25, &mut SeededRng::new(7)).ids,
            dropped.ids
        );
        assert_eq!(
            word_dropout(&example, 0.0, &mut SeededRng::new(7)).ids,
            example.ids
        );
    }

    #[test]
    fn train_config_without_word_dropout_still_loads() {
        let json = r#"{"epochs": 2, "batch_size": 8, "adam": {"lr": 0.001, "beta1": 0.9,
            "beta2": 0.999, "eps": 1e-8}, "lr_decay_epochs": [],
            "lr_decay": 0.1, "seed": 1, "max_tokens": 16}"#;
        let config: TrainConfig = serde_json::from_str(json).unwrap();
        assert_eq!(config.word_dropout, 0.0);
    }
}
