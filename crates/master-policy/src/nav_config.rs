//! The navigation policy's shape (hacr-model.md §6, §7, §14): its output set, the preset, the
//! views it sees, the layer sizes and the progress monitors' targets and weights.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use hacr_types::{LowAction, TypesError};

/// The master's output classes in index order: the five navigation actions, MANIPULATE (hand
/// control to the interaction policy of the plan's next item) and, in `mcr_parity` only, STOP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum NavAction {
    /// One of [`LowAction::NAVIGATION`].
    Move(LowAction),
    /// Stop navigating: the target of the subtask should be in reach.
    Manipulate,
    /// The public code's stop label (trained, masked at inference).
    Stop,
}

/// Index of MANIPULATE in the head.
pub const MANIPULATE_INDEX: usize = 5;
/// Index of STOP in the 7-way head.
pub const NAV_STOP_INDEX: usize = 6;
/// The previous-action input at an episode's first step.
pub const NAV_START_INDEX: usize = 7;
/// Rows of the previous-action embedding: every output of the 7-way head and the start.
pub const NAV_PREVIOUS_ROWS: usize = 8;

impl NavAction {
    /// The head index of this action.
    pub fn index(self) -> usize {
        match self {
            NavAction::Move(a) => LowAction::NAVIGATION
                .iter()
                .position(|&n| n == a)
                .expect("a navigation action"),
            NavAction::Manipulate => MANIPULATE_INDEX,
            NavAction::Stop => NAV_STOP_INDEX,
        }
    }

    /// The action of head index `i`.
    pub fn from_index(i: usize) -> Option<NavAction> {
        match i {
            0..=4 => Some(NavAction::Move(LowAction::NAVIGATION[i])),
            MANIPULATE_INDEX => Some(NavAction::Manipulate),
            NAV_STOP_INDEX => Some(NavAction::Stop),
            _ => None,
        }
    }

    /// `MoveAhead`, ..., `MANIPULATE`, `STOP`.
    pub fn name(self) -> &'static str {
        match self {
            NavAction::Move(a) => a.alfred_name(),
            NavAction::Manipulate => "MANIPULATE",
            NavAction::Stop => "STOP",
        }
    }
}

/// The paper's master or the public code's (hacr-model.md §6, §7, §14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum NavPreset {
    /// A 6-way head (no STOP); monitor weights 0.2 / 0.3; the subgoal monitor's target is the
    /// fraction of the plan's subgoals begun.
    Paper,
    /// A 7-way head with the code's stop label; monitor weights 0.2 / 0.2; the subgoal monitor's
    /// target is ALFRED's subgoal index over 25.
    McrParity,
}

impl NavPreset {
    /// `paper` or `mcr_parity`.
    pub fn name(self) -> &'static str {
        match self {
            NavPreset::Paper => "paper",
            NavPreset::McrParity => "mcr_parity",
        }
    }

    /// Parses a [`NavPreset::name`].
    pub fn parse(name: &str) -> Option<NavPreset> {
        match name {
            "paper" => Some(NavPreset::Paper),
            "mcr_parity" => Some(NavPreset::McrParity),
            _ => None,
        }
    }
}

/// Which views the master grounds its language in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Views {
    /// Ego, left, right, up and down (hacr-types' `View::ALL`), one filter bank for all.
    Panoramic,
    /// The ego view only (Table 4's ablation).
    EgoOnly,
}

impl Views {
    /// How many views.
    pub fn count(self) -> usize {
        match self {
            Views::Panoramic => 5,
            Views::EgoOnly => 1,
        }
    }

    /// `panoramic` or `ego_only`.
    pub fn name(self) -> &'static str {
        match self {
            Views::Panoramic => "panoramic",
            Views::EgoOnly => "ego_only",
        }
    }

    /// Parses a [`Views::name`].
    pub fn parse(name: &str) -> Option<Views> {
        match name {
            "panoramic" => Some(Views::Panoramic),
            "ego_only" => Some(Views::EgoOnly),
            _ => None,
        }
    }
}

/// The subgoal monitor's target (hacr-model.md §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum SubgoalTarget {
    /// ALFRED's subgoal index of the step over 25 (`max_subgoals`), the public code's.
    AlfredIndexOver25,
    /// The subgoal index over the plan's length: the fraction of the episode's subgoals done.
    FractionOfEpisode,
}

impl SubgoalTarget {
    /// The target of a step in subgoal `index` of a plan of `subgoals`.
    pub fn value(self, index: usize, subgoals: usize) -> f32 {
        match self {
            SubgoalTarget::AlfredIndexOver25 => index as f32 / 25.0,
            SubgoalTarget::FractionOfEpisode => index as f32 / subgoals.max(1) as f32,
        }
    }
}

/// Where the master's object class comes from in training (hacr-model.md §5:
/// `master_object_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ObjectSource {
    /// The ground truth's class (the code's and the default).
    Gt,
    /// The OEM's prediction from the annotation's subtask text, exposing the master to its
    /// errors.
    Oem,
    /// Per episode and epoch, one or the other with even odds.
    Mixed,
    /// No object at all: the background class in every subtask (the paper's no-OEM
    /// ablation, Table 2a), so the master learns from language and vision alone.
    Blank,
}

impl ObjectSource {
    /// `gt`, `oem`, `mixed` or `none`.
    pub fn name(self) -> &'static str {
        match self {
            ObjectSource::Gt => "gt",
            ObjectSource::Oem => "oem",
            ObjectSource::Mixed => "mixed",
            ObjectSource::Blank => "none",
        }
    }

    /// Parses an [`ObjectSource::name`].
    pub fn parse(name: &str) -> Option<ObjectSource> {
        match name {
            "gt" => Some(ObjectSource::Gt),
            "oem" => Some(ObjectSource::Oem),
            "mixed" => Some(ObjectSource::Mixed),
            "none" => Some(ObjectSource::Blank),
            _ => None,
        }
    }
}

impl FromStr for ObjectSource {
    type Err = TypesError;

    /// Parses an [`ObjectSource::name`].
    fn from_str(name: &str) -> Result<ObjectSource, TypesError> {
        ObjectSource::parse(name).ok_or_else(|| {
            TypesError::unknown_option("object source", name, "gt, oem, mixed or none")
        })
    }
}

/// Layer sizes. [`NavSizes::PAPER`] are hacr-model.md §6's; [`NavSizes::SMALL`] train on
/// ALFRED's train split in the time the issue allows on 2 cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NavSizes {
    /// Word embedding width.
    pub embedding: usize,
    /// BiLSTM hidden size per direction.
    pub language_hidden: usize,
    /// Width of the attention's keys and queries.
    pub attention: usize,
    /// Dynamic filters made from the attended language (one bank for every view).
    pub filters: usize,
    /// Width of the object class embedding.
    pub object_embedding: usize,
    /// Width of its projection into the LSTM input.
    pub object_projection: usize,
    /// Previous-action embedding width.
    pub action_embedding: usize,
    /// The decoder LSTM's hidden size.
    pub hidden: usize,
}

impl NavSizes {
    /// The paper's sizes: embedding 100, BiLSTM 512, attention 128, 3 filters, object 100 ->
    /// 512, action 100, LSTM 1024.
    pub const PAPER: NavSizes = NavSizes {
        embedding: 100,
        language_hidden: 512,
        attention: 128,
        filters: 3,
        object_embedding: 100,
        object_projection: 512,
        action_embedding: 100,
        hidden: 1024,
    };

    /// A quarter of the paper's widths, with its attention and filters.
    pub const SMALL: NavSizes = NavSizes {
        embedding: 64,
        language_hidden: 128,
        attention: 64,
        filters: 3,
        object_embedding: 32,
        object_projection: 128,
        action_embedding: 32,
        hidden: 256,
    };

    /// Tiny sizes for tests.
    pub const TINY: NavSizes = NavSizes {
        embedding: 8,
        language_hidden: 8,
        attention: 8,
        filters: 2,
        object_embedding: 4,
        object_projection: 8,
        action_embedding: 4,
        hidden: 16,
    };

    /// Parses `paper`, `small` or `tiny`.
    pub fn parse(name: &str) -> Option<NavSizes> {
        match name {
            "paper" => Some(NavSizes::PAPER),
            "small" => Some(NavSizes::SMALL),
            "tiny" => Some(NavSizes::TINY),
            _ => None,
        }
    }
}

impl FromStr for NavSizes {
    type Err = TypesError;

    /// Parses `paper`, `small` or `tiny`.
    fn from_str(name: &str) -> Result<NavSizes, TypesError> {
        NavSizes::parse(name)
            .ok_or_else(|| TypesError::unknown_option("sizes", name, "small, paper or tiny"))
    }
}

/// How the LSTM cell is computed; both give the same function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CellKernel {
    /// hacr-language's fused cell (one product per step, the weight gradient in one product
    /// over the sequence).
    Fused,
    /// candle's own ops, the reference.
    Composed,
}

/// Everything that fixes the master's tensors and losses; written as the checkpoint's
/// `config.json` and compared when a run resumes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavConfig {
    /// The paper's head and monitors or the code's.
    pub preset: NavPreset,
    /// Which views are grounded.
    pub views: Views,
    /// Layer sizes.
    pub sizes: NavSizes,
    /// Word vocabulary size.
    pub vocab_size: usize,
    /// Channels of the frozen encoder's feature map (64 compact, 512 ResNet-18).
    pub channels: usize,
    /// Cells of the feature map (7 x 7).
    pub cells: usize,
    /// Dropout on the raw features and on the LSTM's h and c in training (the code's 0.3).
    pub dropout: f32,
    /// The subgoal monitor's weight in the loss.
    pub subgoal_weight: f32,
    /// The progress monitor's weight in the loss.
    pub progress_weight: f32,
    /// The subgoal monitor's target.
    pub subgoal_target: SubgoalTarget,
    /// The LSTM cell's kernel.
    pub kernel: CellKernel,
}

impl NavConfig {
    /// The configuration of `preset` with `sizes`, for `vocab_size` words and features of
    /// `channels` x 49, panoramic.
    pub fn new(preset: NavPreset, sizes: NavSizes, vocab_size: usize, channels: usize) -> Self {
        let (progress_weight, subgoal_target) = match preset {
            NavPreset::Paper => (0.3, SubgoalTarget::FractionOfEpisode),
            NavPreset::McrParity => (0.2, SubgoalTarget::AlfredIndexOver25),
        };
        NavConfig {
            preset,
            views: Views::Panoramic,
            sizes,
            vocab_size,
            channels,
            cells: hacr_vision::CELLS,
            dropout: 0.3,
            subgoal_weight: 0.2,
            progress_weight,
            subgoal_target,
            kernel: CellKernel::Fused,
        }
    }

    /// Classes of the action head: 6 (`paper`) or 7 (`mcr_parity`).
    pub fn actions(&self) -> usize {
        match self.preset {
            NavPreset::Paper => 6,
            NavPreset::McrParity => 7,
        }
    }

    /// Width of the token encodings.
    pub fn language(&self) -> usize {
        2 * self.sizes.language_hidden
    }

    /// Width of the grounded views: one response per filter, cell and view.
    pub fn grounded(&self) -> usize {
        self.sizes.filters * self.cells * self.views.count()
    }

    /// Width of the LSTM's input: grounded views, attended language, previous action, object.
    pub fn lstm_input(&self) -> usize {
        self.grounded()
            + self.language()
            + self.sizes.action_embedding
            + self.sizes.object_projection
    }

    /// Width of the heads' input: the LSTM's output and its input.
    pub fn head_input(&self) -> usize {
        self.sizes.hidden + self.lstm_input()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_sources_and_sizes_parse_by_name() {
        assert_eq!("none".parse::<ObjectSource>().unwrap(), ObjectSource::Blank);
        assert_eq!("small".parse::<NavSizes>().unwrap(), NavSizes::SMALL);
        assert_eq!(
            "truth".parse::<ObjectSource>().unwrap_err().to_string(),
            r#"unknown object source "truth": give gt, oem, mixed or none"#
        );
        assert_eq!(
            "huge".parse::<NavSizes>().unwrap_err().to_string(),
            r#"unknown sizes "huge": give small, paper or tiny"#
        );
    }
}
