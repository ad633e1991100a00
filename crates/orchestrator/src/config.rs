//! How the agent runs an episode: the limits, every hand-written inference rule of
//! hacr-model.md §14 as a named option (grouped in the `paper` and `mcr_parity` presets), the
//! look-around accounting switch (P15) and which levels are replaced by their oracles.

use std::str::FromStr;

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

impl FromStr for PccGrammar {
    type Err = OrchestratorError;

    /// Parses `off` or `constrained`.
    fn from_str(text: &str) -> Result<PccGrammar, OrchestratorError> {
        match text {
            "off" => Ok(PccGrammar::Off),
            "constrained" => Ok(PccGrammar::Constrained),
            other => Err(value_error(other, "off or constrained")),
        }
    }
}

/// The public code's 20-action history rules (§14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HistoryRules {
    /// The window of the master's last actions read.
    pub window: usize,
    /// More MANIPULATEs than this in the window mask MANIPULATE.
    pub max_manipulate: usize,
}

impl FromStr for HistoryRules {
    type Err = OrchestratorError;

    /// Parses `WINDOW,MAX_MANIPULATE`, e.g. `20,3`.
    fn from_str(text: &str) -> Result<HistoryRules, OrchestratorError> {
        let bad = || value_error(text, "WINDOW,MAX_MANIPULATE (two counts)");
        let (window, max) = text.split_once(',').ok_or_else(bad)?;
        Ok(HistoryRules {
            window: window.trim().parse().map_err(|_| bad())?,
            max_manipulate: max.trim().parse().map_err(|_| bad())?,
        })
    }
}

/// A rule's option as a command line gives it: the word that turns the rule off, or the
/// rule's value. `Setting<HistoryRules>` and `Setting<f64>` (`--nochange-fail`) are turned off
/// by `off`, `Setting<usize>` (`--max-chain`) by `none`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setting<T> {
    /// The rule is off.
    Off,
    /// The rule with this value.
    On(T),
}

impl<T> Setting<T> {
    /// The value, `None` when the rule is off.
    pub fn value(self) -> Option<T> {
        match self {
            Setting::Off => None,
            Setting::On(value) => Some(value),
        }
    }
}

/// `off_word` as [`Setting::Off`], else `text` read as a value, the error saying `expected`.
fn setting<T: FromStr>(
    text: &str,
    off_word: &str,
    expected: &'static str,
) -> Result<Setting<T>, OrchestratorError> {
    if text == off_word {
        return Ok(Setting::Off);
    }
    let value = text.parse().map_err(|_| value_error(text, expected))?;
    Ok(Setting::On(value))
}

impl FromStr for Setting<HistoryRules> {
    type Err = OrchestratorError;

    /// Parses `off` or `WINDOW,MAX_MANIPULATE`.
    fn from_str(text: &str) -> Result<Self, OrchestratorError> {
        setting(text, "off", "off or WINDOW,MAX_MANIPULATE (two counts)")
    }
}

impl FromStr for Setting<f64> {
    type Err = OrchestratorError;

    /// Parses `off` or a threshold.
    fn from_str(text: &str) -> Result<Self, OrchestratorError> {
        setting(text, "off", "off or a number")
    }
}

impl FromStr for Setting<usize> {
    type Err = OrchestratorError;

    /// Parses `none` or a count.
    fn from_str(text: &str) -> Result<Self, OrchestratorError> {
        setting(text, "none", "none or a number")
    }
}

/// The error of an option's value `text` that is not `expected`.
fn value_error(text: &str, expected: &'static str) -> OrchestratorError {
    OrchestratorError::Value {
        value: text.to_string(),
        expected,
    }
}

/// Parses a shard `K/N` (shard `K` of `N`, `K` from 0); [`eval_items`](crate::eval_items)
/// checks that `K < N`.
pub fn parse_shard(text: &str) -> Result<(usize, usize), OrchestratorError> {
    let bad = || value_error(text, "K/N, e.g. 0/2");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let count = |part: &str| part.trim().parse().map_err(|_| bad());
    Ok((count(k)?, count(n)?))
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

impl FromStr for Oracles {
    type Err = OrchestratorError;

    /// [`Oracles::parse`].
    fn from_str(list: &str) -> Result<Oracles, OrchestratorError> {
        Oracles::parse(list)
    }
}

/// Changes to a preset's §14 rules, one by one, as an evaluation's command line gives them;
/// each `None` keeps the preset's.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RuleOverrides {
    /// How the plan is decoded.
    pub pcc_grammar: Option<PccGrammar>,
    /// Steps MANIPULATE is masked for at the start and after each attempt.
    pub manipulate_cooldown: Option<usize>,
    /// The history rules, or off.
    pub history_rules: Option<Setting<HistoryRules>>,
    /// The gate's threshold on the masker's presence score.
    pub gate_min_score: Option<f32>,
    /// The no-change threshold of an interaction step, or off.
    pub nochange_fail: Option<Setting<f64>>,
    /// Interactions per MANIPULATE, or no limit.
    pub max_chain: Option<Setting<usize>>,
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
    /// The gate's threshold on the masker's presence score for the subtask's object.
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
            // The paper's gate passes any detection of the object, and a detector keeps weak
            // ones out; hacr's learned masker always offers a candidate, so its presence score
            // needs a floor: 0.02 gave the best SR of 0, 0.02, 0.1 and 0.3 on 150 train
            // trajectories (docs/results/agent.md). The simulator's instances score 1.
            gate_min_score: 0.02,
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

    /// These options with the rules `rules` changes.
    pub fn with_rules(self, rules: &RuleOverrides) -> AgentConfig {
        AgentConfig {
            pcc_grammar: rules.pcc_grammar.unwrap_or(self.pcc_grammar),
            manipulate_cooldown: rules
                .manipulate_cooldown
                .unwrap_or(self.manipulate_cooldown),
            history_rules: rules
                .history_rules
                .map_or(self.history_rules, Setting::value),
            gate_min_score: rules.gate_min_score.unwrap_or(self.gate_min_score),
            nochange_fail: rules
                .nochange_fail
                .map_or(self.nochange_fail, Setting::value),
            max_chain: rules.max_chain.map_or(self.max_chain, Setting::value),
            ..self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rule_values_parse_and_name_what_they_take() {
        assert_eq!(
            "constrained".parse::<PccGrammar>().unwrap(),
            PccGrammar::Constrained
        );
        let rules = "20, 3".parse::<Setting<HistoryRules>>().unwrap();
        let expected = HistoryRules {
            window: 20,
            max_manipulate: 3,
        };
        assert_eq!(rules, Setting::On(expected));
        assert_eq!(
            "off".parse::<Setting<HistoryRules>>().unwrap(),
            Setting::Off
        );
        assert_eq!("off".parse::<Setting<f64>>().unwrap(), Setting::Off);
        assert_eq!("0.5".parse::<Setting<f64>>().unwrap(), Setting::On(0.5));
        assert_eq!("none".parse::<Setting<usize>>().unwrap(), Setting::Off);
        assert_eq!("4".parse::<Setting<usize>>().unwrap(), Setting::On(4));
        assert_eq!(parse_shard("1/3").unwrap(), (1, 3));
        let alone = "off".parse::<HistoryRules>().unwrap_err().to_string();
        assert_eq!(
            alone,
            r#"give WINDOW,MAX_MANIPULATE (two counts), not "off""#
        );
        let errors = [
            "greedy".parse::<PccGrammar>().unwrap_err(),
            "20".parse::<Setting<HistoryRules>>().unwrap_err(),
            "20,x".parse::<Setting<HistoryRules>>().unwrap_err(),
            "none".parse::<Setting<f64>>().unwrap_err(),
            "off".parse::<Setting<usize>>().unwrap_err(),
            parse_shard("1").unwrap_err(),
        ];
        let messages: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
        assert_eq!(
            messages,
            [
                r#"give off or constrained, not "greedy""#,
                r#"give off or WINDOW,MAX_MANIPULATE (two counts), not "20""#,
                r#"give off or WINDOW,MAX_MANIPULATE (two counts), not "20,x""#,
                r#"give off or a number, not "none""#,
                r#"give none or a number, not "off""#,
                r#"give K/N, e.g. 0/2, not "1""#,
            ]
        );
    }

    #[test]
    fn overrides_change_only_the_rules_they_name() {
        let parity = AgentConfig::preset(Preset::McrParity);
        assert_eq!(parity.clone().with_rules(&RuleOverrides::default()), parity);
        let rules = RuleOverrides {
            history_rules: Some(Setting::Off),
            max_chain: Some(Setting::On(5)),
            gate_min_score: Some(0.5),
            ..RuleOverrides::default()
        };
        let changed = parity.clone().with_rules(&rules);
        assert_eq!(changed.history_rules, None);
        assert_eq!(changed.max_chain, Some(5));
        assert_eq!(changed.gate_min_score, 0.5);
        assert_eq!(changed.nochange_fail, parity.nochange_fail);
        assert_eq!(changed.pcc_grammar, PccGrammar::Constrained);
    }
}
