//! What the master and the interaction policies read of an annotation: the public code's
//! subtask texts by default, or one of the paper's language ablations (hacr-model.md §4 and
//! §15: strict pairs, the single navigation instruction, the goal sentence only, no language).
//! The PCC and the OEM always read the instructions themselves: the plan and the objects are
//! what the hierarchy runs on, and the ablations change what the levels below them read.

use std::str::FromStr;

use hacr_types::TypesError;
use serde::{Deserialize, Serialize};

use crate::Subtask;

/// The one text every subtask and every policy reads under [`Reading::Blank`]: a constant, so
/// the networks get no information from language.
pub const BLANK_TEXT: &str = "<blank>";

/// What the master and the interaction policies read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reading {
    /// Subtask `j` is every instruction from GotoLocation `j` up to the next one (the public
    /// code's rule); each policy reads its own instruction.
    #[default]
    Subtasks,
    /// Subtask `j` is GotoLocation `j`'s instruction and the one after it (the paper's pair,
    /// §3.2.1); the policies read their own instruction.
    StrictPair,
    /// Subtask `j` is GotoLocation `j`'s instruction alone (the paper's "single navigation
    /// instruction", Table 4); the policies read their own instruction.
    NavigationOnly,
    /// Every subtask and every policy reads the goal sentence instead of the instructions
    /// (the paper's "goal only", Table 8).
    GoalOnly,
    /// Every subtask and every policy reads [`BLANK_TEXT`] (the paper's "no language",
    /// Table 4).
    Blank,
}

impl Reading {
    /// Every reading, the default first.
    pub const ALL: [Reading; 5] = [
        Reading::Subtasks,
        Reading::StrictPair,
        Reading::NavigationOnly,
        Reading::GoalOnly,
        Reading::Blank,
    ];

    /// Its name on the command line and in manifests.
    pub fn name(self) -> &'static str {
        match self {
            Reading::Subtasks => "subtasks",
            Reading::StrictPair => "strict-pair",
            Reading::NavigationOnly => "navigation-only",
            Reading::GoalOnly => "goal-only",
            Reading::Blank => "blank",
        }
    }

    /// The reading named `name`, if any.
    pub fn parse(name: &str) -> Option<Reading> {
        Reading::ALL.into_iter().find(|r| r.name() == name)
    }

    /// The names [`FromStr`] takes, in words.
    const NAMES: &'static str = "subtasks, strict-pair, navigation-only, goal-only, blank";

    /// Whether the interaction policies read something else than their own instruction.
    pub fn changes_policies(self) -> bool {
        matches!(self, Reading::GoalOnly | Reading::Blank)
    }

    /// What the master reads for `cut`, a subtask of `instructions` (from [`crate::subtasks`]),
    /// in an annotation whose goal sentence is `goal`.
    pub fn subtask_text(self, cut: &Subtask, instructions: &[String], goal: &str) -> String {
        let joined = |end: usize| {
            let end = end.min(cut.instructions.end).min(instructions.len());
            let start = cut.instructions.start.min(end);
            instructions[start..end]
                .iter()
                .map(|t| t.trim())
                .collect::<Vec<_>>()
                .join(" ")
        };
        match self {
            Reading::Subtasks => cut.text.clone(),
            Reading::StrictPair => joined(cut.instructions.start + 2),
            Reading::NavigationOnly => joined(cut.instructions.start + 1),
            Reading::GoalOnly => goal_text(goal),
            Reading::Blank => BLANK_TEXT.to_string(),
        }
    }

    /// What an interaction policy reads for its own instruction `instruction` in an annotation
    /// whose goal sentence is `goal`.
    pub fn policy_text(self, instruction: &str, goal: &str) -> String {
        match self {
            Reading::Subtasks | Reading::StrictPair | Reading::NavigationOnly => {
                instruction.to_string()
            }
            Reading::GoalOnly => goal_text(goal),
            Reading::Blank => BLANK_TEXT.to_string(),
        }
    }
}

impl FromStr for Reading {
    type Err = TypesError;

    /// Parses a [`Reading::name`], underscores read as hyphens (`strict_pair`).
    fn from_str(name: &str) -> Result<Reading, TypesError> {
        Reading::parse(&name.replace('_', "-"))
            .ok_or_else(|| TypesError::unknown_option("reading", name, Reading::NAMES))
    }
}

/// The goal sentence as read, [`BLANK_TEXT`] for an empty one (an encoder reads at least one
/// token).
fn goal_text(goal: &str) -> String {
    match goal.trim() {
        "" => BLANK_TEXT.to_string(),
        g => g.to_string(),
    }
}

impl std::fmt::Display for Reading {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_parse_by_name_with_either_separator() {
        assert_eq!(
            "strict_pair".parse::<Reading>().unwrap(),
            Reading::StrictPair
        );
        for reading in Reading::ALL {
            assert_eq!(reading.name().parse::<Reading>().unwrap(), reading);
        }
        let names: Vec<&str> = Reading::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(Reading::NAMES, names.join(", "));
        assert_eq!(
            "all".parse::<Reading>().unwrap_err().to_string(),
            r#"unknown reading "all": give subtasks, strict-pair, navigation-only, goal-only, blank"#
        );
    }
}
