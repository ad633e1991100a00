//! The paper's ablations (hacr-model.md §15) on procedural episodes: per seed, the full agent
//! is trained as the quickstart trains it; each variant is made from it, either by another
//! inference configuration on the same levels or by one level retrained with other options
//! (kept in its own folder, so a rerun reuses it); every agent is scored closed-loop, and each
//! row gives the mean and standard deviation over the seeds beside the paper's figure and the
//! direction the paper expects. Masks are the simulator's instances under ALFRED's choice rule
//! (`--masker oracle`), so no masker is trained and the rows compare the levels above it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;

use hacr_alfred::Reading;
use hacr_episodes::nav_jobs::MasterTraining;
use hacr_episodes::policy_jobs::{EncoderRecord, SubgoalTraining};
use hacr_episodes::Progress;
use hacr_interaction_policies::PolicyKind;
use hacr_master_policy::{ObjectSource, Views};
use hacr_types::Table;

use crate::quickstart::{
    evaluate_agent, master_training, policy_training, quickstart_agent, train_agent,
    train_flat_level, train_master_level, train_policy_level,
};
use crate::QuickstartConfig;
use hacr_orchestrator::{AgentConfig, EvalOutcome, LevelRuns, OrchestratorError, Preset};

/// What the paper expects of a variant against the full agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Expect {
    /// Below the full agent beyond one standard deviation.
    Lower,
    /// Not above the full agent beyond one standard deviation (an effect within noise).
    NotHigher,
    /// Within one standard deviation of the full agent (a flat curve).
    Level,
    /// No claim: shown for reference.
    Reference,
}

/// How a variant differs from the full agent.
#[derive(Debug, Clone, Copy)]
pub enum Change {
    /// The full agent itself.
    Full,
    /// The same levels, another inference configuration.
    Inference(fn(&mut AgentConfig)),
    /// The master retrained with other options, and the agent's configuration edited to
    /// match it.
    Master {
        /// The change to the full agent's master training.
        edit: fn(&mut MasterTraining),
        /// The change to the agent's configuration.
        agent: fn(&mut AgentConfig),
    },
    /// The interaction policies retrained with other options (`shared`: one policy for all
    /// seven types).
    Policies {
        /// Whether the retrained run holds one shared policy.
        shared: bool,
        /// The change to the full agent's policy training.
        edit: fn(&mut SubgoalTraining),
    },
    /// The flat baseline: one policy over every low action, trained on whole expert episodes
    /// ([`train_flat_level`]), instead of the hierarchy.
    Flat,
    /// Another language input (hacr-model.md §4, Tables 4 and 8): the master retrained
    /// reading `reading` (and no object with `no_object`, evaluated with the gate open), and
    /// the policies retrained with it when it changes what they read. The PCC and the OEM
    /// keep reading the instructions.
    Language {
        /// What the master and the policies read.
        reading: Reading,
        /// Whether the master also reads no object (the OEM's object comes from language).
        no_object: bool,
    },
    /// No vision: the master and the policies retrained and run on all-zero features
    /// (`EncoderRecord::Blank`), obstruction evasion (which reads the features) off; the
    /// masker still sees, as the gate and the masks need it.
    NoVision,
}

/// One row of the ablation table.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    /// Its name (also its folder under each seed's run).
    pub name: &'static str,
    /// What it changes, in words.
    pub what: &'static str,
    /// The paper's figure (seen / unseen SR) and where it is.
    pub paper: &'static str,
    /// The direction the paper expects.
    pub expect: Expect,
    /// How it is made.
    pub change: Change,
}

/// The paper's ablations that the project can build, in the order of its tables.
pub fn variants() -> Vec<Variant> {
    let mut rows = structure_variants();
    rows.extend(input_variants());
    rows.extend(inference_variants());
    rows
}

/// The full agent and the rows that change its structure (Tables 2 and 3).
fn structure_variants() -> Vec<Variant> {
    vec![
        Variant {
            name: "full",
            what: "the full agent (paper preset, LEM W = 10)",
            paper: "45.96 / 19.96 (Table 1)",
            expect: Expect::Reference,
            change: Change::Full,
        },
        Variant {
            name: "no-oem",
            what: "no object encoding: the master reads no object, the gate lets every MANIPULATE through",
            paper: "36.93 / 12.14 (Table 2a)",
            expect: Expect::Lower,
            change: Change::Master {
                edit: |m| m.train.object_source = ObjectSource::Blank,
                agent: |c| c.no_oem = true,
            },
        },
        Variant {
            name: "flat",
            what: "one policy over navigation and interaction, all instructions concatenated",
            paper: "41.96 / 13.35 (Table 2b)",
            expect: Expect::Lower,
            change: Change::Flat,
        },
        Variant {
            name: "shared-policy",
            what: "one interaction policy for all seven types",
            paper: "44.93 / 18.64 (Table 2c)",
            expect: Expect::Lower,
            change: Change::Policies {
                shared: true,
                edit: |t| t.kinds = vec![PolicyKind::Shared],
            },
        },
        Variant {
            name: "unified-stream",
            what: "the policies' action and mask from one stream (no factorisation)",
            paper: "27.15 / 11.11 (Table 3b)",
            expect: Expect::Lower,
            change: Change::Policies {
                shared: false,
                edit: |t| t.preset = hacr_interaction_policies::Preset::McrParity,
            },
        },
        Variant {
            name: "no-augmentation",
            what: "the policies trained without channel-shuffled copies",
            paper: "40.18 / 14.91 (Table 3a)",
            expect: Expect::Lower,
            // The policies' copies count the original frames.
            change: Change::Policies {
                shared: false,
                edit: |t| t.copies = 1,
            },
        },
    ]
}

/// The rows that change what the agent sees or reads (Tables 4 and 8).
fn input_variants() -> Vec<Variant> {
    vec![
        Variant {
            name: "ego-only",
            what: "the master sees the ego view only",
            paper: "30.48 / 12.42 (Table 4)",
            expect: Expect::Lower,
            change: Change::Master {
                edit: |m| m.views = Views::EgoOnly,
                agent: |_| {},
            },
        },
        Variant {
            name: "no-vision",
            what: "the master and the policies see nothing (all-zero features); the masker sees",
            paper: "0.61 / 0.24 (Table 4)",
            expect: Expect::Lower,
            change: Change::NoVision,
        },
        Variant {
            name: "no-language",
            what: "the master and the policies read one constant word, the master no object (the PCC still plans from the instructions)",
            paper: "3.65 / 1.21 (Table 4)",
            expect: Expect::Lower,
            change: Change::Language {
                reading: Reading::Blank,
                no_object: true,
            },
        },
        Variant {
            name: "goal-only",
            what: "the master and the policies read the goal sentence instead of the instructions (PCC and OEM read the instructions)",
            paper: "8.53 / 2.07 (Table 8)",
            expect: Expect::Lower,
            change: Change::Language {
                reading: Reading::GoalOnly,
                no_object: false,
            },
        },
        Variant {
            name: "single-nav-instruction",
            what: "the master reads each GotoLocation's instruction alone",
            paper: "12.19 / 3.04 (Table 4)",
            expect: Expect::Lower,
            change: Change::Language {
                reading: Reading::NavigationOnly,
                no_object: false,
            },
        },
        Variant {
            name: "strict-pair",
            what: "the master reads the paper's pair: the GotoLocation's instruction and the next one",
            paper: "- (§4: the code's rule equals it where navigation and interaction alternate)",
            expect: Expect::Level,
            change: Change::Language {
                reading: Reading::StrictPair,
                no_object: false,
            },
        },
        Variant {
            name: "no-lem",
            what: "no loop escape module",
            paper: "45.43 / 19.88 (Table 4)",
            expect: Expect::NotHigher,
            change: Change::Inference(|c| c.lem_window = None),
        },
    ]
}

/// The rows that change only how the trained agent runs: the loop escape windows (Fig. 5)
/// and the public code's rules.
fn inference_variants() -> Vec<Variant> {
    let mut rows = Vec::new();
    type Edit = fn(&mut AgentConfig);
    let windows: [(&'static str, Edit); 5] = [
        ("lem-w4", |c| c.lem_window = Some(4)),
        ("lem-w6", |c| c.lem_window = Some(6)),
        ("lem-w8", |c| c.lem_window = Some(8)),
        ("lem-w12", |c| c.lem_window = Some(12)),
        ("lem-w14", |c| c.lem_window = Some(14)),
    ];
    for (name, edit) in windows {
        rows.push(Variant {
            name,
            what: "loop escape window W (the full agent has 10)",
            paper: "flat curve, W = 10 best (Fig. 5)",
            expect: Expect::Level,
            change: Change::Inference(edit),
        });
    }
    rows.push(Variant {
        name: "mcr-parity",
        what: "the public code's inference rules (mcr_parity preset)",
        paper: "- (hacr-model.md §14)",
        expect: Expect::Reference,
        change: Change::Inference(|c| {
            let seed = c.seed;
            *c = AgentConfig::preset(Preset::McrParity);
            c.seed = seed;
        }),
    });
    rows
}

/// The paper's ablations the project cannot build yet, with the reason, listed in every report.
pub const NOT_BUILT: [(&str, &str); 1] = [(
    "oem-only, hierarchy-only (Table 2d, e)",
    "the flat policy reads no object (OEM only), and hacr-model.md does not say how hierarchy-only differs from the no-oem row",
)];

/// What an ablation run evaluates.
#[derive(Debug, Clone)]
pub struct AblationJob {
    /// The run folder: `RUN/seed-<s>/full` holds each seed's full agent and
    /// `RUN/seed-<s>/<variant>` each retrained level and each variant's episodes.
    pub run: PathBuf,
    /// The full agent's sizes (its seed is replaced by each of `seeds`).
    pub base: QuickstartConfig,
    /// The training seeds.
    pub seeds: Vec<u64>,
    /// The variants (the full agent among them).
    pub variants: Vec<Variant>,
}

impl AblationJob {
    /// The line an ablation run opens with: the variants, the seeds, the series and the folder.
    pub fn describe(&self) -> String {
        format!(
            "{} variants x {} seeds on procedural episodes (series {}, scored on {}); into {}",
            self.variants.len(),
            self.seeds.len(),
            self.base.series,
            self.base.eval_series(),
            self.run.display()
        )
    }
}

/// One variant under one seed.
#[derive(Debug, Clone, Serialize)]
pub struct SeedFigures {
    /// The seed.
    pub seed: u64,
    /// Success rate.
    pub sr: f64,
    /// Goal-condition rate.
    pub gc: f64,
    /// Loop detections per episode.
    pub loops_per_episode: f64,
    /// Episodes scored.
    pub episodes: usize,
}

/// One row: a variant's figures per seed and over them.
#[derive(Debug, Clone, Serialize)]
pub struct AblationRow {
    /// The variant's name.
    pub name: String,
    /// What it changes.
    pub what: String,
    /// The paper's figure.
    pub paper: String,
    /// The direction expected.
    pub expect: Expect,
    /// Per seed.
    pub seeds: Vec<SeedFigures>,
    /// Mean and standard deviation of SR over the seeds.
    pub sr: (f64, f64),
    /// Mean and standard deviation of GC.
    pub gc: (f64, f64),
    /// Mean loop detections per episode.
    pub loops_per_episode: f64,
    /// Whether the row keeps the paper's direction against the full agent (`None` for
    /// reference rows).
    pub agrees: Option<bool>,
}

/// What an ablation run found.
#[derive(Debug, Clone, Serialize)]
pub struct AblationReport {
    /// The full agent's sizes.
    pub base: QuickstartConfig,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The rows, the full agent first.
    pub rows: Vec<AblationRow>,
    /// The rows not built, with the reason.
    pub not_built: Vec<(String, String)>,
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len().max(1) as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = if xs.len() > 1 {
        xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// Whether a variant of mean `v` keeps `expect` against the full agent's mean and standard
/// deviation `full`: "beyond one std" uses the larger of the two rows' deviations.
pub fn agrees(expect: Expect, v: (f64, f64), full: (f64, f64)) -> Option<bool> {
    let spread = v.1.max(full.1);
    match expect {
        Expect::Lower => Some(v.0 < full.0 - spread),
        Expect::NotHigher => Some(v.0 <= full.0 + spread),
        Expect::Level => Some((v.0 - full.0).abs() <= spread),
        Expect::Reference => None,
    }
}

impl AblationReport {
    /// The human table: one row per variant, the paper's figure and direction beside, a mark
    /// on every row that disagrees.
    pub fn table(&self) -> Table {
        let mut table = Table::new(&[
            "variant",
            "SR mean",
            "SR std",
            "GC mean",
            "loops/episode",
            "paper (seen / unseen)",
            "expected",
            "agrees",
        ]);
        for r in &self.rows {
            table.row(vec![
                r.name.clone(),
                format!("{:.2}", 100.0 * r.sr.0),
                format!("{:.2}", 100.0 * r.sr.1),
                format!("{:.2}", 100.0 * r.gc.0),
                format!("{:.2}", r.loops_per_episode),
                r.paper.clone(),
                format!("{:?}", r.expect),
                match r.agrees {
                    Some(true) => "yes".into(),
                    Some(false) => "NO".into(),
                    None => "-".into(),
                },
            ]);
        }
        table
    }

    /// What `ablations` prints: the table, the rows that disagree with the paper, the
    /// ablations not built, and what the figures compare.
    pub fn summary(&self) -> String {
        let mut out = self.table().to_string();
        let disagree: Vec<&str> = self.disagreeing().iter().map(|r| r.name.as_str()).collect();
        if !disagree.is_empty() {
            out += &format!(
                "\nrows whose direction disagrees with the paper's: {}\n",
                disagree.join(", ")
            );
        }
        out += "\nnot built:\n";
        self.not_built
            .iter()
            .for_each(|(row, why)| out += &format!("  {row}: {why}\n"));
        out + "The simulator is not AI2-THOR and the rooms are procedural: compare directions, not values.\n"
    }

    /// The rows whose direction disagrees with the paper's.
    pub fn disagreeing(&self) -> Vec<&AblationRow> {
        self.rows
            .iter()
            .filter(|r| r.agrees == Some(false))
            .collect()
    }

    /// Everything as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "base": self.base,
            "seeds": self.seeds,
            "rows": self.rows,
            "not_built": self.not_built,
        })
    }
}

fn figures(seed: u64, outcome: &EvalOutcome) -> SeedFigures {
    let r = &outcome.report;
    SeedFigures {
        seed,
        sr: r.overall.sr,
        gc: r.overall.gc,
        loops_per_episode: r.per_episode.0,
        episodes: r.overall.episodes,
    }
}

/// The file under an ablation run that records the full agent's sizes.
pub const ABLATION_META_FILE: &str = "ablations.meta.json";

/// Records `base` in `run/file` on the first call and refuses another one later: the levels
/// and episodes a run reuses were made with it. The seed and the evaluation's workers, threads
/// and resume flag are not part of it.
pub(crate) fn check_base(
    run: &Path,
    base: &QuickstartConfig,
    file: &str,
) -> Result<(), OrchestratorError> {
    let key = |c: &QuickstartConfig| {
        json!(QuickstartConfig {
            seed: 0,
            workers: 0,
            threads: 0,
            resume: false,
            ..c.clone()
        })
    };
    let path = run.join(file);
    let wanted = key(base);
    let error = |message: String| OrchestratorError::Episodes {
        path: path.clone(),
        message,
    };
    if path.is_file() {
        let text = std::fs::read_to_string(&path).map_err(|e| error(e.to_string()))?;
        let held: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| error(e.to_string()))?;
        if held != wanted {
            return Err(error(format!(
                "the run was made with other sizes ({held}); give another --run, or the same sizes"
            )));
        }
        return Ok(());
    }
    std::fs::create_dir_all(run).map_err(|e| error(e.to_string()))?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, wanted.to_string())
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| error(e.to_string()))
}

/// Trains what variant `v` changes into `dir` (the rest comes from the full agent in `full`):
/// the levels the variant runs and its agent's configuration.
fn build_variant(
    v: &Variant,
    dir: &Path,
    full: &Path,
    config: &QuickstartConfig,
    encoder: &EncoderRecord,
    progress: &dyn Progress,
) -> Result<(LevelRuns, AgentConfig), OrchestratorError> {
    let dir = dir.to_path_buf();
    let mut agent = quickstart_agent(config);
    let mut runs = LevelRuns::all_in(full);
    match v.change {
        Change::Full => {}
        Change::Inference(edit) => edit(&mut agent),
        Change::Master {
            edit,
            agent: edit_agent,
        } => {
            let mut options = master_training(config, encoder.clone());
            edit(&mut options);
            edit_agent(&mut agent);
            train_master_level(&dir, config, &options, progress)?;
            runs.master = Some(dir.clone());
        }
        Change::Policies { shared, edit } => {
            let mut options = policy_training(config, encoder.clone());
            edit(&mut options);
            train_policy_level(&dir, config, &options, progress)?;
            runs.policies = Some(dir.clone());
            runs.shared_policy = shared;
        }
        Change::Language { reading, no_object } => {
            let mut master = master_training(config, encoder.clone());
            master.reading = reading;
            if no_object {
                master.train.object_source = ObjectSource::Blank;
                agent.no_oem = true;
            }
            train_master_level(&dir, config, &master, progress)?;
            runs.master = Some(dir.clone());
            if reading.changes_policies() {
                let mut policies = policy_training(config, encoder.clone());
                policies.reading = reading;
                train_policy_level(&dir, config, &policies, progress)?;
                runs.policies = Some(dir.clone());
            }
        }
        Change::NoVision => {
            let blank = EncoderRecord::Blank {
                channels: encoder.open()?.channels(),
            };
            let master = master_training(config, blank.clone());
            train_master_level(&dir, config, &master, progress)?;
            let policies = policy_training(config, blank);
            train_policy_level(&dir, config, &policies, progress)?;
            runs.master = Some(dir.clone());
            runs.policies = Some(dir.clone());
            agent.obstruction_threshold = None;
        }
        Change::Flat => {
            train_flat_level(&dir, config, encoder.clone(), progress)?;
            runs = LevelRuns {
                flat: Some(dir.clone()),
                ..LevelRuns::default()
            };
            agent.flat = true;
        }
    }
    Ok((runs, agent))
}

/// The table's rows: each variant's figures per seed, their mean and spread, and whether its
/// direction against the full agent agrees with the paper's.
fn ablation_rows(
    variants: &[Variant],
    per_variant: &BTreeMap<&str, Vec<SeedFigures>>,
) -> Vec<AblationRow> {
    let summary = |name: &str| {
        let seeds = per_variant.get(name).cloned().unwrap_or_default();
        let sr = mean_std(&seeds.iter().map(|s| s.sr).collect::<Vec<_>>());
        let gc = mean_std(&seeds.iter().map(|s| s.gc).collect::<Vec<_>>());
        let loops = mean_std(
            &seeds
                .iter()
                .map(|s| s.loops_per_episode)
                .collect::<Vec<_>>(),
        )
        .0;
        (seeds, sr, gc, loops)
    };
    let full_sr = summary("full").1;
    variants
        .iter()
        .map(|v| {
            let (seeds, sr, gc, loops) = summary(v.name);
            AblationRow {
                name: v.name.to_string(),
                what: v.what.to_string(),
                paper: v.paper.to_string(),
                expect: v.expect,
                seeds,
                sr,
                gc,
                loops_per_episode: loops,
                agrees: if matches!(v.change, Change::Full) {
                    None
                } else {
                    agrees(v.expect, sr, full_sr)
                },
            }
        })
        .collect()
}

/// Runs every variant of `job` under every seed: trains what is missing (a finished level is
/// reused), scores each agent (a finished evaluation is reused, a partial one resumed) and
/// gathers the rows.
pub fn run_ablations(
    job: &AblationJob,
    progress: &dyn Progress,
) -> Result<AblationReport, OrchestratorError> {
    check_base(&job.run, &job.base, ABLATION_META_FILE)?;
    let mut per_variant: BTreeMap<&str, Vec<SeedFigures>> = BTreeMap::new();
    for &seed in &job.seeds {
        let config = QuickstartConfig {
            seed,
            resume: true,
            masker_epochs: 0,
            ..job.base.clone()
        };
        let seed_dir = job.run.join(format!("seed-{seed}"));
        let full = seed_dir.join("full");
        train_agent(&full, &config, false, progress)?;
        let encoder = EncoderRecord::compact(&full)?;
        for v in &job.variants {
            let dir = seed_dir.join(v.name);
            let (runs, agent) = build_variant(v, &dir, &full, &config, &encoder, progress)?;
            let (outcome, _) = evaluate_agent(
                &runs,
                None,
                &agent,
                &config,
                &dir.join("eval-procedural"),
                progress,
            )?;
            per_variant
                .entry(v.name)
                .or_default()
                .push(figures(seed, &outcome));
        }
    }
    let rows = ablation_rows(&job.variants, &per_variant);
    Ok(AblationReport {
        base: QuickstartConfig {
            masker_epochs: 0,
            ..job.base.clone()
        },
        seeds: job.seeds.clone(),
        rows,
        not_built: NOT_BUILT
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
    })
}

/// The variants named in `names` (all of them when empty; underscores read as hyphens, so
/// `mcr_parity` is `mcr-parity`), the full agent always first; an unknown name is an error
/// listing the known ones.
pub fn choose_variants(names: &[String]) -> Result<Vec<Variant>, OrchestratorError> {
    let all = variants();
    if names.is_empty() {
        return Ok(all);
    }
    let mut chosen = vec![all[0]];
    for name in names {
        let name = name.replace('_', "-");
        let v = all.iter().find(|v| v.name == name).ok_or_else(|| {
            let known: Vec<&str> = all.iter().map(|v| v.name).collect();
            OrchestratorError::Config(format!(
                "unknown variant {name:?}: give some of {}",
                known.join(", ")
            ))
        })?;
        if v.name != "full" {
            chosen.push(*v);
        }
    }
    Ok(chosen)
}

/// The folder of one variant under one seed.
pub fn variant_dir(run: &Path, seed: u64, name: &str) -> PathBuf {
    run.join(format!("seed-{seed}")).join(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_are_chosen_by_name_after_the_full_agent() {
        let names = |list: &[&str]| {
            let list: Vec<String> = list.iter().map(|s| s.to_string()).collect();
            let chosen = choose_variants(&list).unwrap();
            chosen.iter().map(|v| v.name).collect::<Vec<_>>()
        };
        assert_eq!(
            names(&["mcr_parity", "no-lem"]),
            ["full", "mcr-parity", "no-lem"]
        );
        assert_eq!(names(&[]).len(), variants().len());
        let unknown = choose_variants(&["no-master".to_string()]).unwrap_err();
        assert!(unknown
            .to_string()
            .starts_with(r#"unknown variant "no-master": give some of full"#));
    }
}
