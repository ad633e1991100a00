//! Which of a class's instances an interaction uses.

use hacr_types::{Mask, ObjectClass, ScoredMask};

/// The instance choice rule of hacr-model.md §10, with its memory of the previous choice.
///
/// Call [`InstanceChoice::reset`] when an interaction policy starts (the previous class is then
/// background, so the first choice takes the highest score).
#[derive(Debug, Clone, Default)]
pub struct InstanceChoice {
    min_score: f32,
    previous: Option<(ObjectClass, (f64, f64))>,
}

impl InstanceChoice {
    /// A rule keeping only instances scoring at least `min_score` (0 keeps all, as the paper's
    /// code does).
    pub fn new(min_score: f32) -> InstanceChoice {
        InstanceChoice {
            min_score,
            previous: None,
        }
    }

    /// A rule with the same minimum score and no memory.
    pub fn fresh(&self) -> InstanceChoice {
        InstanceChoice::new(self.min_score)
    }

    /// Forgets the previous choice: a new invocation starts at background.
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// The mask to use for `class` among `instances`, or `None` when no instance of the class
    /// scores enough (the attempt fails; no empty mask is made up).
    pub fn choose(&mut self, class: ObjectClass, instances: &[ScoredMask]) -> Option<Mask> {
        let candidates = instances
            .iter()
            .filter(|i| i.class == class && i.score >= self.min_score)
            .filter_map(|i| i.mask.centroid().map(|c| (i, c)));
        let chosen = match self.previous {
            Some((previous, (pr, pc))) if previous == class => candidates.min_by(|a, b| {
                let d = |(r, c): (f64, f64)| (r - pr).powi(2) + (c - pc).powi(2);
                d(a.1).total_cmp(&d(b.1))
            }),
            // The first of equal scores wins.
            _ => candidates.min_by(|a, b| b.0.score.total_cmp(&a.0.score)),
        }?;
        self.previous = Some((class, chosen.1));
        Some(chosen.0.mask.clone())
    }
}
