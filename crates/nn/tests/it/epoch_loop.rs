//! The shared epoch loop and the vocabulary beside a checkpoint: a run cut after an epoch and
//! resumed ends with the weights of an uninterrupted one, a non-finite loss is refused naming
//! its step, and a vocabulary that does not fit a folder is refused naming the file.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use candle_nn::{Linear, Module, VarMap};
use hacr_nn::checkpoint::{
    check_vocabulary, open_with_vocabulary, read_json, write_json, EpochSaver, Vocabulary,
    MODEL_FILE,
};
use hacr_nn::{seeded_var_builder, EpochEnd, EpochLoop, NnError, StepAt, TrainSteps};
use serde::{Deserialize, Serialize};

/// A toy vocabulary: its words, hashed by their count and first word.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Words(Vec<String>);

impl Vocabulary for Words {
    fn entries(&self) -> usize {
        self.0.len()
    }

    fn content_hash(&self) -> String {
        format!(
            "{}-{}",
            self.0.len(),
            self.0.first().map_or("", String::as_str)
        )
    }

    fn write(&self, path: &Path) -> Result<(), NnError> {
        write_json(path, self)
    }

    fn read(path: &Path) -> Result<Words, NnError> {
        read_json(path)
    }
}

fn words(list: &[&str]) -> Words {
    Words(list.iter().map(|w| w.to_string()).collect())
}

/// The toy model's `config.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Config {
    vocab_size: usize,
}

/// The toy trainer's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Train {
    epochs: usize,
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Epoch {
    loss: f64,
    steps: usize,
}

/// A linear regression of `y = 2 x` over 10 samples; `poison` makes step `poison` non-finite.
struct Regression {
    layer: Linear,
    drawn: Vec<usize>,
    poison: Option<StepAt>,
}

impl TrainSteps for Regression {
    type Error = NnError;
    type Running = usize;
    type Epoch = Epoch;

    fn draw_epoch(&mut self, epoch: usize) {
        self.drawn.push(epoch);
    }

    fn start_epoch(&mut self, _epoch: usize) -> usize {
        0
    }

    fn loss(&mut self, at: StepAt, batch: &[usize], steps: &mut usize) -> Result<Tensor, NnError> {
        *steps += 1;
        let x: Vec<f32> = batch.iter().map(|&i| i as f32 / 10.0).collect();
        let scale = if self.poison == Some(at) {
            f32::NAN
        } else {
            2.0
        };
        let y: Vec<f32> = x.iter().map(|v| scale * v).collect();
        let x = Tensor::from_vec(x, (batch.len(), 1), &Device::Cpu)?;
        let y = Tensor::from_vec(y, (batch.len(), 1), &Device::Cpu)?;
        Ok(self.layer.forward(&x)?.sub(&y)?.sqr()?.mean_all()?)
    }

    fn non_finite(&self, at: StepAt, loss: f64) -> NnError {
        NnError::Checkpoint {
            path: "toy".into(),
            message: format!("loss {loss} at epoch {} step {}", at.epoch, at.step),
        }
    }

    fn finish_epoch(&mut self, steps: usize, end: EpochEnd) -> Epoch {
        Epoch {
            loss: end.mean_loss,
            steps,
        }
    }
}

const LOOP: EpochLoop = EpochLoop {
    samples: 10,
    epochs: 3,
    batch: 4,
    lr: 0.05,
    seed: 3,
    order_stream: 41,
};

/// Trains the toy model for `epochs` epochs into `dir` (resuming with `resume`), saving with
/// the vocabulary after every epoch; returns every epoch's figures and the epochs drawn.
fn train(dir: &Path, epochs: usize, resume: bool) -> Result<(Vec<Epoch>, Vec<usize>), NnError> {
    let varmap = VarMap::new();
    let layer = candle_nn::linear(1, 1, seeded_var_builder(&varmap, 1, &Device::Cpu).pp("toy"))?;
    let settings = EpochLoop { epochs, ..LOOP };
    let mut adam = settings.adam(&varmap)?;
    let vocab = words(&["<pad>", "walk"]);
    let config = Config { vocab_size: 2 };
    let data = BTreeMap::new();
    let saver = EpochSaver {
        dir,
        component: "toy",
        config: &config,
        train: Train {
            epochs: LOOP.epochs,
        },
        samples: LOOP.samples,
        training_data: &data,
    };
    let done = saver.start_with_vocabulary(resume, &varmap, &mut adam, &vocab)?;
    let mut model = Regression {
        layer,
        drawn: Vec::new(),
        poison: None,
    };
    let epochs = settings.run(
        &mut model,
        &mut adam,
        done,
        |_, _, _, _| {},
        |adam, epochs| saver.save_with_vocabulary(&varmap, adam, epochs, BTreeMap::new(), &vocab),
    )?;
    Ok((epochs, model.drawn))
}

#[test]
fn a_resumed_run_ends_with_the_weights_of_an_uninterrupted_one() {
    let whole = tempfile::tempdir().unwrap();
    let (epochs, drawn) = train(whole.path(), 3, false).unwrap();
    assert_eq!(drawn, [0, 1, 2]);
    assert_eq!(
        epochs.iter().map(|e| e.steps).collect::<Vec<_>>(),
        [3, 3, 3]
    );
    assert!(epochs[2].loss < epochs[0].loss, "{epochs:?}");
    let cut = tempfile::tempdir().unwrap();
    train(cut.path(), 1, false).unwrap();
    let (resumed, drawn) = train(cut.path(), 3, true).unwrap();
    // The finished epoch is skipped, but drawn, so the later ones see the uninterrupted orders.
    assert_eq!(drawn, [0, 1, 2]);
    assert_eq!(resumed, epochs);
    assert_eq!(
        std::fs::read(cut.path().join(MODEL_FILE)).unwrap(),
        std::fs::read(whole.path().join(MODEL_FILE)).unwrap()
    );
    // The saved folder loads back with its vocabulary.
    let (open, vocab) =
        open_with_vocabulary::<Config, Words>(whole.path(), "toy", "toy model", |c| c.vocab_size)
            .unwrap();
    assert_eq!(
        (open.config, vocab),
        (Config { vocab_size: 2 }, words(&["<pad>", "walk"]))
    );
}

#[test]
fn a_non_finite_loss_is_refused_naming_its_step() {
    let varmap = VarMap::new();
    let layer = candle_nn::linear(1, 1, seeded_var_builder(&varmap, 1, &Device::Cpu)).unwrap();
    let mut adam = LOOP.adam(&varmap).unwrap();
    let poison = StepAt { epoch: 1, step: 2 };
    let mut model = Regression {
        layer,
        drawn: Vec::new(),
        poison: Some(poison),
    };
    let mut saved = Vec::new();
    let err = LOOP
        .run(
            &mut model,
            &mut adam,
            Vec::new(),
            |_, _, _, _| {},
            |_, epochs| {
                saved.push(epochs.len());
                Ok(())
            },
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("loss NaN at epoch 1 step 2"), "{err}");
    assert_eq!(saved, [1]);
}

#[test]
fn a_vocabulary_that_does_not_fit_the_folder_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    train(dir.path(), 1, false).unwrap();
    // Another vocabulary cannot resume the run.
    let err = check_vocabulary(dir.path(), &words(&["<pad>", "walk", "sink"]))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("vocab.json") && err.contains("cannot resume") && err.contains("vocabulary"),
        "{err}"
    );
    // A config of another vocabulary size.
    let open = |dir: &Path| {
        open_with_vocabulary::<Config, Words>(dir, "toy", "toy model", |_| 5).map(|_| ())
    };
    let err = open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("config.json") && err.contains("vocab_size 5 but vocab.json has 2"),
        "{err}"
    );
    // A vocabulary file of another hash than the manifest's.
    words(&["<pad>", "open", "fridge"])
        .write(&dir.path().join("vocab.json"))
        .unwrap();
    let err = open(dir.path()).unwrap_err().to_string();
    assert!(
        err.contains("manifest.json") && err.contains("vocabulary"),
        "{err}"
    );
    // A folder without a vocabulary.
    let empty = tempfile::tempdir().unwrap();
    let err = open(empty.path()).unwrap_err();
    assert!(matches!(err, NnError::Mismatch { .. }), "{err}");
    let err = err.to_string();
    assert!(
        err.contains("vocab.json") && err.contains("no trained toy model"),
        "{err}"
    );
}
