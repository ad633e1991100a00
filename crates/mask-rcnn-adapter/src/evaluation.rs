//! Scoring a masker at the interactions of expert episodes, the way `eval-masker` reports it:
//! whether the instance choice rule's mask selects the interaction's target by ALFRED's rule,
//! with the figures that tell why not (the class hit, the candidates' and the proposals'
//! ceilings, the IoU), tallied overall, by class group and by the target's area.
//!
//! Nothing here knows the simulator: the caller says which instance a mask selects (its
//! `resolve`), and the observation carries the ground-truth instances of the view.

use std::collections::BTreeMap;

use hacr_types::{
    false_colour, percent, Mask, ObjectClass, Observation, RgbFrame, ScoredMask, Table,
};
use serde::Serialize;

use crate::InstanceChoice;

/// The upper ends of the target-area bands, in pixels of the 300x300 frame (each band four
/// times the one before); the last band is open.
pub const AREA_BANDS: [usize; 4] = [100, 400, 1_600, 6_400];

/// The index of the band of [`AREA_BANDS`] an area of `pixels` falls in.
pub fn area_band(pixels: usize) -> usize {
    AREA_BANDS
        .iter()
        .take_while(|&&high| pixels >= high)
        .count()
}

/// The lower end of band `band` of [`AREA_BANDS`], in pixels.
pub fn area_band_low(band: usize) -> usize {
    band.checked_sub(1).map_or(0, |b| AREA_BANDS[b])
}

/// The name of band `band` of [`AREA_BANDS`].
pub fn area_band_name(band: usize) -> String {
    let low = area_band_low(band);
    match AREA_BANDS.get(band) {
        Some(high) => format!("{low}-{high} px"),
        None => format!("{low}+ px"),
    }
}

/// Which group a class's figures are reported in.
pub fn class_group(class: ObjectClass) -> &'static str {
    let p = class.props();
    match (p.pickupable, p.receptacle) {
        (true, false) => "small objects",
        (true, true) => "movable receptacles",
        (false, _) => "fixed objects",
    }
}

/// One scored interaction.
#[derive(Debug, Clone, PartialEq)]
pub struct Scored {
    /// The target's class.
    pub class: ObjectClass,
    /// The rule's choice, with its memory of the subgoal's earlier choices, selects the target.
    pub hit: bool,
    /// The highest-scored candidate alone selects the target.
    pub hit_alone: bool,
    /// The choice selects some object of the target's class.
    pub class_hit: bool,
    /// IoU of the chosen mask with the target's pixels.
    pub iou: f64,
    /// Some candidate of the class, not only the chosen one, selects the target.
    pub recalled: bool,
    /// Some region of the masker, whatever its class, selects the target.
    pub proposed: bool,
    /// What a miss selected: `another instance` of the class, an object of another class
    /// (named), `no object`, or `no candidate`; `None` for a hit.
    pub missed_for: Option<String>,
    /// How many pixels of the frame show the target.
    pub area: usize,
}

/// An interaction scored, with the masks a picture of it needs.
#[derive(Debug, Clone)]
pub struct ScoredInteraction {
    /// The figures.
    pub scored: Scored,
    /// The target's pixels.
    pub target_mask: Mask,
    /// The mask the rule chose, if any.
    pub chosen: Option<Mask>,
}

/// Scores one interaction aimed at instance `target` (of class `class`) of the observation's
/// ground-truth instances, from what the masker offered (`instances` of the class and the
/// `regions` they came from). `choice` carries the rule's memory within the subgoal; `resolve`
/// says which instance a mask selects by ALFRED's rule.
pub fn score_interaction(
    choice: &mut InstanceChoice,
    observation: &Observation,
    (target, class): (u32, ObjectClass),
    (instances, regions): (&[ScoredMask], &[Mask]),
    resolve: impl Fn(&Mask) -> Option<u32>,
) -> ScoredInteraction {
    let truth = observation.instances.as_ref();
    let (target_mask, area) = truth.map_or_else(
        || (Mask::empty(observation.rgb.size), 0),
        |t| t.mask_of(target),
    );
    let class_of = |id: u32| truth.and_then(|t| t.class_of(id));
    let chosen = choice.choose(class, instances);
    let alone = choice
        .fresh()
        .choose(class, instances)
        .and_then(|m| resolve(&m));
    let picked = chosen.as_ref().and_then(&resolve);
    let class_hit = picked.is_some_and(|id| class_of(id) == Some(class));
    let missed_for = match picked {
        Some(id) if id == target => None,
        Some(_) if class_hit => Some("another instance".to_string()),
        Some(id) => Some(class_of(id).map_or("unknown", |c| c.name()).to_string()),
        None if chosen.is_some() => Some("no object".to_string()),
        None => Some("no candidate".to_string()),
    };
    let scored = Scored {
        class,
        hit: picked == Some(target),
        hit_alone: alone == Some(target),
        class_hit,
        iou: chosen.as_ref().map_or(0.0, |m| m.iou(&target_mask)),
        recalled: instances.iter().any(|m| resolve(&m.mask) == Some(target)),
        proposed: regions.iter().any(|m| resolve(m) == Some(target)),
        missed_for,
        area,
    };
    ScoredInteraction {
        scored,
        target_mask,
        chosen,
    }
}

/// Counts of scored interactions.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Tally {
    /// Interactions scored.
    pub interactions: usize,
    /// Hits of the rule's choice.
    pub hits: usize,
    /// Hits of the highest-scored candidate alone.
    pub hits_alone: usize,
    /// Choices of an object of the target's class.
    pub class_hits: usize,
    /// Sum of the chosen masks' IoU with the targets.
    pub iou_sum: f64,
    /// Interactions where some candidate of the class, not only the chosen one, hit.
    pub recalled: usize,
    /// Interactions where some region, whatever its class, hit.
    pub proposed: usize,
}

/// A tally's figures as shares of its interactions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TallySummary {
    /// Interactions scored.
    pub interactions: usize,
    /// Share hit by the rule's choice.
    pub hit_rate: f64,
    /// Share hit by the highest-scored candidate alone.
    pub top_score_hit_rate: f64,
    /// Share whose choice selects an object of the target's class.
    pub class_hit_rate: f64,
    /// Mean IoU of the chosen mask with the target.
    pub mean_iou: f64,
    /// Share where some candidate of the class hits.
    pub candidate_recall: f64,
    /// Share where some region of any class hits.
    pub proposal_recall: f64,
}

impl Tally {
    /// Counts one interaction.
    pub fn add(&mut self, s: &Scored) {
        self.interactions += 1;
        self.hits += usize::from(s.hit);
        self.hits_alone += usize::from(s.hit_alone);
        self.class_hits += usize::from(s.class_hit);
        self.iou_sum += s.iou;
        self.recalled += usize::from(s.recalled);
        self.proposed += usize::from(s.proposed);
    }

    /// The figures as shares (0 for an empty tally).
    pub fn summary(&self) -> TallySummary {
        let n = self.interactions.max(1) as f64;
        let share = |k: usize| k as f64 / n;
        TallySummary {
            interactions: self.interactions,
            hit_rate: share(self.hits),
            top_score_hit_rate: share(self.hits_alone),
            class_hit_rate: share(self.class_hits),
            mean_iou: self.iou_sum / n,
            candidate_recall: share(self.recalled),
            proposal_recall: share(self.proposed),
        }
    }
}

/// The tallies of a masker evaluation: overall, by class group, by the target's area band, and
/// the misses by (target class, what the choice selected).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Tallies {
    /// Every scored interaction.
    pub total: Tally,
    /// By [`class_group`].
    pub groups: BTreeMap<&'static str, Tally>,
    /// By [`area_band`] of the target's area.
    pub sizes: BTreeMap<usize, Tally>,
    /// Misses by (target class, what the choice selected).
    pub misses: BTreeMap<(&'static str, String), usize>,
}

impl Tallies {
    /// Counts one interaction everywhere it belongs.
    pub fn add(&mut self, s: &Scored) {
        if let Some(what) = &s.missed_for {
            *self
                .misses
                .entry((s.class.name(), what.clone()))
                .or_default() += 1;
        }
        self.total.add(s);
        self.groups.entry(class_group(s.class)).or_default().add(s);
        self.sizes.entry(area_band(s.area)).or_default().add(s);
    }

    /// The kinds of miss, the most frequent first, ties in the order of the names.
    pub fn misses_by_count(&self) -> Vec<(&'static str, &str, usize)> {
        let mut misses: Vec<(&'static str, &str, usize)> = self
            .misses
            .iter()
            .map(|((class, what), &n)| (*class, what.as_str(), n))
            .collect();
        misses.sort_by(|a, b| b.2.cmp(&a.2).then((a.0, a.1).cmp(&(b.0, b.1))));
        misses
    }

    /// The breakdowns as JSON writes them: by group, and by area band with each band's bounds.
    pub fn breakdowns(&self) -> Breakdowns {
        Breakdowns {
            per_group: self
                .groups
                .iter()
                .map(|(g, t)| (g.to_string(), t.summary()))
                .collect(),
            per_size: self
                .sizes
                .iter()
                .map(|(&band, t)| SizeBand {
                    summary: t.summary(),
                    min_pixels: area_band_low(band),
                    max_pixels: AREA_BANDS.get(band).copied(),
                })
                .collect(),
            misses: self
                .misses_by_count()
                .into_iter()
                .map(|(target, resolved_to, count)| Miss {
                    target: target.to_string(),
                    resolved_to: resolved_to.to_string(),
                    count,
                })
                .collect(),
        }
    }
}

/// The columns of the tables of [`Tallies::tables`] after the first.
const COLUMNS: [&str; 7] = [
    "interactions",
    "hit rate",
    "top score hits",
    "class hit",
    "mean IoU",
    "some candidate hits",
    "some proposal hits",
];

/// What the columns of [`Tallies::tables`] mean.
pub const COLUMNS_EXPLAINED: &str = "hit rate: the instance choice rule, remembering its choices within a subgoal, resolves to the target; top score hits: the highest-scored candidate alone does; class hit: the choice resolves to some object of the target's class; some candidate / proposal hits: some candidate of the class / some proposal of any class would resolve to the target";

impl Tally {
    /// The tally as a table row named `name`.
    fn row(&self, name: &str) -> Vec<String> {
        let s = self.summary();
        let rates = [s.hit_rate, s.top_score_hit_rate, s.class_hit_rate].map(percent);
        let recalls = [s.candidate_recall, s.proposal_recall].map(percent);
        let first = vec![name.to_string(), s.interactions.to_string()];
        [
            first,
            rates.to_vec(),
            vec![format!("{:.3}", s.mean_iou)],
            recalls.to_vec(),
        ]
        .concat()
    }
}

impl Tallies {
    /// Two tables of the figures: by class group (with a row for all), and by the target's
    /// area band.
    pub fn tables(&self) -> [Table; 2] {
        let mut groups = Table::new(&[&["class group"][..], &COLUMNS].concat());
        for (g, t) in &self.groups {
            groups.row(t.row(g));
        }
        groups.row(self.total.row("all"));
        let mut sizes = Table::new(&[&["target's area"][..], &COLUMNS].concat());
        for (&band, t) in &self.sizes {
            sizes.row(t.row(&area_band_name(band)));
        }
        [groups, sizes]
    }

    /// The `shown` most frequent kinds of miss, and how many misses and kinds there are in all.
    pub fn miss_table(&self, shown: usize) -> (Table, usize, usize) {
        let misses = self.misses_by_count();
        let mut table = Table::new(&["target class", "the choice resolved to", "misses"]);
        for (class, what, n) in misses.iter().take(shown) {
            table.row([class.to_string(), what.to_string(), n.to_string()]);
        }
        (table, misses.iter().map(|m| m.2).sum(), misses.len())
    }
}

/// The figures of one area band.
#[derive(Debug, Clone, Serialize)]
pub struct SizeBand {
    /// The band's figures.
    #[serde(flatten)]
    pub summary: TallySummary,
    /// Its lower end in pixels.
    pub min_pixels: usize,
    /// Its upper end in pixels (`None` for the last, open band).
    pub max_pixels: Option<usize>,
}

/// One kind of miss and how often it happened.
#[derive(Debug, Clone, Serialize)]
pub struct Miss {
    /// The target's class.
    pub target: String,
    /// What the choice selected.
    pub resolved_to: String,
    /// How often.
    pub count: usize,
}

/// The breakdowns of [`Tallies`] for a JSON report.
#[derive(Debug, Clone, Serialize)]
pub struct Breakdowns {
    /// By class group.
    pub per_group: BTreeMap<String, TallySummary>,
    /// By area band, smallest first.
    pub per_size: Vec<SizeBand>,
    /// Every kind of miss, the most frequent first.
    pub misses: Vec<Miss>,
}

pub use hacr_types::Picture;

/// The [`Picture`] of a miss: the frame with the target's pixels tinted and edged green and the
/// chosen mask's red (both: yellow), and beside it the regions in false colour (region `j` in
/// the colour of instance `j + 1`).
pub fn miss_picture(
    frame: &RgbFrame,
    target: &Mask,
    chosen: Option<&Mask>,
    regions: &[Mask],
) -> Picture {
    let size = frame.size;
    let width = 2 * size;
    let mut pixels = vec![[0u8; 3]; width * size];
    let mut owner = vec![usize::MAX; size * size];
    for (j, m) in regions.iter().enumerate() {
        for (i, &p) in m.pixels().iter().enumerate() {
            if p != 0 {
                owner[i] = j;
            }
        }
    }
    for (i, &own) in owner.iter().enumerate() {
        let (row, col) = (i / size, i % size);
        let [r, g, b] = frame.pixels[i].map(u16::from);
        let (t, c) = (
            target.get(row, col),
            chosen.is_some_and(|m| m.get(row, col)),
        );
        // A mask's edge: a pixel of it beside one that is not.
        let edge = |m: &Mask| {
            m.get(row, col)
                && [(0, 1), (2, 1), (1, 0), (1, 2)].iter().any(|&(dr, dc)| {
                    let (y, x) = ((row + dr).wrapping_sub(1), (col + dc).wrapping_sub(1));
                    y >= size || x >= size || !m.get(y, x)
                })
        };
        // Edges in full colour, insides half the frame's colour and half the tint.
        let tinted = if edge(target) {
            [0, 255, 0]
        } else if chosen.is_some_and(edge) {
            [255, 0, 0]
        } else {
            match (t, c) {
                (false, false) => [r, g, b],
                (true, false) => [r / 2, g / 2 + 127, b / 2],
                (false, true) => [r / 2 + 127, g / 2, b / 2],
                (true, true) => [r / 2 + 127, g / 2 + 127, b / 2],
            }
        };
        pixels[row * width + col] = tinted.map(|v| v as u8);
        pixels[row * width + size + col] = match own {
            usize::MAX => [0, 0, 0],
            j => false_colour(j as u32 + 1),
        };
    }
    Picture {
        width,
        height: size,
        pixels,
    }
}
