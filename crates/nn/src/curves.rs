//! Training curves of a component as an SVG chart: one line chart per figure its epochs record
//! (loss, accuracies, learning rate, speed), drawn from its `train_state.json` (a resumable
//! run) or [`EPOCHS_FILE`] (region classifiers trained before they resumed), with plotters' SVG
//! backend.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use crate::checkpoint::{write_atomic, TRAIN_STATE_FILE};
use crate::NnError;

/// The chart file written beside a component's epochs.
pub const CURVES_FILE: &str = "curves.svg";

/// The epochs of a region classifier trained before its training resumed (`{"epochs": [...]}`).
pub const EPOCHS_FILE: &str = "epochs.json";

/// The files a component's epochs are read from, the first found.
const EPOCH_SOURCES: [&str; 2] = [TRAIN_STATE_FILE, EPOCHS_FILE];

/// One recorded figure over the epochs: its field name and its value at each epoch, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The field's name in the epoch records.
    pub name: String,
    /// Its value at each epoch.
    pub values: Vec<f64>,
}

/// The file `dir`'s epochs are recorded in, if any.
fn epoch_source(dir: &Path) -> Option<PathBuf> {
    EPOCH_SOURCES
        .iter()
        .map(|f| dir.join(f))
        .find(|p| p.is_file())
}

/// `run` itself and the folders directly under it that record training epochs, in order: the
/// components [`write_curves`] can draw.
pub fn component_dirs(run: &Path) -> Result<Vec<PathBuf>, NnError> {
    let failed = |e: std::io::Error| NnError::Curves {
        path: run.to_path_buf(),
        message: format!("reading the run folder: {e}"),
    };
    let mut dirs = vec![run.to_path_buf()];
    for entry in std::fs::read_dir(run).map_err(failed)? {
        let path = entry.map_err(failed)?.path();
        if path.is_dir() {
            dirs.push(path);
        }
    }
    dirs.sort();
    dirs.retain(|d| epoch_source(d).is_some());
    Ok(dirs)
}

/// Draws the epochs recorded in `dir` (its `train_state.json`, else its `epochs.json`) into
/// `dir/curves.svg` (written to a temporary name, then renamed) and returns its path; `None`
/// when no epoch is recorded yet.
pub fn write_curves(dir: &Path) -> Result<Option<PathBuf>, NnError> {
    let state_path = epoch_source(dir).ok_or_else(|| NnError::Curves {
        path: dir.to_path_buf(),
        message: format!("records no epochs (no {TRAIN_STATE_FILE} or {EPOCHS_FILE})"),
    })?;
    let state: Value = crate::checkpoint::read_json(&state_path)?;
    let series = epoch_series(&state).map_err(|message| NnError::Curves {
        path: state_path.clone(),
        message,
    })?;
    if series.is_empty() {
        return Ok(None);
    }
    let title = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let path = dir.join(CURVES_FILE);
    let svg = curves_svg(&title, &series).map_err(|message| NnError::Curves {
        path: path.clone(),
        message,
    })?;
    write_atomic(&path, svg.as_bytes())?;
    Ok(Some(path))
}

/// Draws every component of `run` ([`component_dirs`]) with [`write_curves`] and returns the
/// charts written; a run none of whose components has finished an epoch is an error.
pub fn write_run_curves(run: &Path) -> Result<Vec<PathBuf>, NnError> {
    let mut written = Vec::new();
    for dir in component_dirs(run)? {
        written.extend(write_curves(&dir)?);
    }
    if written.is_empty() {
        return Err(NnError::Curves {
            path: run.to_path_buf(),
            message: format!(
                "no component records training epochs (no {TRAIN_STATE_FILE} or {EPOCHS_FILE} with epochs)"
            ),
        });
    }
    Ok(written)
}

/// The numeric fields of a train state's `epochs` records, by name (the first record's
/// fields), the epoch number left out (epochs are counted from 1 in the charts whatever the
/// component counts from). Every record must carry the same fields, each a number.
pub fn epoch_series(state: &Value) -> Result<Vec<Series>, String> {
    let epochs = state
        .get("epochs")
        .and_then(Value::as_array)
        .ok_or("field epochs: missing or not an array")?;
    let Some(first) = epochs.first() else {
        return Ok(Vec::new());
    };
    let names: Vec<String> = first
        .as_object()
        .ok_or("field epochs[0]: not an object")?
        .keys()
        .filter(|k| k.as_str() != "epoch")
        .cloned()
        .collect();
    names
        .into_iter()
        .map(|name| {
            let values = epochs
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    e.get(&name)
                        .and_then(Value::as_f64)
                        .ok_or_else(|| format!("field epochs[{i}].{name}: missing or not a number"))
                })
                .collect::<Result<Vec<f64>, String>>()?;
            Ok(Series { name, values })
        })
        .collect()
}

/// An SVG document with one line chart per series, three to a row.
pub fn curves_svg(title: &str, series: &[Series]) -> Result<String, String> {
    const PANEL: (u32, u32) = (360, 240);
    let columns = series.len().clamp(1, 3);
    let rows = series.len().div_ceil(columns).max(1);
    let size = (PANEL.0 * columns as u32, PANEL.1 * rows as u32 + 40);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plotting)?;
        let root = root
            .titled(&format!("{title}: training curves"), ("sans-serif", 22))
            .map_err(plotting)?;
        for (panel, s) in root.split_evenly((rows, columns)).iter().zip(series) {
            draw_series(panel, s)?;
        }
        root.present().map_err(plotting)?;
    }
    Ok(svg)
}

fn draw_series<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    s: &Series,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let n = s.values.len();
    let finite = s.values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    // A flat or empty series still gets a range to draw in.
    let (lo, hi) = if lo > hi {
        (0.0, 1.0)
    } else if lo == hi {
        (lo - 0.5 * lo.abs().max(1e-9), hi + 0.5 * hi.abs().max(1e-9))
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&s.name, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(1f64..(n.max(2)) as f64, lo..hi)
        .map_err(plotting)?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels(n.clamp(2, 10))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(plotting)?;
    let points = s
        .values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(i, &v)| ((i + 1) as f64, v));
    chart
        .draw_series(LineSeries::new(points.clone(), &BLUE))
        .map_err(plotting)?;
    chart
        .draw_series(points.map(|p| Circle::new(p, 3, BLUE.filled())))
        .map_err(plotting)?;
    Ok(())
}

fn plotting<E: std::error::Error>(e: E) -> String {
    format!("drawing the training curves: {e}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// How plotters' SVG backend writes a blue line series.
    const SERIES_LINE: &str = r##"<polyline fill="none" opacity="1" stroke="#0000FF""##;

    #[test]
    fn series_follow_the_first_records_fields_without_the_epoch() {
        let state = json!({"epochs": [
            {"epoch": 0, "loss": 2.0, "cell_accuracy": 0.5},
            {"epoch": 1, "loss": 1.5, "cell_accuracy": 0.625},
        ]});
        let series = epoch_series(&state).unwrap();
        let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["cell_accuracy", "loss"]);
        assert_eq!(series[1].values, [2.0, 1.5]);
    }

    #[test]
    fn a_record_without_a_number_is_named() {
        let state = json!({"epochs": [{"epoch": 0, "loss": 2.0}, {"epoch": 1, "loss": "x"}]});
        let err = format!("{:#}", epoch_series(&state).unwrap_err());
        assert!(err.contains("epochs[1].loss"), "{err}");
        let err = format!("{:#}", epoch_series(&json!({"train": {}})).unwrap_err());
        assert!(err.contains("field epochs"), "{err}");
    }

    #[test]
    fn the_chart_has_a_panel_per_series_and_is_written_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let state = json!({"epochs": [
            {"epoch": 1, "loss": 0.9, "train_accuracy": 0.6, "lr": 0.001},
            {"epoch": 2, "loss": 0.7, "train_accuracy": 0.7, "lr": 0.001},
            {"epoch": 3, "loss": 0.6, "train_accuracy": 0.75, "lr": 0.001},
        ]});
        std::fs::write(dir.path().join(TRAIN_STATE_FILE), state.to_string()).unwrap();
        let path = write_curves(dir.path()).unwrap().unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
        for name in ["loss", "train_accuracy", "lr", "training curves"] {
            assert!(svg.contains(name), "no {name} in the chart");
        }
        // One blue line per series, through a point per epoch.
        assert_eq!(svg.matches(SERIES_LINE).count(), 3);
        assert_eq!(svg.matches("<circle").count(), 9);
        assert!(!dir.path().join(format!("{CURVES_FILE}.tmp")).exists());
        // A state with no finished epoch draws nothing.
        std::fs::write(dir.path().join(TRAIN_STATE_FILE), r#"{"epochs": []}"#).unwrap();
        assert_eq!(write_curves(dir.path()).unwrap(), None);
    }

    #[test]
    fn a_component_that_does_not_resume_is_drawn_from_its_epochs_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = format!("{:#}", write_curves(dir.path()).unwrap_err());
        assert!(err.contains("records no epochs"), "{err}");
        let epochs = json!({"epochs": [{"epoch": 0, "loss": 1.0}, {"epoch": 1, "loss": 0.5}]});
        std::fs::write(dir.path().join(EPOCHS_FILE), epochs.to_string()).unwrap();
        let svg = std::fs::read_to_string(write_curves(dir.path()).unwrap().unwrap()).unwrap();
        assert_eq!(svg.matches(SERIES_LINE).count(), 1);
    }

    #[test]
    fn a_run_is_drawn_component_by_component() {
        let run = tempfile::tempdir().unwrap();
        let err = format!("{:#}", write_run_curves(run.path()).unwrap_err());
        assert!(
            err.contains("no component records training epochs"),
            "{err}"
        );
        let epochs = json!({"epochs": [{"epoch": 0, "loss": 1.0}]});
        for name in ["master", "pcc"] {
            std::fs::create_dir(run.path().join(name)).unwrap();
            let file = run.path().join(name).join(EPOCHS_FILE);
            std::fs::write(file, epochs.to_string()).unwrap();
        }
        std::fs::create_dir(run.path().join("notes")).unwrap();
        let written = write_run_curves(run.path()).unwrap();
        let expected: Vec<PathBuf> = ["master", "pcc"]
            .iter()
            .map(|name| run.path().join(name).join(CURVES_FILE))
            .collect();
        assert_eq!(written, expected);
    }
}
