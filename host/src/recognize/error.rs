//! Why recognition failed: the capture refused, a frame's strands or writhe matrix that
//! could not be computed (with the frame), or options out of range.

use crate::capture::CaptureError;
use crate::strands::StrandError;
use regrasp_core::taxonomy::Finger;
use regrasp_core::writhe::WritheError;
use std::convert::Infallible;

/// Why recognition failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecognizeError {
    /// The demonstration file was refused (names line and column).
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// A frame's strands could not be built (e.g. a finger's four landmarks coincide).
    #[error("frame {frame} (t = {t} s): {error}")]
    Strand {
        /// 0-based frame.
        frame: usize,
        /// Its time.
        t: f64,
        /// Which strand and why.
        error: StrandError,
    },
    /// A writhe matrix could not be computed (non-finite strand points).
    #[error("frame {frame}, {finger}: writhe matrix: {error}")]
    Writhe {
        /// 0-based frame.
        frame: usize,
        /// The finger.
        finger: Finger,
        /// The core's error.
        error: WritheError,
    },
    /// Fewer than two frames.
    #[error("{frames} frame(s): at least 2 are needed")]
    TooFewFrames {
        /// Frames given.
        frames: usize,
    },
    /// Thresholds refused by the core.
    #[error("thresholds: {0}")]
    Thresholds(String),
    /// Other options out of range.
    #[error("options: {0}")]
    Options(String),
}

impl RecognizeError {
    /// The 0-based frame the error is about, when it is about one.
    pub fn frame(&self) -> Option<usize> {
        match self {
            RecognizeError::Strand { frame, .. } | RecognizeError::Writhe { frame, .. } => {
                Some(*frame)
            }
            _ => None,
        }
    }
}

impl From<Infallible> for RecognizeError {
    fn from(e: Infallible) -> Self {
        match e {}
    }
}
