//! A policy's shape: the preset (factorised or one stream) and the layer sizes.

use std::str::FromStr;

use hacr_types::TypesError;
use serde::{Deserialize, Serialize};

use hacr_types::LowAction;

use crate::{PolicyKind, FLAT_ACTIONS};

/// How the action and the object class are computed (hacr-model.md §9, §14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Preset {
    /// The paper's factorised policy: the action module (APM) and the interactive perception
    /// module (IPM) each attend the language, ground it in the view and run an LSTM of their
    /// own; the word encoder is shared.
    Paper,
    /// The public code's single stream: one attention, one VL-Ground, one LSTM feeding both
    /// heads.
    McrParity,
}

impl Preset {
    /// Whether the action and the class have streams of their own.
    pub fn factorised(self) -> bool {
        self == Preset::Paper
    }

    /// The command-line name: `paper` or `mcr_parity`.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::McrParity => "mcr_parity",
        }
    }

    /// Parses a [`Preset::name`].
    pub fn parse(name: &str) -> Option<Preset> {
        match name {
            "paper" => Some(Preset::Paper),
            "mcr_parity" => Some(Preset::McrParity),
            _ => None,
        }
    }
}

/// Layer sizes. [`Sizes::PAPER`] are hacr-model.md §9's; [`Sizes::SMALL`] are the defaults that
/// train all seven policies on ALFRED's train split in the time the issue allows on 2 cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sizes {
    /// Word embedding width.
    pub embedding: usize,
    /// BiLSTM hidden size per direction (the token encodings are twice as wide).
    pub language_hidden: usize,
    /// Width of the attention's keys and queries.
    pub attention: usize,
    /// Dynamic filters made from the attended language.
    pub filters: usize,
    /// Previous-action embedding width.
    pub action_embedding: usize,
    /// The decoder LSTM's hidden size.
    pub hidden: usize,
    /// The class head's hidden layer.
    pub class_hidden: usize,
}

impl Sizes {
    /// The paper's sizes (embedding 100, BiLSTM 512, attention 128, 3 filters, LSTM 1024).
    pub const PAPER: Sizes = Sizes {
        embedding: 100,
        language_hidden: 512,
        attention: 128,
        filters: 3,
        action_embedding: 100,
        hidden: 1024,
        class_hidden: 1024,
    };

    /// A quarter of the paper's widths, with its attention and filters.
    pub const SMALL: Sizes = Sizes {
        embedding: 64,
        language_hidden: 128,
        attention: 64,
        filters: 3,
        action_embedding: 32,
        hidden: 256,
        class_hidden: 256,
    };

    /// Tiny sizes for tests.
    pub const TINY: Sizes = Sizes {
        embedding: 8,
        language_hidden: 8,
        attention: 8,
        filters: 2,
        action_embedding: 4,
        hidden: 16,
        class_hidden: 16,
    };

    /// Parses `paper`, `small` or `tiny`.
    pub fn parse(name: &str) -> Option<Sizes> {
        match name {
            "paper" => Some(Sizes::PAPER),
            "small" => Some(Sizes::SMALL),
            "tiny" => Some(Sizes::TINY),
            _ => None,
        }
    }
}

impl FromStr for Sizes {
    type Err = TypesError;

    /// Parses `paper`, `small` or `tiny`.
    fn from_str(name: &str) -> Result<Sizes, TypesError> {
        Sizes::parse(name)
            .ok_or_else(|| TypesError::unknown_option("sizes", name, "small, paper or tiny"))
    }
}

/// Everything that fixes a policy network's tensors; written as the checkpoint's `config.json`
/// and compared when a run resumes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyConfig {
    /// The subgoals it answers for.
    pub kind: PolicyKind,
    /// Factorised or one stream.
    pub preset: Preset,
    /// Layer sizes.
    pub sizes: Sizes,
    /// Word vocabulary size.
    pub vocab_size: usize,
    /// Channels of the frozen encoder's feature map (64 for the compact encoder, 512 for
    /// ResNet-18); the filters are this wide.
    pub channels: usize,
    /// Cells of the feature map (7 x 7).
    pub cells: usize,
    /// Dropout on the raw features and on the LSTM's h and c in training (the code's 0.3).
    pub dropout: f32,
    /// Actions one invocation may take before it is cut off (counted in the episode budget;
    /// the flat baseline's invocation is the episode, cut by the episode's limits).
    pub max_steps: usize,
    /// Whether the class head reads the object in hand: the class the agent holds when the
    /// invocation starts, then the class of the invocation's own last Pickup (so a Cool picks
    /// back what it put in). Checkpoints written before the field existed read `false`.
    #[serde(default)]
    pub memory: bool,
    /// Whether the policy may also move and look (the flat baseline's actions, navigation
    /// included), so from a start the master leaves it can step and look before it acts.
    /// Checkpoints written before the field existed read `false`.
    #[serde(default)]
    pub moves: bool,
    /// Whether the class head reads the plan's object: the class the OEM (or its oracle) gives
    /// the subtask the invocation belongs to, so where the words leave the object open (Spoon
    /// or Ladle, Knife or ButterKnife) the plan decides. Checkpoints written before the field
    /// existed read `false`.
    #[serde(default)]
    pub plan_object: bool,
}

impl PolicyConfig {
    /// The configuration of `kind` under `preset` with `sizes`, for a vocabulary of
    /// `vocab_size` words and features of `channels` x 49.
    pub fn new(
        kind: PolicyKind,
        preset: Preset,
        sizes: Sizes,
        vocab_size: usize,
        channels: usize,
    ) -> PolicyConfig {
        PolicyConfig {
            kind,
            preset,
            sizes,
            vocab_size,
            channels,
            cells: hacr_vision::CELLS,
            dropout: 0.3,
            max_steps: if kind == PolicyKind::Flat { 1000 } else { 20 },
            memory: false,
            moves: false,
            plan_object: false,
        }
    }

    /// The same configuration with navigation actions in the head, or not.
    pub fn with_moves(mut self, moves: bool) -> PolicyConfig {
        self.moves = moves;
        self
    }

    /// The actions the head answers over, STOP last: the kind's, or with
    /// [`PolicyConfig::moves`] every low action.
    pub fn actions(&self) -> &'static [LowAction] {
        match self.moves {
            true => &FLAT_ACTIONS,
            false => self.kind.actions(),
        }
    }

    /// The head index of `action`; `None` for an action outside [`PolicyConfig::actions`].
    pub fn action_index(&self, action: LowAction) -> Option<usize> {
        self.actions().iter().position(|&a| a == action)
    }

    /// Index of STOP in [`PolicyConfig::actions`].
    pub fn stop_index(&self) -> usize {
        self.actions().len() - 1
    }

    /// The previous-action input at the first step, when no action precedes it.
    pub fn start_index(&self) -> usize {
        self.actions().len()
    }

    /// The same configuration with the object in hand read by the class head, or not.
    pub fn with_memory(mut self, memory: bool) -> PolicyConfig {
        self.memory = memory;
        self
    }

    /// The same configuration with the plan's object read by the class head, or not.
    pub fn with_plan_object(mut self, plan_object: bool) -> PolicyConfig {
        self.plan_object = plan_object;
        self
    }

    /// Width of one stream's grounded view: one response per filter and cell.
    pub fn grounded(&self) -> usize {
        self.sizes.filters * self.cells
    }

    /// Width of the token encodings.
    pub fn language(&self) -> usize {
        2 * self.sizes.language_hidden
    }

    /// Width of the LSTM's input: grounded view, attended language, previous action.
    pub fn lstm_input(&self) -> usize {
        self.grounded() + self.language() + self.sizes.action_embedding
    }

    /// Width of a head's input: the LSTM's output and its input.
    pub fn head_input(&self) -> usize {
        self.sizes.hidden + self.lstm_input()
    }

    /// Width of the class head's input: a head's input, the object in hand's embedding with
    /// [`PolicyConfig::memory`] and the plan's object's with [`PolicyConfig::plan_object`]
    /// (each as wide as the previous action's).
    pub fn class_input(&self) -> usize {
        let embeddings = usize::from(self.memory) + usize::from(self.plan_object);
        self.head_input() + embeddings * self.sizes.action_embedding
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_by_name() {
        assert_eq!("paper".parse::<Sizes>().unwrap(), Sizes::PAPER);
        assert_eq!("tiny".parse::<Sizes>().unwrap(), Sizes::TINY);
        assert_eq!(
            "huge".parse::<Sizes>().unwrap_err().to_string(),
            r#"unknown sizes "huge": give small, paper or tiny"#
        );
    }
}
