//! Plots of a recognition, as SVG (plotters' SVG backend: text is left to the viewer's fonts,
//! so no font library is needed to draw).
//!
//! - [`figure16`]: the paper's figure 16 in one file: (a) the contact feature of each finger
//!   with both thresholds and the segment boundaries (log scale: the feature spans decades),
//!   (b) the total writhe of each finger, (c) the primitive timeline over the contact periods.
//! - [`heatmap`]: the three writhe matrices of one frame with the fitted Gaussian's contours
//!   at half and a tenth of its peak (figure 4) and, for a span-wm, the span line.
//! - [`figure18`]: contact locations on the pen before and after refinement (section 6.1).
//! - [`joint_trajectories`]: the robot's joint angles over time against their limits.
//! - [`writhe_fit`]: the mapping's target versus achieved writhe per IK solve and primitive.
//! - `physics` (feature `physics`): a physics run's pen drift and per-finger contact forces.
//! - [`figure19`]: the human hand beside the robot hand at each primitive's start and end.
//!
//! Colours follow the paper: thumb red, index green, middle blue.

mod figure16;
mod figure19;
mod heatmap;
mod mapping;
#[cfg(feature = "physics")]
pub mod physics;
pub mod writhe_fit;

pub use figure16::figure16;
pub use figure19::figure19;
pub use heatmap::{
    default_heatmap_frames, heatmap, write_heatmaps, write_heatmaps_through, MAX_DEFAULT_HEATMAPS,
};
pub use mapping::{figure18, joint_trajectories};

use plotters::style::RGBColor;
use regrasp_core::taxonomy::{Finger, Primitive};

/// Why a plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing backend failed (typically: the file could not be written).
    #[error("{path}: {message}")]
    Draw {
        /// The file.
        path: String,
        /// The backend's message.
        message: String,
    },
    /// A frame's matrices could not be computed again.
    #[error("heatmap: {0}")]
    Frame(String),
}

/// A drawing area of the SVG figures.
pub(crate) type Area<'a> =
    plotters::drawing::DrawingArea<plotters::backend::SVGBackend<'a>, plotters::coord::Shift>;

/// What a panel's drawing returns; [`draw_error`] names the file when it fails.
pub(crate) type DrawResult = Result<(), Box<dyn std::error::Error + 'static>>;

/// A plotters error as the boxed error of [`DrawResult`].
pub(crate) fn boxed<E: std::error::Error + Send + Sync + 'static>(
    e: plotters::drawing::DrawingAreaErrorKind<E>,
) -> Box<dyn std::error::Error> {
    Box::new(e)
}

pub(crate) fn draw_error(path: &std::path::Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The paper's finger colours ([`crate::palette`]).
pub fn finger_colour(finger: Finger) -> RGBColor {
    let (r, g, b) = crate::palette::finger_rgb(finger);
    RGBColor(r, g, b)
}

/// One colour per primitive on the timeline.
pub fn primitive_colour(p: Primitive) -> RGBColor {
    match p {
        Primitive::Detaching => RGBColor(255, 127, 14),
        Primitive::Crossover => RGBColor(148, 103, 189),
        Primitive::Attaching => RGBColor(23, 190, 207),
    }
}
