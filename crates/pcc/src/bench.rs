//! One PCC training step at a chosen size, shared by the criterion benchmark and
//! `cargo xtask bench pcc-step`.

use candle_core::Device;
use hacr_language::{
    adam_for, init_classifier, train_step, Adam, AdamConfig, ClassifierConfig, EncoderConfig,
    LabeledText, LstmKernel, TextClassifier,
};
use hacr_types::SeededRng;

/// A paper-sized PCC (embedding 100, BiLSTM 512 per direction, attention pooling, an MLP head
/// 1024 -> 256 -> 8) with Adam and one fixed batch of random token ids.
#[derive(Debug)]
pub struct StepBench {
    model: TextClassifier,
    adam: Adam,
    batch: Vec<LabeledText>,
}

impl StepBench {
    /// Builds the network and a batch of `batch` texts of exactly `seq_len` tokens.
    pub fn paper(
        batch: usize,
        seq_len: usize,
        kernel: LstmKernel,
    ) -> candle_core::Result<StepBench> {
        let vocab_size = 2_400;
        let config = ClassifierConfig {
            encoder: EncoderConfig {
                vocab_size,
                embedding: 100,
                hidden: 512,
                kernel,
            },
            head_hidden: vec![256],
            n_classes: 8,
        };
        let (varmap, model) = init_classifier(&config, "pcc", 1)?;
        let adam = adam_for(&varmap, AdamConfig::default())?;
        let mut rng = SeededRng::new(2);
        let batch = (0..batch)
            .map(|_| LabeledText {
                ids: (0..seq_len)
                    .map(|_| 2 + rng.below(vocab_size - 2) as u32)
                    .collect(),
                label: rng.below(8) as u32,
            })
            .collect();
        Ok(StepBench { model, adam, batch })
    }

    /// One forward pass, backward pass and Adam update; returns the loss.
    pub fn step(&mut self) -> candle_core::Result<f32> {
        let batch: Vec<&LabeledText> = self.batch.iter().collect();
        Ok(train_step(&self.model, &mut self.adam, &batch, &Device::Cpu)?.0)
    }

    /// Runs `warmup` untimed steps, then times `steps` (at least one), returning each step's
    /// milliseconds, fastest first.
    pub fn time(&mut self, warmup: usize, steps: usize) -> candle_core::Result<Vec<f64>> {
        for _ in 0..warmup {
            self.step()?;
        }
        let mut times = Vec::with_capacity(steps.max(1));
        for _ in 0..steps.max(1) {
            let start = std::time::Instant::now();
            self.step()?;
            times.push(start.elapsed().as_secs_f64() * 1000.0);
        }
        times.sort_by(f64::total_cmp);
        Ok(times)
    }
}
