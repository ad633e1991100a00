//! `cargo xtask replay`: ALFRED's recorded experts replayed in replica worlds.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use serde_json::json;

use anyhow::Context;

use crate::common::{bar, load_replicas, pct, print_table, resolve_data, set_threads, write_json};

/// Arguments of `replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// ALFRED root (`json_2.1.0/...`); default `ALFRED_ROOT`. Floor plans are rebuilt from every
    /// split found under it.
    #[arg(long)]
    alfred: Option<PathBuf>,
    /// Split whose trajectories are replayed.
    #[arg(long, default_value = "train")]
    split: String,
    /// Replay only the first N trajectories (sorted by key).
    #[arg(long)]
    limit: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Failures listed on screen (all of them go to the JSON file).
    #[arg(long, default_value_t = 15)]
    show: usize,
    /// Also write the report as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Per task type: episodes, goal-satisfied episodes, interactions, hits.
#[derive(Default, Clone, Copy)]
struct Tally {
    episodes: usize,
    satisfied: usize,
    interactions: usize,
    hits: usize,
}

impl Tally {
    fn add(&mut self, r: &hacr_sim::Replay) {
        self.episodes += 1;
        self.satisfied += usize::from(r.goal_satisfied());
        self.interactions += r.interactions;
        self.hits += r.hits;
    }

    fn rate(a: usize, b: usize) -> f64 {
        if b == 0 {
            0.0
        } else {
            a as f64 / b as f64
        }
    }
}

/// Runs `replay`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = set_threads(args.threads)?;
    let started = Instant::now();
    let data = resolve_data(args.alfred.as_deref(), false)?;
    let replicas = load_replicas(&data)?;
    let built_s = started.elapsed().as_secs_f64();
    let mut trajectories: Vec<_> = replicas
        .trajectories(&args.split)
        .with_context(|| format!("replaying {}", data.source))?
        .iter()
        .collect();
    if let Some(limit) = args.limit {
        trajectories.truncate(limit);
    }
    let progress = bar(
        trajectories.len() as u64,
        &format!("replaying {}", args.split),
    );
    let results: Vec<hacr_sim::Replay> = trajectories
        .par_iter()
        .map(|t| {
            let plan = replicas
                .plan(t.scene.scene_num)
                .expect("every loaded trajectory's floor plan is rebuilt");
            let (r, _) = hacr_sim::replay(plan, t);
            progress.inc(1);
            r
        })
        .collect();
    progress.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();

    let mut total = Tally::default();
    let mut per_type: BTreeMap<String, Tally> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for (t, r) in trajectories.iter().zip(&results) {
        total.add(r);
        let name = t.task_type.map_or("unknown", |k| k.alfred_name());
        per_type.entry(name.to_string()).or_default().add(r);
        for f in &r.failures {
            failures.push(json!({
                "task_id": t.task_id, "key": t.key, "step": f.step,
                "action": f.action.alfred_name(), "reason": f.reason,
            }));
            *reasons.entry(reason_kind(&f.reason)).or_default() += 1;
        }
        if !r.goal_satisfied() && r.failures.is_empty() {
            let goal = r.goal.map_or("no task type".to_string(), |g| {
                format!("{} of {} goal conditions", g.satisfied, g.total)
            });
            failures.push(json!({
                "task_id": t.task_id, "key": t.key, "step": t.low_actions.len(),
                "action": "end", "reason": format!("every step ran but only {goal} hold"),
            }));
            *reasons
                .entry("goal not met after a clean replay".into())
                .or_default() += 1;
        }
    }

    println!(
        "replay of {} ({}, {} episodes, {} floor plans from {} split(s), {threads} threads)",
        args.split,
        data.source,
        trajectories.len(),
        replicas.plan_count(),
        replicas.splits().count()
    );
    let mut rows: Vec<Vec<String>> = per_type
        .iter()
        .map(|(name, t)| {
            vec![
                name.clone(),
                t.episodes.to_string(),
                pct(Tally::rate(t.satisfied, t.episodes)),
                pct(Tally::rate(t.hits, t.interactions)),
            ]
        })
        .collect();
    rows.push(vec![
        "all".into(),
        total.episodes.to_string(),
        pct(Tally::rate(total.satisfied, total.episodes)),
        pct(Tally::rate(total.hits, total.interactions)),
    ]);
    print_table(
        &[
            "task type",
            "episodes",
            "goal satisfied",
            "interactions hit",
        ],
        &rows,
    );
    if !reasons.is_empty() {
        let mut by_count: Vec<_> = reasons.iter().collect();
        by_count.sort_by(|a, b| b.1.cmp(a.1));
        println!("\nfailed steps by reason:");
        print_table(
            &["reason", "steps"],
            &by_count
                .iter()
                .map(|(r, n)| vec![r.to_string(), n.to_string()])
                .collect::<Vec<_>>(),
        );
        println!("\nfirst {} failures:", args.show.min(failures.len()));
        for f in failures.iter().take(args.show) {
            println!(
                "  {} step {} {}: {}",
                f["key"].as_str().unwrap_or(""),
                f["step"],
                f["action"].as_str().unwrap_or(""),
                f["reason"].as_str().unwrap_or("")
            );
        }
    }
    println!(
        "\n{} interactions, {} hit; floor plans built in {built_s:.1} s (reading included); wall {wall_s:.1} s",
        total.interactions, total.hits
    );
    if let Some(path) = &args.json {
        let per_task_type: serde_json::Map<String, serde_json::Value> = per_type
            .iter()
            .map(|(name, t)| {
                (
                    name.clone(),
                    json!({
                        "episodes": t.episodes,
                        "goal_satisfied_rate": Tally::rate(t.satisfied, t.episodes),
                        "interactions": t.interactions,
                        "interaction_hit_rate": Tally::rate(t.hits, t.interactions),
                    }),
                )
            })
            .collect();
        write_json(
            path,
            &json!({
                "split": args.split,
                "episodes": total.episodes,
                "goal_satisfied_rate": Tally::rate(total.satisfied, total.episodes),
                "interactions": total.interactions,
                "interaction_hit_rate": Tally::rate(total.hits, total.interactions),
                "per_task_type": per_task_type,
                "failures": failures,
                "wall_s": wall_s,
            }),
        )?;
    }
    Ok(())
}

/// A failure reason without the object id, for counting.
fn reason_kind(reason: &str) -> String {
    reason
        .split_whitespace()
        .map(|w| if w.contains('|') { "<id>" } else { w })
        .collect::<Vec<_>>()
        .join(" ")
}
