//! Loss curves: the run's history as CSV (one row per record) and as a PNG with one panel
//! per phase, the training objective on the left axis and the validation loss on its own right
//! axis, both linear with labelled ticks (plotters labels a log axis only at powers of ten, and
//! a phase's losses span far less than a decade; validation moves by a few per cent, invisible
//! on the training objective's scale).
//! The training curve is the update's objective (the paper's loss, plus the relative-MSE term
//! when the profile weights one in); validation is always the paper's loss, so runs compare.

use std::path::Path;

use plotters::prelude::*;

use crate::checkpoint::{write_atomically, LossRecord};
use crate::error::{Result, TrainError};

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled DejaVu Sans as plotters' `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}")).unwrap_or_default()
}

/// The history as CSV text.
pub fn to_csv(history: &[LossRecord]) -> String {
    let mut s = String::from("phase,iteration,network,train_loss,validation_loss,validation_rmse,elapsed_seconds\n");
    for r in history {
        s += &format!(
            "{},{},{},{},{},{},{:.1}\n",
            r.phase,
            r.iteration,
            r.network,
            cell(r.train_loss),
            cell(r.validation_loss),
            cell(r.validation_rmse),
            r.elapsed_seconds
        );
    }
    s
}

/// Writes `losses.csv` and `losses.png` into `dir` (atomically).
pub fn write(dir: &Path, history: &[LossRecord]) -> Result<()> {
    write_atomically(&dir.join("losses.csv"), to_csv(history).as_bytes())?;
    plot(&dir.join("losses.png"), history)
}

/// The finite positive values' range, padded by a tenth of its width (a constant series gets ±5 %),
/// or `None` when there are none.
fn padded_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return None;
    }
    let pad = if hi > lo { (hi - lo) * 0.1 } else { hi * 0.05 };
    Some(((lo - pad).max(0.0), hi + pad))
}

/// Plots the history: one panel per phase (in order of first appearance).
pub fn plot(path: &Path, history: &[LossRecord]) -> Result<()> {
    register_font();
    let mut phases: Vec<&str> = Vec::new();
    for r in history {
        if !phases.contains(&r.phase.as_str()) {
            phases.push(&r.phase);
        }
    }
    if phases.is_empty() {
        return Ok(());
    }
    let cols = phases.len().min(3);
    let rows = phases.len().div_ceil(cols);
    let fail = |e: String| TrainError::Plot { path: path.into(), message: e };
    let draw = |tmp: &Path| {
        let root = BitMapBackend::new(tmp, (480 * cols as u32, 320 * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let panels = root.split_evenly((rows, cols));
        for (panel, phase) in panels.iter().zip(&phases) {
            let recs: Vec<&LossRecord> = history.iter().filter(|r| r.phase == *phase).collect();
            let val_range = padded_range(recs.iter().filter_map(|r| r.validation_loss));
            let Some((lo, hi)) = padded_range(recs.iter().filter_map(|r| r.train_loss)).or(val_range) else {
                continue;
            };
            // validation gets its own (right-hand) axis: it is the paper's loss on other views,
            // its changes are a few per cent of a training objective's scale and would be a flat
            // line on the left axis
            let (vlo, vhi) = val_range.unwrap_or((lo, hi));
            let xmax = recs.iter().map(|r| r.iteration).max().unwrap_or(1).max(1);
            let mut chart = ChartBuilder::on(panel)
                .caption(*phase, ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(60)
                .right_y_label_area_size(if val_range.is_some() { 64 } else { 0 })
                .build_cartesian_2d(0u64..xmax, lo..hi)
                .map_err(|e| fail(e.to_string()))?
                .set_secondary_coord(0u64..xmax, vlo..vhi);
            chart
                .configure_mesh()
                .x_desc("iteration")
                .y_desc("train objective (left)")
                .y_labels(8)
                .y_label_formatter(&|v| format!("{v:.3}"))
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(|e| fail(e.to_string()))?;
            if val_range.is_some() {
                chart
                    .configure_secondary_axes()
                    .y_desc("validation, paper's loss (right)")
                    .y_labels(8)
                    .y_label_formatter(&|v| format!("{v:.4}"))
                    .label_style(("sans-serif", 12))
                    .draw()
                    .map_err(|e| fail(e.to_string()))?;
            }
            let mut networks: Vec<&str> = Vec::new();
            for r in &recs {
                if !networks.contains(&r.network.as_str()) {
                    networks.push(&r.network);
                }
            }
            for (k, net) in networks.iter().enumerate() {
                let colour = Palette99::pick(2 * k).to_rgba();
                let train: Vec<(u64, f64)> = recs
                    .iter()
                    .filter(|r| r.network == *net)
                    .filter_map(|r| r.train_loss.map(|v| (r.iteration, v)))
                    .collect();
                let val: Vec<(u64, f64)> = recs
                    .iter()
                    .filter(|r| r.network == *net)
                    .filter_map(|r| r.validation_loss.map(|v| (r.iteration, v)))
                    .collect();
                let c2 = colour;
                chart
                    .draw_series(LineSeries::new(train, colour.stroke_width(1)))
                    .map_err(|e| fail(e.to_string()))?
                    .label(format!("{net} train objective (left)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c2.stroke_width(1)));
                if val.is_empty() {
                    continue;
                }
                let c3 = Palette99::pick(2 * k + 1).to_rgba();
                let c4 = c3;
                chart
                    .draw_secondary_series(LineSeries::new(val.clone(), c3.stroke_width(2)))
                    .map_err(|e| fail(e.to_string()))?
                    .label(format!("{net} validation, paper's loss (right)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c4.stroke_width(2)));
                chart
                    .draw_secondary_series(val.iter().map(|&p| Circle::new(p, 3, Palette99::pick(2 * k + 1).filled())))
                    .map_err(|e| fail(e.to_string()))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(|e| fail(e.to_string()))?;
        }
        root.present().map_err(|e| fail(e.to_string()))
    };
    dasr_io::write_atomically_with(path, draw, TrainError::from)
}

#[cfg(test)]
mod tests {
    use super::padded_range;

    #[test]
    fn padded_range_ignores_non_finite_and_pads_a_constant_series() {
        assert_eq!(padded_range([f64::NAN, -1.0, 0.0].into_iter()), None);
        let (lo, hi) = padded_range([2.0, f64::INFINITY, 2.0].into_iter()).unwrap();
        assert!(lo < 2.0 && hi > 2.0 && (hi - 2.0 - 0.1).abs() < 1e-12, "{lo} {hi}");
        let (lo, hi) = padded_range([1.0, 3.0].into_iter()).unwrap();
        assert!((lo - 0.8).abs() < 1e-12 && (hi - 3.2).abs() < 1e-12, "{lo} {hi}");
    }
}
