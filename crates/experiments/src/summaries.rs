//! The human summaries of the quickstart (quickstart.rs builds its configuration and report):
//! what `cargo xtask quickstart` prints before and after the run; and what `train-agent`
//! prints at its end.

use std::path::Path;

use hacr_orchestrator::EvalFigures;

use crate::{AgentReport, QuickstartConfig, QuickstartReport};

impl QuickstartConfig {
    /// The line the quickstart opens with: what is trained on which series, and what is scored.
    pub fn describe(&self) -> String {
        format!(
            "hacr quickstart: every level trained small on procedural episodes of series {} (the expert planner, template language written for hacr; no download), then the whole agent closed-loop on {} episodes of series {}.",
            self.series,
            self.eval_episodes,
            self.eval_series()
        )
    }
}

impl QuickstartReport {
    /// What the quickstart prints after the run into `out`, `seconds` in all: the levels, the
    /// agent's tables, the learned masker's and the flat baseline's figures, the charts and
    /// the GIF.
    pub fn summary(&self, out: &Path, seconds: f64) -> String {
        let (agent, masker) = (&self.outcome.report, &self.learned_masker.report);
        let sr_gc = |f: &EvalFigures| (100.0 * f.sr, 100.0 * f.gc);
        let ((osr, ogc), (lsr, lgc)) = (sr_gc(&agent.overall), sr_gc(&masker.overall));
        let mut text = format!(
            "\n{}\nThe whole agent closed-loop, every level learned (PCC, OEM, master with loop escape, seven policies), masks from the simulator's instances (ALFRED's choice rule), {} episodes:\n{}\n{}\nwith the learned masker instead: SR {lsr:.2}%, GC {lgc:.2}% (simulator's instances: SR {osr:.2}%, GC {ogc:.2}%); failed episodes whose first failure is a mask: {:.2}%; the evaluations {:.1} s\n",
            self.levels_table(),
            self.outcome.records.len(),
            agent.table(),
            agent.end_table(),
            100.0 * masker.mask_first_share,
            self.eval_s
        );
        if let Some(flat) = &self.flat {
            let (fsr, fgc) = sr_gc(&flat.report.overall);
            text += &format!("the flat baseline (one network over every action, all instructions concatenated; the paper's Table 2b), simulator's instances: SR {fsr:.2}%, GC {fgc:.2}% against the whole agent's {osr:.2}%, {ogc:.2}%\n");
        }
        text += "\nProcedural rooms are small and their language is templated: this shows the levels learn and compose, not how ALFRED's rooms go (docs/results/agent.md).\n";
        let charts: Vec<String> = self
            .charts
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        text += &format!("charts: {}\n", charts.join(", "));
        text += &match &self.gif {
            Some(path) => format!("one episode as a GIF: {}\n", path.display()),
            None => "no episode to draw\n".into(),
        };
        let out = out.display();
        text + &format!(
            "checkpoints in {out} (try: cargo xtask eval --run {out} --limit 10); {seconds:.1} s in all\n"
        )
    }
}

impl AgentReport {
    /// What `train-agent` prints at its end: the timing table, and how to score the run.
    pub fn summary(&self) -> String {
        let run = self.run.display();
        format!(
            "{}\nevery level is in {run}; score it with `cargo xtask eval --run {run}` (add --masker learned for its own masker)\n",
            self.table()
        )
    }
}
