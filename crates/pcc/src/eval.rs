//! Scoring a PCC on a split: instruction accuracy, exact-plan accuracy, per-class metrics.

use std::collections::BTreeMap;

use hacr_alfred::{pcc_examples, Trajectory};
use hacr_language::ClassificationReport;
use serde::Serialize;

use crate::train::class_names;
use crate::{Pcc, PccError};

/// What `cargo xtask eval-pcc` reports.
#[derive(Debug, Clone, Serialize)]
pub struct PccEvaluation {
    /// The split scored.
    pub split: String,
    /// Instructions scored.
    pub count: usize,
    /// Fraction of instructions whose subgoal type is right.
    pub accuracy: f64,
    /// Annotations scored.
    pub annotations: usize,
    /// Fraction of annotations with every instruction right.
    pub exact_plan_accuracy: f64,
    /// Per-class precision and recall, confusion matrix.
    pub report: ClassificationReport,
}

/// Classifies every instruction of every aligned annotation of `trajectories`.
pub fn evaluate_pcc(
    pcc: &Pcc,
    split: &str,
    trajectories: &[Trajectory],
) -> Result<PccEvaluation, PccError> {
    let examples = pcc_examples(trajectories);
    let texts: Vec<String> = examples.iter().map(|e| e.text.clone()).collect();
    let predictions: Vec<u32> = pcc
        .classify(&texts)?
        .into_iter()
        .map(|k| k.index() as u32)
        .collect();
    let labels: Vec<u32> = examples.iter().map(|e| e.label.index() as u32).collect();
    let report = ClassificationReport::new(&labels, &predictions, &class_names());
    let mut plans: BTreeMap<(&str, usize), bool> = BTreeMap::new();
    for ((e, &p), &l) in examples.iter().zip(&predictions).zip(&labels) {
        let ok = plans
            .entry((e.source.key.as_str(), e.source.repeat_idx))
            .or_insert(true);
        *ok &= p == l;
    }
    let exact = plans.values().filter(|&&ok| ok).count();
    Ok(PccEvaluation {
        split: split.to_string(),
        count: report.count,
        accuracy: report.accuracy,
        annotations: plans.len(),
        exact_plan_accuracy: if plans.is_empty() {
            0.0
        } else {
            exact as f64 / plans.len() as f64
        },
        report,
    })
}
