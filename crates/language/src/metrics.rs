//! Classification metrics: accuracy, per-class precision and recall, confusion matrix.

use serde::{Deserialize, Serialize};

/// Precision and recall of one class.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClassReport {
    /// Class name.
    pub name: String,
    /// Examples whose true class this is.
    pub support: usize,
    /// Examples predicted as this class.
    pub predicted: usize,
    /// Correct predictions of this class / predictions of it (1 when never predicted).
    pub precision: f64,
    /// Correct predictions of this class / its support (1 when it has no support).
    pub recall: f64,
}

/// One off-diagonal cell of the confusion matrix.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Confusion {
    /// True class.
    pub truth: String,
    /// Predicted class.
    pub predicted: String,
    /// How often.
    pub count: usize,
}

/// Metrics of a classifier on a labelled set.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClassificationReport {
    /// Examples scored.
    pub count: usize,
    /// Correct predictions.
    pub correct: usize,
    /// `correct / count`.
    pub accuracy: f64,
    /// Classes with support or predictions, in class-index order.
    pub classes: Vec<ClassReport>,
    /// Names of the rows and columns of `confusion`.
    pub confusion_classes: Vec<String>,
    /// `confusion[truth][predicted]`, over `confusion_classes`.
    pub confusion: Vec<Vec<usize>>,
    /// Off-diagonal cells, most frequent first.
    pub top_confusions: Vec<Confusion>,
}

impl ClassificationReport {
    /// Scores predictions against labels; `names[i]` names class `i`.
    pub fn new(labels: &[u32], predictions: &[u32], names: &[String]) -> ClassificationReport {
        assert_eq!(labels.len(), predictions.len(), "one prediction per label");
        let n = names.len();
        let mut full = vec![vec![0usize; n]; n];
        for (&t, &p) in labels.iter().zip(predictions) {
            full[t as usize][p as usize] += 1;
        }
        let used: Vec<usize> = (0..n)
            .filter(|&c| full[c].iter().sum::<usize>() > 0 || full.iter().any(|row| row[c] > 0))
            .collect();
        let correct: usize = (0..n).map(|c| full[c][c]).sum();
        let classes = used
            .iter()
            .map(|&c| {
                let support: usize = full[c].iter().sum();
                let predicted: usize = full.iter().map(|row| row[c]).sum();
                let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
                ClassReport {
                    name: names[c].clone(),
                    support,
                    predicted,
                    precision: ratio(full[c][c], predicted),
                    recall: ratio(full[c][c], support),
                }
            })
            .collect();
        let mut top_confusions: Vec<Confusion> = used
            .iter()
            .flat_map(|&t| used.iter().map(move |&p| (t, p)))
            .filter(|&(t, p)| t != p && full[t][p] > 0)
            .map(|(t, p)| Confusion {
                truth: names[t].clone(),
                predicted: names[p].clone(),
                count: full[t][p],
            })
            .collect();
        top_confusions.sort_by(|a, b| b.count.cmp(&a.count).then_with(|| a.truth.cmp(&b.truth)));
        ClassificationReport {
            count: labels.len(),
            correct,
            accuracy: if labels.is_empty() {
                0.0
            } else {
                correct as f64 / labels.len() as f64
            },
            classes,
            confusion_classes: used.iter().map(|&c| names[c].clone()).collect(),
            confusion: used
                .iter()
                .map(|&t| used.iter().map(|&p| full[t][p]).collect())
                .collect(),
            top_confusions,
        }
    }
}
