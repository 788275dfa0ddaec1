//! Figure 16 of the paper for a recognition: feature, total writhe, primitive timeline.

use super::{boxed, draw_error, finger_colour, primitive_colour, Area, DrawResult, PlotError};
use crate::recognize::Recognition;
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;
use regrasp_core::taxonomy::{Finger, WmType};
use std::path::Path;

/// Above this many frames a curve is drawn as the minimum and maximum of each of
/// [`BUCKETS`] buckets (what the eye sees at this width anyway), so an hour-long recording
/// makes a small file.
const MAX_POINTS: usize = 4000;
/// Buckets of a reduced curve.
const BUCKETS: usize = 1500;

/// `(frame, value)` points of a per-frame series, reduced to bucket extremes when long.
fn reduce(n: usize, value: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    if n <= MAX_POINTS {
        return (0..n).map(|k| (k as f64, value(k))).collect();
    }
    let mut out = Vec::with_capacity(2 * BUCKETS);
    for b in 0..BUCKETS {
        let (lo, hi) = (
            b * n / BUCKETS,
            ((b + 1) * n / BUCKETS).max(b * n / BUCKETS + 1),
        );
        let (mut kmin, mut kmax) = (lo, lo);
        for k in lo..hi.min(n) {
            if value(k) < value(kmin) {
                kmin = k;
            }
            if value(k) > value(kmax) {
                kmax = k;
            }
        }
        let (a, b) = if kmin <= kmax {
            (kmin, kmax)
        } else {
            (kmax, kmin)
        };
        out.push((a as f64, value(a)));
        if b != a {
            out.push((b as f64, value(b)));
        }
    }
    out
}

/// Writes figure 16 (three stacked panels) to `path` as SVG.
pub fn figure16(path: &Path, rec: &Recognition) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, (1200, 1150)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let (top, rest) = root.split_vertically(430);
    let (middle, bottom) = rest.split_vertically(380);
    draw_feature(&top, rec).map_err(|e| draw_error(path, e))?;
    draw_writhe(&middle, rec).map_err(|e| draw_error(path, e))?;
    draw_timeline(&bottom, rec).map_err(|e| draw_error(path, e))?;
    root.present().map_err(|e| draw_error(path, e))
}

fn draw_feature(area: &Area<'_>, rec: &Recognition) -> DrawResult {
    let n = rec.trace.len();
    let th = &rec.report.thresholds;
    let finite: Vec<f64> = rec
        .trace
        .iter()
        .flat_map(|s| s.fingers.iter().map(|f| f64::from(f.feature)))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo = finite.iter().copied().fold(th.low, f64::min).max(1e-4) / 1.5;
    let hi = finite.iter().copied().fold(th.high, f64::max).min(1e4) * 1.5;
    let clamp = |v: f64| if v.is_finite() { v.clamp(lo, hi) } else { hi };
    let mut chart = ChartBuilder::on(area)
        .caption(
            "(a) contact feature sigma_f / n1 / |w| per finger, thresholds, segment boundaries",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(n.max(2) - 1) as f64, (lo..hi).log_scale())
        .map_err(boxed)?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("sigma_f / n1 / |w|")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(boxed)?;
    // Segment boundaries first, underneath the curves.
    for finger in Finger::ALL {
        let colour = finger_colour(finger);
        for seg in rec.report.fingers.get(finger).segments.iter().skip(1) {
            let x = seg.start as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    colour.mix(0.45).stroke_width(1),
                )))
                .map_err(boxed)?;
        }
    }
    for (value, name, colour) in [
        (th.high, "high threshold", RGBColor(80, 80, 80)),
        (th.low, "low threshold", RGBColor(150, 150, 150)),
    ] {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, value), ((n.max(2) - 1) as f64, value)],
                8,
                5,
                colour.stroke_width(2),
            ))
            .map_err(boxed)?
            .label(format!("{name} {value:.3}"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    for finger in Finger::ALL {
        let i = finger.index();
        let colour = finger_colour(finger);
        let points = reduce(n, |k| {
            clamp(
                rec.trace
                    .get(k)
                    .map(|s| f64::from(s.fingers[i].feature))
                    .unwrap_or(f64::NAN),
            )
        });
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(boxed)?
            .label(finger.name())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(boxed)?;
    Ok(())
}

fn draw_writhe(area: &Area<'_>, rec: &Recognition) -> DrawResult {
    let n = rec.trace.len();
    let m = rec
        .trace
        .iter()
        .flat_map(|s| s.fingers.iter().map(|f| f64::from(f.w).abs()))
        .filter(|v| v.is_finite())
        .fold(0.05, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "(b) total writhe w per finger (sign: side of the pen)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..(n.max(2) - 1) as f64, -m..m)
        .map_err(boxed)?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("w")
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(boxed)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), ((n.max(2) - 1) as f64, 0.0)],
            BLACK.mix(0.5).stroke_width(1),
        )))
        .map_err(boxed)?;
    for finger in Finger::ALL {
        let i = finger.index();
        let colour = finger_colour(finger);
        for &c in &rec.report.fingers.get(finger).sign_changes {
            let x = c as f64;
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x, -m), (x, m)],
                    4,
                    4,
                    colour.mix(0.6).stroke_width(1),
                ))
                .map_err(boxed)?;
        }
        let points = reduce(n, |k| {
            rec.trace
                .get(k)
                .map(|s| f64::from(s.fingers[i].w))
                .unwrap_or(0.0)
        });
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))
            .map_err(boxed)?
            .label(finger.name())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(boxed)?;
    Ok(())
}

fn draw_timeline(area: &Area<'_>, rec: &Recognition) -> DrawResult {
    let n = rec.trace.len();
    let xmax = (n.max(2) - 1) as f64;
    // Rows: thumb on top (y = 2.5), index (1.5), middle (0.5).
    let row = |f: Finger| 2.5 - f.index() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "(c) task primitives (bars) over contact periods (grey: peak-wm)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xmax, 0f64..3f64)
        .map_err(boxed)?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .disable_y_mesh()
        .disable_y_axis()
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(boxed)?;
    let name_font = ("sans-serif", 15).into_font();
    for finger in Finger::ALL {
        chart
            .draw_series(std::iter::once(Text::new(
                finger.name(),
                (0.0, row(finger) + 0.45),
                name_font.clone().color(&finger_colour(finger)),
            )))
            .map_err(boxed)?;
    }
    for finger in Finger::ALL {
        let y = row(finger);
        let peaks = rec
            .report
            .fingers
            .get(finger)
            .segments
            .iter()
            .filter(|s| s.kind == WmType::Peak)
            .map(|s| {
                Rectangle::new(
                    [(s.start as f64, y - 0.08), (s.end as f64 + 1.0, y + 0.08)],
                    RGBColor(190, 190, 190).filled(),
                )
            });
        chart.draw_series(peaks).map_err(boxed)?;
    }
    let font = ("sans-serif", 13).into_font();
    for (i, p) in rec.report.primitives.iter().enumerate() {
        let y = row(p.finger);
        // Alternate bars slightly up and down so that shared end frames stay readable.
        let dy = if i % 2 == 0 { 0.12 } else { -0.12 };
        let colour = primitive_colour(p.primitive);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (p.start as f64, y + dy - 0.1),
                    (p.end as f64 + 1.0, y + dy + 0.1),
                ],
                colour.mix(0.85).filled(),
            )))
            .map_err(boxed)?;
        let label = format!("{} {}-{}", p.primitive.name(), p.start, p.end);
        let ty = if dy > 0.0 {
            y + dy + 0.32
        } else {
            y + dy - 0.14
        };
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (p.start as f64, ty),
                font.clone().color(&colour.mix(1.0)),
            )))
            .map_err(boxed)?;
    }
    for u in &rec.report.unrecognised {
        let y = row(u.finger);
        chart
            .draw_series(std::iter::once(Cross::new(
                (u.event as f64, y),
                6,
                BLACK.stroke_width(2),
            )))
            .map_err(boxed)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduced_long_curves_keep_every_buckets_extremes_in_frame_order() {
        let n = 100_000;
        let f = |k: usize| ((k as f64) * 0.001).sin() + if k == 54_321 { 5.0 } else { 0.0 };
        let r = reduce(n, f);
        assert!(r.len() <= 2 * BUCKETS);
        assert!(r.windows(2).all(|w| w[0].0 < w[1].0));
        let max = r.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(max, f(54_321));
        let min = r.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let true_min = (0..n).map(f).fold(f64::INFINITY, f64::min);
        assert_eq!(min, true_min);
        // Short curves are drawn as they are.
        assert_eq!(reduce(10, |k| k as f64).len(), 10);
    }
}
