//! Writhe-matrix heatmaps of one frame with the fitted Gaussian (the paper's figure 4).

use super::{draw_error, finger_colour, Area, PlotError};
use crate::recognize::{FingerMatrix, Recognition};
use plotters::prelude::*;
use regrasp_core::taxonomy::{Finger, WmType};
use std::path::Path;

/// At most this many heatmaps are drawn by default.
pub const MAX_DEFAULT_HEATMAPS: usize = 24;

/// The frames drawn when none are asked for: the first and last frame of every primitive's
/// range (the frames its skill parameters come from), in order, without repeats, at most
/// [`MAX_DEFAULT_HEATMAPS`] (spread evenly over the list when there are more). A recording
/// without primitives gets its first and last frame.
pub fn default_heatmap_frames(rec: &Recognition) -> Vec<usize> {
    let mut frames: Vec<usize> = rec
        .report
        .primitives
        .iter()
        .flat_map(|p| [p.start, p.end])
        .collect();
    if frames.is_empty() {
        frames = vec![0, rec.report.frames.saturating_sub(1)];
    }
    frames.sort_unstable();
    frames.dedup();
    if frames.len() > MAX_DEFAULT_HEATMAPS {
        let n = frames.len();
        frames = (0..MAX_DEFAULT_HEATMAPS)
            .map(|i| frames[i * (n - 1) / (MAX_DEFAULT_HEATMAPS - 1)])
            .collect();
        frames.dedup();
    }
    frames
}

/// Red for positive writhe, blue for negative, white at zero; `v` in `[-1, 1]` (also the
/// colours of the target-versus-achieved heatmaps, [`super::writhe_fit`]).
pub(crate) fn diverging(v: f64) -> RGBColor {
    let v = if v.is_finite() {
        v.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let mix =
        |a: u8, b: u8, t: f64| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    if v >= 0.0 {
        RGBColor(255, mix(255, 40, v), mix(255, 30, v))
    } else {
        RGBColor(mix(255, 30, -v), mix(255, 90, -v), 255)
    }
}

/// Writes the heatmaps of the three fingers at `frame` to `path` (SVG). `kinds` are the
/// recognised types of the three fingers at that frame (captions, span line).
pub fn heatmap(
    path: &Path,
    frame: usize,
    t: f64,
    matrices: &[FingerMatrix; 3],
    kinds: [Option<WmType>; 3],
) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, (1500, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
    let (title, body) = root.split_vertically(40);
    title
        .titled(
            &format!(
                "writhe matrices at frame {frame} (t = {t:.3} s): rows = finger segments (proximal at 0), \
                 columns = pen segments (tail at 0); contours: fitted Gaussian at 1/2 and 1/10 of its peak"
            ),
            ("sans-serif", 15),
        )
        .map_err(|e| draw_error(path, e))?;
    let panels = body.split_evenly((1, 3));
    for (m, (area, kind)) in matrices.iter().zip(panels.iter().zip(kinds)) {
        draw_panel(area, m, kind).map_err(|e| draw_error(path, e))?;
    }
    root.present().map_err(|e| draw_error(path, e))
}

fn draw_panel(
    area: &Area<'_>,
    m: &FingerMatrix,
    kind: Option<WmType>,
) -> Result<(), Box<dyn std::error::Error>> {
    let (rows, cols) = (m.rows as f64, m.cols as f64);
    let max_abs = m
        .data
        .iter()
        .map(|v| v.abs())
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let kind_name = match kind {
        Some(WmType::Peak) => "peak-wm",
        Some(WmType::Span) => "span-wm",
        None => "?",
    };
    let caption = format!(
        "{}: {kind_name}, w = {:+.3}, feature {:.3}",
        m.finger.name(),
        m.feature.w,
        m.feature.value
    );
    let mut chart = ChartBuilder::on(area)
        .caption(
            caption,
            ("sans-serif", 16)
                .into_font()
                .color(&finger_colour(m.finger)),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(35)
        .build_cartesian_2d(0f64..cols, 0f64..rows)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("pen segment")
        .y_desc("finger segment")
        .draw()?;
    let scale = if max_abs > 0.0 { 1.0 / max_abs } else { 0.0 };
    chart.draw_series(
        (0..m.rows)
            .flat_map(|i| (0..m.cols).map(move |j| (i, j)))
            .map(|(i, j)| {
                let v = m.get(i, j).unwrap_or(0.0) * scale;
                Rectangle::new(
                    [(j as f64, i as f64), (j as f64 + 1.0, i as f64 + 1.0)],
                    diverging(v).filled(),
                )
            }),
    )?;
    if let Some(g) = m.feature.gaussian() {
        // Level sets exp(-q) = level are ellipses at r sigma, r = sqrt(2 ln(1/level)).
        for (level, width) in [(0.5, 2), (0.1, 1)] {
            let r = (2.0 * f64::ln(1.0 / level)).sqrt();
            let (s, c) = g.theta.sin_cos();
            let points: Vec<(f64, f64)> = (0..=96)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / 96.0;
                    let (u, v) = (r * g.sigma_x * a.cos(), r * g.sigma_y * a.sin());
                    // Index space (x along the finger, y along the pen) to plot (pen, finger).
                    let x = g.mu_x + c * u - s * v;
                    let y = g.mu_y + s * u + c * v;
                    (y, x)
                })
                .collect();
            // Only the parts inside the matrix (the fit may extend past its edges).
            let inside =
                |&(x, y): &(f64, f64)| (0.0..=cols).contains(&x) && (0.0..=rows).contains(&y);
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for p in points {
                if inside(&p) {
                    if let Some(run) = runs.last_mut() {
                        run.push(p);
                    }
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            chart.draw_series(
                runs.into_iter()
                    .filter(|r| r.len() > 1)
                    .map(|r| PathElement::new(r, BLACK.mix(0.8).stroke_width(width))),
            )?;
        }
        chart.draw_series(std::iter::once(Cross::new(
            (g.mu_y, g.mu_x),
            5,
            BLACK.stroke_width(2),
        )))?;
        if kind == Some(WmType::Span) {
            // The span line of eq. 6-7: through the mean with slope tan(theta) in index space.
            let (s, c) = g.theta.sin_cos();
            if let Some((t0, t1)) = clip_line((g.mu_y, g.mu_x), (s, c), (cols, rows)) {
                chart.draw_series(DashedLineSeries::new(
                    [t0, t1].map(|t| (g.mu_y + s * t, g.mu_x + c * t)).to_vec(),
                    6,
                    4,
                    BLACK.stroke_width(2),
                ))?;
            }
        }
    }
    Ok(())
}

/// The parameter interval `[t0, t1]` over which `p + t d` lies inside `[0, w] x [0, h]`
/// (Liang-Barsky), `None` when the line misses the box.
fn clip_line(p: (f64, f64), d: (f64, f64), (w, h): (f64, f64)) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for (pi, di, hi) in [(p.0, d.0, w), (p.1, d.1, h)] {
        if di.abs() < 1e-12 {
            if pi < 0.0 || pi > hi {
                return None;
            }
        } else {
            let (a, b) = ((0.0 - pi) / di, (hi - pi) / di);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0.is_finite() && t1.is_finite() && t0 < t1).then_some((t0, t1))
}

/// Draws the heatmaps of the `wanted` frames, reading `frames` again from the start (the
/// recognition pass keeps no matrices, so they are recomputed with the same code), into
/// `dir/heatmap_frame_NNNNNN.svg`. Returns the files written, in frame order. Frames past the
/// end of `frames` are skipped.
pub fn write_heatmaps<I>(
    dir: &Path,
    rec: &Recognition,
    frames: I,
    wanted: &[usize],
    options: &crate::recognize::Options,
) -> Result<Vec<std::path::PathBuf>, PlotError>
where
    I: IntoIterator<Item = crate::capture::Frame>,
{
    write_heatmaps_through(dir, rec, frames, wanted, options, &mut |path, draw| {
        draw(path)
    })
}

/// How [`write_heatmaps_through`] writes one file: given the target path and the drawing,
/// it runs the drawing on the path to draw to.
pub type WriteThrough<'a> =
    dyn FnMut(&Path, &dyn Fn(&Path) -> Result<(), PlotError>) -> Result<(), PlotError> + 'a;

/// [`write_heatmaps`], each file going through `write`: it receives the file's path and the
/// drawing, which it runs on the path to draw to (the commands' all-or-nothing outputs draw
/// to a temporary file beside it, see [`crate::output`]).
pub fn write_heatmaps_through<I>(
    dir: &Path,
    rec: &Recognition,
    frames: I,
    wanted: &[usize],
    options: &crate::recognize::Options,
    write: &mut WriteThrough<'_>,
) -> Result<Vec<std::path::PathBuf>, PlotError>
where
    I: IntoIterator<Item = crate::capture::Frame>,
{
    let mut wanted: Vec<usize> = wanted.to_vec();
    wanted.sort_unstable();
    wanted.dedup();
    let mut written = Vec::new();
    let mut next = wanted.iter().peekable();
    for (k, frame) in frames.into_iter().enumerate() {
        let Some(&&want) = next.peek() else { break };
        if k < want {
            continue;
        }
        next.next();
        let matrices = crate::recognize::frame_matrices(&frame, options.strands, &options.fit)
            .map_err(|e| PlotError::Frame(e.to_string()))?;
        let kinds = Finger::ALL.map(|f| kind_at(rec, f, k));
        let path = dir.join(format!("heatmap_frame_{k:06}.svg"));
        write(&path, &|to: &Path| {
            heatmap(to, k, frame.t, &matrices, kinds)
        })?;
        written.push(path);
    }
    Ok(written)
}

/// The recognised type of `finger` at `frame`.
pub(crate) fn kind_at(rec: &Recognition, finger: Finger, frame: usize) -> Option<WmType> {
    rec.report
        .fingers
        .get(finger)
        .segments
        .iter()
        .find(|s| s.contains(frame))
        .map(|s| s.kind)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_through_the_box_is_clipped_to_its_edges() {
        // Through the centre of a 20 x 10 box at 45 degrees: enters at y = 0, leaves at y = 10.
        let d = (1.0 / 2f64.sqrt(), 1.0 / 2f64.sqrt());
        let (t0, t1) = clip_line((10.0, 5.0), d, (20.0, 10.0)).unwrap();
        assert!((5.0 + t0 * d.1).abs() < 1e-12 && (5.0 + t1 * d.1 - 10.0).abs() < 1e-12);
        // A horizontal line above the box misses it.
        assert_eq!(clip_line((5.0, 12.0), (1.0, 0.0), (20.0, 10.0)), None);
    }

    #[test]
    fn diverging_colours_are_white_at_zero_red_for_plus_blue_for_minus() {
        assert_eq!(diverging(0.0), RGBColor(255, 255, 255));
        let RGBColor(r, g, b) = diverging(1.0);
        assert!(r == 255 && g < 100 && b < 100);
        let RGBColor(r, g, b) = diverging(-1.0);
        assert!(b == 255 && r < 100 && g < 150);
        assert_eq!(diverging(f64::NAN), RGBColor(255, 255, 255));
    }
}
