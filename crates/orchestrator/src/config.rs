//! How the agent runs an episode: the limits, every hand-written inference rule of
//! hacr-model.md §14 as a named option (grouped in the `paper` and `mcr_parity` presets), the
//! look-around accounting switch (P15) and which levels are replaced by their oracles.

use serde::{Deserialize, Serialize};

use hacr_types::Budget;

use crate::OrchestratorError;

/// The two groups of §14 options.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's agent: no hand-written rule beyond the gate and obstruction evasion.
    Paper,
    /// The public code's rules, its defects replaced (grammar-constrained plans, every chain
    /// link counted).
    McrParity,
}

impl Preset {
    /// Parses `paper` or `mcr_parity`.
    pub fn parse(name: &str) -> Result<Preset, OrchestratorError> {
        match name {
            "paper" => Ok(Preset::Paper),
            "mcr_parity" => Ok(Preset::McrParity),
            other => Err(OrchestratorError::Config(format!(
                "unknown preset {other:?}: give paper or mcr_parity"
            ))),
        }
    }
}

/// How the PCC's labels become a plan (§14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PccGrammar {
    /// Each instruction's best label; a plan breaking the grammar ends the episode as
    /// `InvalidPlan`.
    Off,
    /// The most probable plan that keeps the grammar: starts with GotoLocation, every
    /// GotoLocation followed by at least one interaction, ends with an interaction.
    Constrained,
}

/// The public code's 20-action history rules (§14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HistoryRules {
    /// The window of the master's last actions read.
    pub window: usize,
    /// More MANIPULATEs than this in the window mask MANIPULATE.
    pub max_manipulate: usize,
}

/// How the side views of the panorama are paid for (P15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LookAround {
    /// A non-moving peek: the four side views cost nothing (ALFRED's validation setting of the
    /// public code).
    Peek,
    /// Each navigation step costs 8 more steps (turn and undo for each side view), as the
    /// public code's leaderboard runs count them.
    Counted,
}

impl LookAround {
    /// Steps charged per navigation step for the side views.
    pub fn cost(self) -> usize {
        match self {
            LookAround::Peek => 0,
            LookAround::Counted => 8,
        }
    }
}

/// Levels replaced by their oracles, so any level's share of the failures can be measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Oracles {
    /// The ground-truth plan instead of the PCC's.
    pub pcc: bool,
    /// The ground-truth object of each subtask instead of the OEM's.
    pub oem: bool,
    /// The planner's shortest path to the subgoal's end pose instead of the master.
    pub nav: bool,
    /// The expert's interactions of the subgoal, from the current pose, instead of the
    /// policies.
    pub interactions: bool,
    /// `target` masks (the subgoal's own objects' instances) instead of the masker.
    pub masks: bool,
}

impl Oracles {
    /// Parses a comma list of `pcc`, `oem`, `nav`, `interactions`, `masks` (or `all`, or an
    /// empty string for none).
    pub fn parse(list: &str) -> Result<Oracles, OrchestratorError> {
        let mut o = Oracles::default();
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            match name {
                "pcc" => o.pcc = true,
                "oem" => o.oem = true,
                "nav" => o.nav = true,
                "interactions" => o.interactions = true,
                "masks" => o.masks = true,
                "all" => {
                    o = Oracles {
                        pcc: true,
                        oem: true,
                        nav: true,
                        interactions: true,
                        masks: true,
                    }
                }
                other => {
                    return Err(OrchestratorError::Config(format!(
                        "unknown oracle {other:?}: give pcc, oem, nav, interactions, masks or all"
                    )))
                }
            }
        }
        Ok(o)
    }

    /// The names of the levels replaced, comma-separated (`none` when none is).
    pub fn describe(&self) -> String {
        let names: Vec<&str> = [
            (self.pcc, "pcc"),
            (self.oem, "oem"),
            (self.nav, "nav"),
            (self.interactions, "interactions"),
            (self.masks, "masks"),
        ]
        .into_iter()
        .filter_map(|(on, n)| on.then_some(n))
        .collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(",")
        }
    }
}

/// Everything that decides how an episode runs besides the levels' weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// The preset the options below came from (they may have been changed one by one since).
    pub preset: Preset,
    /// ALFRED's limits: steps (navigation and interaction, +1 per MANIPULATE, +2 for a gate
    /// miss) and failed actions.
    pub budget: Budget,
    /// How the plan is decoded.
    pub pcc_grammar: PccGrammar,
    /// MANIPULATE is masked in the first steps and for this many steps after each attempt.
    pub manipulate_cooldown: usize,
    /// The history rules, or `None`.
    pub history_rules: Option<HistoryRules>,
    /// The gate's threshold on the masker's best score for the subtask's object.
    pub gate_min_score: f32,
    /// An interaction step whose ego features change by less than this (L2) counts as failed;
    /// `None` turns the rule off.
    pub nochange_fail: Option<f64>,
    /// Interactions run per MANIPULATE, chaining to the next GotoLocation (`None`: no limit).
    pub max_chain: Option<usize>,
    /// Obstruction evasion's threshold on the ego features' L2 change; `None` turns it off.
    pub obstruction_threshold: Option<f64>,
    /// The loop escape module's window `W` (exact comparison of the ego features, checks from
    /// `2W` observations on), or `None` for no loop escape.
    pub lem_window: Option<usize>,
    /// How the side views are paid for.
    pub look_around: LookAround,
    /// The levels replaced by oracles.
    pub oracles: Oracles,
    /// The global seed every episode's random stream is drawn from.
    pub seed: u64,
    /// The flat baseline instead of the hierarchy (hacr-model.md §15, the paper's Table 2b):
    /// one policy acts the whole episode from the goal and every instruction concatenated,
    /// over all low actions; no PCC, OEM, master, gate or loop escape, and the oracles other
    /// than `masks` do not apply.
    #[serde(default)]
    pub flat: bool,
    /// No OEM (the paper's Table 2a): the master reads the background class for every subtask
    /// (a master trained with `ObjectSource::Blank`), and with no object to look for the
    /// MANIPULATE gate lets every MANIPULATE through.
    #[serde(default)]
    pub no_oem: bool,
}

impl AgentConfig {
    /// The options of `preset`, ALFRED's leaderboard limits (1,000 steps, 10 failures), peeked
    /// side views, no oracle, seed 1.
    pub fn preset(preset: Preset) -> AgentConfig {
        let common = AgentConfig {
            preset,
            budget: Budget::default(),
            pcc_grammar: PccGrammar::Off,
            manipulate_cooldown: 0,
            history_rules: None,
            gate_min_score: 0.0,
            nochange_fail: None,
            max_chain: None,
            obstruction_threshold: Some(1.0),
            lem_window: Some(10),
            look_around: LookAround::Peek,
            oracles: Oracles::default(),
            seed: 1,
            flat: false,
            no_oem: false,
        };
        match preset {
            Preset::Paper => common,
            Preset::McrParity => AgentConfig {
                pcc_grammar: PccGrammar::Constrained,
                manipulate_cooldown: 3,
                history_rules: Some(HistoryRules {
                    window: 20,
                    max_manipulate: 3,
                }),
                gate_min_score: 0.3,
                nochange_fail: Some(1.0),
                max_chain: Some(3),
                ..common
            },
        }
    }
}
