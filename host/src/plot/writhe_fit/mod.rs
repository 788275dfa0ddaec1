//! How closely the robot's writhe matrices follow their targets: for every IK solve
//! of a mapping, per finger, the target and achieved total writhe, the contact feature of the
//! target and achieved matrices against the round trip's threshold band, the relative residual
//! coloured by how the solve ended, and per primitive the major finger's target and achieved
//! matrix at its last solve.
//!
//! The figure is drawn from a [`WritheFitSeries`], a plain table built from a
//! [`Trajectory`] by [`WritheFitSeries::from_trajectory`], so what is plotted can be checked
//! without reading SVG.
//!
//! # The order of the solves
//!
//! The x axis numbers the solves as the mapping reports them: the first posture's solve (0),
//! then each primitive's [`PrimitiveMapping::steps`](crate::mapping::path::PrimitiveMapping)
//! in order. That is the order solved, except that a crossover's or an attaching's final
//! posture is solved before its backward half but reported after it, so every primitive's
//! last solve is the one aimed at its final state (a detaching's last forward step targets
//! the final state too). The heatmaps therefore show what each primitive ends in.
//!
//! # Why the contact feature and not only the residual
//!
//! The residual `|t_d - t(r)| / |t_d|` says how far the matrices are apart as vectors, not
//! whether recognition would read the robot's matrix as the same grasp state. The contact
//! feature `sigma_f / n1 / |w|` is what recognition thresholds, so the middle panel shows
//! where a target and its achieved matrix fall against the band the round trip uses
//! ([`crate::hand::contact::contact_thresholds`]): a peak
//! target below the low line whose achieved feature sits above the high line is a contact the
//! round trip will read as apart.
//!
//! [`Trajectory`]: crate::mapping::Trajectory

use super::{boxed, draw_error, finger_colour, primitive_colour, Area, DrawResult, PlotError};
use plotters::prelude::*;
use regrasp_core::taxonomy::Finger;
use std::path::Path;

mod heatmaps;
mod panels;
mod series;

pub use heatmaps::shared_scale;
pub use series::{FingerFit, LayoutError, PrimitiveSpan, SolvePoint, SolveStatus, WritheFitSeries};

use heatmaps::draw_heatmaps;
use panels::{draw_features, draw_residuals, draw_totals};

/// Primitives per row of the heatmap strip (two matrices each).
const PAIRS_PER_ROW: usize = 3;
/// Width of the figure, pixels.
const WIDTH: u32 = 1400;
/// Fill of the threshold band between `low` and `high`.
const BAND_FILL: RGBColor = RGBColor(200, 200, 200);
/// The mark of a solve that misses a feature goal.
const MISSED: RGBColor = RGBColor(200, 0, 0);
/// Width of the legend column right of each solve panel, pixels.
const LEGEND_WIDTH: u32 = 190;

/// Height of one row of heatmap pairs: square cells across a panel's width (the matrices are
/// wider than tall, `n2 > n1` usually), plus captions and tick labels.
fn heat_row_height(n1: usize, n2: usize) -> u32 {
    let panel = f64::from(WIDTH) / (2 * PAIRS_PER_ROW) as f64;
    let plot_width = panel - 2.0 * 4.0 - 22.0;
    let cells = plot_width * n1.max(1) as f64 / n2.max(1) as f64;
    ((cells + 70.0).round() as u32).clamp(140, 380)
}

/// Writes the figure to `path` (SVG): total writhe, contact feature with the threshold band
/// `[low, high]` (recognition's thresholds as the round trip scales them for the hand), the
/// relative residual by IK status, and a strip of heatmaps, two per primitive.
pub fn writhe_fit(
    path: &Path,
    series: &WritheFitSeries,
    low: f64,
    high: f64,
) -> Result<(), PlotError> {
    let heat_rows = series.primitives.len().div_ceil(PAIRS_PER_ROW).max(1) as u32;
    let row = heat_row_height(series.finger_segments, series.pen_segments);
    let height = 40 + 340 + 340 + 260 + 26 + row * heat_rows;
    let root = SVGBackend::new(path, (WIDTH, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let (title, body) = root.split_vertically(40);
    title
        .titled(
            &format!(
                "target versus achieved writhe over the mapping's {} IK solves ({} x {} cells \
                 per finger); shaded: the primitives",
                series.solves.len(),
                series.finger_segments,
                series.pen_segments
            ),
            ("sans-serif", 17),
        )
        .map_err(|e| draw_error(path, e))?;
    let (totals, rest) = body.split_vertically(340);
    let (features, rest) = rest.split_vertically(340);
    let (residuals, heat) = rest.split_vertically(260);
    draw_totals(&totals, series).map_err(|e| draw_error(path, e))?;
    draw_features(&features, series, low, high).map_err(|e| draw_error(path, e))?;
    draw_residuals(&residuals, series).map_err(|e| draw_error(path, e))?;
    draw_heatmaps(&heat, series).map_err(|e| draw_error(path, e))?;
    root.present().map_err(|e| draw_error(path, e))
}

/// The x range of the solve panels: one unit per solve, centred on integers.
fn x_range(series: &WritheFitSeries) -> std::ops::Range<f64> {
    -0.5..series.solves.len().max(1) as f64 - 0.5
}

/// `"3. crossover index"`: the primitive's number in the task, its name and major finger.
pub fn primitive_label(p: &PrimitiveSpan) -> String {
    format!(
        "{}. {} {}",
        p.index + 1,
        p.primitive.name(),
        p.finger.name()
    )
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line(RGBColor),
    Dashed(RGBColor),
    Block(RGBColor),
    Cross(RGBColor),
    /// A continuation line of the entry above.
    Blank,
}

/// The legend in its own column beside the plot, so it never hides a curve.
fn draw_legend(area: &Area<'_>, entries: &[(String, Mark)]) -> DrawResult {
    let font = ("sans-serif", 14).into_font();
    for (k, (label, mark)) in entries.iter().enumerate() {
        let y = 50 + 22 * k as i32;
        match *mark {
            Mark::Line(c) => area
                .draw(&PathElement::new(vec![(8, y), (34, y)], c.stroke_width(2)))
                .map_err(boxed)?,
            Mark::Dashed(c) => {
                for (a, b) in [(8, 15), (19, 26), (30, 34)] {
                    area.draw(&PathElement::new(vec![(a, y), (b, y)], c.stroke_width(2)))
                        .map_err(boxed)?;
                }
            }
            Mark::Block(c) => area
                .draw(&Rectangle::new([(12, y - 6), (30, y + 6)], c.filled()))
                .map_err(boxed)?,
            Mark::Cross(c) => area
                .draw(&Cross::new((21, y), 4, c.stroke_width(2)))
                .map_err(boxed)?,
            Mark::Blank => {}
        }
        area.draw(&Text::new(label.clone(), (42, y - 7), font.clone()))
            .map_err(boxed)?;
    }
    Ok(())
}

/// Legend entries of the three fingers and the two line styles.
fn finger_legend() -> Vec<(String, Mark)> {
    let mut entries: Vec<(String, Mark)> = Finger::ALL
        .iter()
        .map(|&f| (f.name().to_string(), Mark::Line(finger_colour(f))))
        .collect();
    entries.push(("target".to_string(), Mark::Dashed(BLACK)));
    entries.push(("achieved".to_string(), Mark::Line(BLACK)));
    entries
}

/// Draws the primitives' shaded bands across `[y0, y1]` and, when `label_rows` is given,
/// their names at alternately the first and the second height (so that neighbours' labels
/// do not overlap).
fn shade_primitives<DB, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    series: &WritheFitSeries,
    (y0, y1): (f64, f64),
    label_rows: Option<[f64; 2]>,
) -> DrawResult
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    Y: Ranged<ValueType = f64>,
{
    for (i, p) in series.primitives.iter().enumerate() {
        if p.solve_count == 0 {
            continue;
        }
        let x0 = p.first_solve as f64 - 0.5;
        let x1 = (p.first_solve + p.solve_count) as f64 - 0.5;
        let colour = primitive_colour(p.primitive);
        let alpha = if i % 2 == 0 { 0.13 } else { 0.22 };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, y0), (x1, y1)],
                colour.mix(alpha).filled(),
            )))
            .map_err(|e| e.to_string())?;
        if let Some(rows) = label_rows {
            chart
                .draw_series(std::iter::once(Text::new(
                    primitive_label(p),
                    (x0 + 0.2, rows[i % 2]),
                    ("sans-serif", 14).into_font().color(&colour.mix(1.0)),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// A tick label with at most three significant digits and no trailing zeros.
fn short(v: f64) -> String {
    let s = if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
