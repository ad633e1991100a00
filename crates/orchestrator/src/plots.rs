//! The evaluation's pictures (SVG): SR per task type against the paper's Table 5, and SR
//! against the expert's path length.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::eval::PAPER_TABLE5;
use crate::record::EpisodeRecord;
use crate::{EvalReport, OrchestratorError};

/// The file of the per-task-type chart in an evaluation folder.
pub const TASK_TYPE_PLOT: &str = "sr-per-task-type.svg";
/// The file of the path-length chart.
pub const LENGTH_PLOT: &str = "sr-by-expert-length.svg";

fn plotting<E: std::fmt::Display>(e: E) -> String {
    format!("drawing the evaluation's charts: {e}")
}

/// Short names of ALFRED's task types for the chart's axis.
fn short(task: &str) -> &str {
    match task {
        "pick_and_place_simple" => "Pick&Place",
        "pick_two_obj_and_place" => "Pick Two",
        "look_at_obj_in_light" => "Examine",
        "pick_clean_then_place_in_recep" => "Clean",
        "pick_heat_then_place_in_recep" => "Heat",
        "pick_cool_then_place_in_recep" => "Cool",
        "pick_and_place_with_movable_recep" => "Stack",
        other => other,
    }
}

/// Bars of hacr's SR (blue) and the paper's seen SR (grey) per task type.
pub fn task_type_svg(report: &EvalReport) -> Result<String, String> {
    let tasks: Vec<(&str, f64, Option<f64>)> = report
        .per_task_type
        .iter()
        .map(|(t, f)| {
            let paper = PAPER_TABLE5
                .iter()
                .find(|(p, _, _)| p.alfred_name() == t)
                .map(|(_, seen, _)| *seen);
            (t.as_str(), 100.0 * f.sr, paper)
        })
        .collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plotting)?;
        let n = tasks.len().max(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "SR per task type: hacr (blue, {} episodes) against the paper's seen SR (grey)",
                    report.overall.episodes
                ),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..n as f64, 0f64..100f64)
            .map_err(plotting)?;
        let names: Vec<String> = tasks.iter().map(|t| short(t.0).to_string()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - i as f64 - 0.5).abs() < 1e-6 {
                    names.get(i).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .y_desc("SR (%)")
            .draw()
            .map_err(plotting)?;
        for (i, (_, sr, paper)) in tasks.iter().enumerate() {
            let x = i as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x + 0.12, 0.0), (x + 0.48, *sr)],
                    BLUE.filled(),
                )))
                .map_err(plotting)?;
            if let Some(p) = paper {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x + 0.52, 0.0), (x + 0.88, *p)],
                        RGBColor(160, 160, 160).filled(),
                    )))
                    .map_err(plotting)?;
            }
        }
        root.present().map_err(plotting)?;
    }
    Ok(svg)
}

/// SR of the episodes in bins of the expert's path length (`L*`, 20 actions wide), with the
/// episodes per bin in the labels.
pub fn length_svg(records: &[EpisodeRecord]) -> Result<String, String> {
    const WIDTH: usize = 20;
    let top = records.iter().map(|r| r.expert_steps).max().unwrap_or(0);
    let bins = top / WIDTH + 1;
    let mut count = vec![0usize; bins];
    let mut wins = vec![0usize; bins];
    for r in records {
        let b = r.expert_steps / WIDTH;
        count[b] += 1;
        wins[b] += usize::from(r.success());
    }
    let points: Vec<(f64, f64)> = (0..bins)
        .filter(|&b| count[b] > 0)
        .map(|b| {
            (
                (b * WIDTH + WIDTH / 2) as f64,
                100.0 * wins[b] as f64 / count[b] as f64,
            )
        })
        .collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (760, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plotting)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "SR against the expert's path length (bins of 20 actions)",
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..(bins * WIDTH) as f64, 0f64..100f64)
            .map_err(plotting)?;
        chart
            .configure_mesh()
            .x_desc("expert actions (L*)")
            .y_desc("SR (%)")
            .draw()
            .map_err(plotting)?;
        chart
            .draw_series(LineSeries::new(points.clone(), &BLUE))
            .map_err(plotting)?;
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, BLUE.filled())))
            .map_err(plotting)?;
        let labels = (0..bins).filter(|&b| count[b] > 0).map(|b| {
            let x = (b * WIDTH + WIDTH / 2) as f64;
            let y = 100.0 * wins[b] as f64 / count[b] as f64;
            Text::new(
                format!("{}", count[b]),
                (x, (y + 4.0).min(97.0)),
                ("sans-serif", 11),
            )
        });
        chart.draw_series(labels).map_err(plotting)?;
        root.present().map_err(plotting)?;
    }
    Ok(svg)
}

/// Writes both charts into `dir` (each to a temporary name, then renamed) and returns their
/// paths.
pub fn write_plots(
    dir: &Path,
    report: &EvalReport,
    records: &[EpisodeRecord],
) -> Result<Vec<PathBuf>, OrchestratorError> {
    let charts = [
        (TASK_TYPE_PLOT, task_type_svg(report)),
        (LENGTH_PLOT, length_svg(records)),
    ];
    let mut paths = Vec::new();
    for (name, svg) in charts {
        let path = dir.join(name);
        let failed = |message: String| OrchestratorError::Episodes {
            path: path.clone(),
            message,
        };
        let svg = svg.map_err(failed)?;
        let tmp = path.with_extension("svg.tmp");
        std::fs::write(&tmp, svg).map_err(|e| failed(e.to_string()))?;
        std::fs::rename(&tmp, &path).map_err(|e| failed(e.to_string()))?;
        paths.push(path);
    }
    Ok(paths)
}
