//! The reports of `cargo xtask bench`: a training step timed per kernel (`pcc-step`,
//! `master-step`), the simulator's steps and panoramas per room type (`sim`), and the
//! interaction policies' resident memory and step (`policies`), each as a table and as JSON.

use hacr_interaction_policies::PolicyBench;
use hacr_language::LstmKernel;
use hacr_master_policy::{CellKernel, MasterStepBench, MasterStepShape, NavSizes};
use hacr_orchestrator::OrchestratorError;
use hacr_pcc::StepBench;
use hacr_sim::RoomTiming;
use hacr_types::Table;
use serde_json::{json, Value};

/// One kernel's timed steps.
#[derive(Debug, Clone, PartialEq)]
pub struct KernelTimes {
    /// The kernel's name (`fused`, `composed`).
    pub kernel: String,
    /// Milliseconds of each timed step, sorted.
    pub times_ms: Vec<f64>,
}

impl KernelTimes {
    /// The median, the fastest and the slowest step.
    pub fn spread(&self) -> (f64, f64, f64) {
        let t = &self.times_ms;
        match t.is_empty() {
            true => (f64::NAN, f64::NAN, f64::NAN),
            false => (t[t.len() / 2], t[0], t[t.len() - 1]),
        }
    }
}

/// A training step timed per kernel.
#[derive(Debug, Clone, PartialEq)]
pub struct StepTimings {
    /// `pcc-step` or `master-step`.
    pub bench: String,
    /// The line above the table: the step's shape, the threads and the steps timed.
    pub heading: String,
    /// What the step holds (batch, tokens, threads, ...), recorded in the JSON.
    pub settings: Value,
    /// Texts per step, for a texts-per-second column (`pcc-step`).
    pub texts: Option<usize>,
    /// Each kernel's steps, the first kernel first.
    pub runs: Vec<KernelTimes>,
}

/// The training step `bench pcc-step` or `bench master-step` times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepTarget {
    /// The paper-sized PCC on `batch` texts of `seq_len` tokens.
    Pcc {
        /// Texts per step.
        batch: usize,
        /// Tokens per text.
        seq_len: usize,
    },
    /// The master of these sizes on [`MasterStepShape::default`]'s batch.
    Master(NavSizes),
}

/// Times `steps` training steps of `target` after `warmup` untimed ones, once per kernel of
/// `kernels` (the master's cell kernel of the same name), recording the `threads` it ran on.
pub fn time_steps(
    target: StepTarget,
    kernels: &[LstmKernel],
    (warmup, steps): (usize, usize),
    threads: usize,
) -> Result<StepTimings, OrchestratorError> {
    let failed = |e: &dyn std::fmt::Display| OrchestratorError::Config(format!("timing: {e}"));
    let shape = MasterStepShape::default();
    let mut settings = json!({"threads": threads});
    let mut runs = Vec::new();
    for &kernel in kernels {
        let times_ms = match target {
            StepTarget::Pcc { batch, seq_len } => StepBench::paper(batch, seq_len, kernel)
                .and_then(|mut bench| bench.time(warmup, steps))
                .map_err(|e| failed(&e))?,
            StepTarget::Master(sizes) => {
                let cell = match kernel {
                    LstmKernel::Fused => CellKernel::Fused,
                    LstmKernel::Composed => CellKernel::Composed,
                };
                let mut bench = MasterStepBench::new(sizes, cell, shape).map_err(|e| failed(&e))?;
                settings["parameters"] = json!(bench.parameters());
                bench.time(warmup, steps).map_err(|e| failed(&e))?
            }
        };
        let kernel = format!("{kernel:?}").to_lowercase();
        runs.push(KernelTimes { kernel, times_ms });
    }
    let timed = format!("{threads} threads, {steps} timed steps after {warmup} warm-up");
    Ok(match target {
        StepTarget::Pcc { batch, seq_len } => {
            settings["batch"] = json!(batch);
            settings["seq_len"] = json!(seq_len);
            StepTimings {
                bench: "pcc-step".into(),
                heading: format!("batch {batch}, {seq_len} tokens, {timed}"),
                settings,
                texts: Some(batch),
                runs,
            }
        }
        StepTarget::Master(_) => {
            let s = shape;
            let heading = format!(
                "batch {}, {} navigation steps, {} tokens per subtask, 5 views of {} x 49, {} parameters, {timed}",
                s.batch, s.steps, s.tokens, s.channels, settings["parameters"]
            );
            settings["batch"] = json!(s.batch);
            settings["steps"] = json!(s.steps);
            settings["tokens"] = json!(s.tokens);
            settings["channels"] = json!(s.channels);
            StepTimings {
                bench: "master-step".into(),
                heading,
                settings,
                texts: None,
                runs,
            }
        }
    })
}

impl StepTimings {
    /// What `bench pcc-step` and `bench master-step` print: the heading and the table.
    pub fn summary(&self) -> String {
        format!("{}\n{}", self.heading, self.table())
    }

    /// One row per kernel: median, fastest and slowest step (and texts per second).
    pub fn table(&self) -> Table {
        let mut header = vec!["benchmark", "median ms", "min ms", "max ms"];
        header.extend(self.texts.map(|_| "texts/s"));
        let mut table = Table::new(&header);
        for run in &self.runs {
            let (median, min, max) = run.spread();
            let ms = [median, min, max].map(|t| format!("{t:.1}"));
            let rate = self
                .texts
                .map(|n| format!("{:.0}", n as f64 / (median / 1000.0)));
            let name = format!("{} ({})", self.bench, run.kernel);
            table.row(std::iter::once(name).chain(ms).chain(rate));
        }
        table
    }

    /// `{"bench", "median_ms" (the first kernel's), the settings..., "runs": [{"kernel",
    /// "median_ms", "min_ms", "max_ms", "times_ms"}]}`.
    pub fn to_json(&self) -> Value {
        let runs: Vec<Value> = (self.runs.iter())
            .map(|r| {
                let (median, min, max) = r.spread();
                json!({"kernel": r.kernel, "median_ms": median, "min_ms": min, "max_ms": max, "times_ms": r.times_ms})
            })
            .collect();
        let mut out = self.settings.clone();
        out["bench"] = json!(self.bench);
        out["median_ms"] = runs.first().map_or(Value::Null, |r| r["median_ms"].clone());
        out["runs"] = json!(runs);
        out
    }
}

/// The simulator's steps per second and panorama time per room type.
#[derive(Debug, Clone, PartialEq)]
pub struct SimTimings {
    /// Frame size in pixels.
    pub size: usize,
    /// One timing per room type.
    pub rooms: Vec<RoomTiming>,
}

impl SimTimings {
    /// What `bench sim` prints: the steps timed and the table.
    pub fn summary(&self) -> String {
        let (steps, size) = (self.rooms.first().map_or(0, |t| t.steps), self.size);
        format!(
            "{steps} steps per room type, {size}x{size} RGB + depth + instance render each step, 1 thread\n{}",
            self.table()
        )
    }

    /// Steps per second over every room type.
    pub fn steps_per_s(&self) -> f64 {
        let steps: usize = self.rooms.iter().map(|t| t.steps).sum();
        steps as f64 / self.rooms.iter().map(|t| t.seconds).sum::<f64>()
    }

    /// The median of the room types' panorama times.
    pub fn panorama_ms(&self) -> f64 {
        let mut panoramas: Vec<f64> = self.rooms.iter().map(|t| t.panorama_ms).collect();
        panoramas.sort_by(f64::total_cmp);
        panoramas
            .get(panoramas.len() / 2)
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// One row per room type and one for all.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&["room", "steps/s", "panorama ms (median)"]);
        let rows = self
            .rooms
            .iter()
            .map(|t| (format!("{:?}", t.room), t.steps_per_s, t.panorama_ms));
        for (room, rate, panorama) in
            rows.chain([("all".into(), self.steps_per_s(), self.panorama_ms())])
        {
            table.row([room, format!("{rate:.0}"), format!("{panorama:.2}")]);
        }
        table
    }

    /// `{"bench": "sim", "steps_per_s", "panorama_ms", "size", "per_room": {room: {...}}}`.
    pub fn to_json(&self) -> Value {
        let per_room: serde_json::Map<String, Value> = (self.rooms.iter())
            .map(|t| {
                let figures = json!({"steps_per_s": t.steps_per_s, "panorama_ms": t.panorama_ms});
                (format!("{:?}", t.room), figures)
            })
            .collect();
        json!({"bench": "sim", "steps_per_s": self.steps_per_s(), "panorama_ms": self.panorama_ms(), "size": self.size, "per_room": per_room})
    }
}

/// Resident memory with 0, 1, ... policies loaded, and what each added, in GB.
pub fn policies_table(b: &PolicyBench) -> Table {
    let gb = |bytes: f64| format!("{:.3}", bytes / 1e9);
    let mut table = Table::new(&["policies loaded", "resident GB", "added GB"]);
    let first = b.resident.first().copied().unwrap_or(0) as f64;
    for (n, &r) in b.resident.iter().enumerate() {
        table.row([n.to_string(), gb(r as f64), gb(r as f64 - first)]);
    }
    table
}

/// What `bench policies` prints, run on `threads` threads: the policy's size, the memory
/// table, what each policy adds and the step time.
pub fn policies_summary(b: &PolicyBench, threads: usize) -> String {
    let gb = |bytes: f64| format!("{:.3}", bytes / 1e9);
    format!(
        "{}: {} parameters per policy ({} GB of f32 weights), a 2,000-word vocabulary; {threads} threads\n{}{} GB more per policy; one policy step {:.2} ms (median of {})\n",
        b.preset,
        b.parameters,
        gb(b.weight_bytes as f64),
        policies_table(b),
        gb(b.resident_per_policy()),
        b.median_step_ms(),
        b.step_ms.len()
    )
}

/// The policies' benchmark as JSON, with the threads it ran on.
pub fn policies_json(b: &PolicyBench, threads: usize) -> Value {
    json!({"bench": "policies", "preset": b.preset, "parameters": b.parameters, "resident_bytes": b.resident, "resident_per_policy_bytes": b.resident_per_policy(), "median_step_ms": b.median_step_ms(), "step_ms": b.step_ms, "threads": threads})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(texts: Option<usize>, times_ms: &[f64], row: &[&str]) {
        let runs = vec![KernelTimes {
            kernel: "fused".into(),
            times_ms: times_ms.to_vec(),
        }];
        let bench = StepTimings {
            bench: "pcc-step".into(),
            heading: String::new(),
            settings: json!({"batch": 64}),
            texts,
            runs,
        };
        assert_eq!(
            bench.table().rows,
            vec![row.iter().map(|c| c.to_string()).collect::<Vec<_>>()]
        );
        let json = bench.to_json();
        assert_eq!(json["median_ms"], json["runs"][0]["median_ms"]);
        assert_eq!(
            (json["bench"].as_str(), json["batch"].as_u64()),
            (Some("pcc-step"), Some(64))
        );
    }

    #[test]
    fn a_row_holds_the_median_the_fastest_and_the_slowest_step() {
        check(
            None,
            &[10.0, 20.0, 40.0],
            &["pcc-step (fused)", "20.0", "10.0", "40.0"],
        );
    }

    #[test]
    fn texts_per_second_come_from_the_median() {
        check(
            Some(64),
            &[100.0, 200.0, 400.0],
            &["pcc-step (fused)", "200.0", "100.0", "400.0", "320"],
        );
    }
}
