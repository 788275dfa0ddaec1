//! Recognition (paper section 5): from a captured demonstration to grasp states, task
//! primitives and their skill parameters.
//!
//! ```text
//! frames ──(pipeline, parallel, streaming)──► per-frame samples (w, feature, fit location)
//!        ──(thresholds)──► per-finger hysteresis segments (core `segment::Hysteresis`)
//!        ──(signs)──────► per-finger signs (at most one flip per span segment)
//!        ──────────────► grasp state of every frame; infeasible frames reported
//!        ──(ranges)─────► task primitives with ranges (5.2.1), checked by
//!                          `taxonomy::Transition::between`, skill parameters (5.2.2)
//! ```
//!
//! Every algorithm is the core's (`writhe_matrix_into`, `contact_feature`, `Hysteresis`,
//! `Transition::between`, `peak_params`, `span_params`); this module only strings them
//! together, decides what the paper leaves open (see [`signs`], [`ranges`], [`thresholds`] and
//! docs/decisions.md), and reports.
//!
//! Entry points: [`recognize`] (frames that may fail, e.g. a [`crate::capture::CaptureReader`]),
//! [`recognize_frames`] (frames that cannot, e.g. the generator), and [`analyse`] (a trace
//! already computed).

mod error;
pub mod pipeline;
pub mod ranges;
pub mod report;
pub mod signs;
pub mod thresholds;

use crate::capture::Frame;
use crate::strands::StrandConfig;
use crate::task::{HandParams, SkillParams, TaskModel, TaskPrimitive, WmParams};
use pipeline::Trace;
pub use pipeline::{frame_matrices, FingerMatrix, FingerSample, FrameSample};
use ranges::Planned;
use regrasp_core::fit::FitConfig;
use regrasp_core::params::{peak_params, span_params};
use regrasp_core::segment::{Hysteresis, Segment, ThresholdError};
use regrasp_core::taxonomy::{Finger, FingerState, GraspState, Transition, WmType};
use report::{
    FingerReport, FingerSkill, Fingers, InfeasibleRun, PrimitiveReport, Report, SkillReport,
    StateRun, Unrecognised,
};
use signs::{SegmentSigns, SignConfig};
use thresholds::{ThresholdChoice, ThresholdReport};

pub use error::RecognizeError;

/// A total writhe this small (in turns) carries no sign: strands in one plane or along one
/// line give exactly 0, and rounding leaves far less than this.
pub const ZERO_WRITHE: f64 = 1e-12;

/// Largest number of worker threads [`Options::threads`] accepts.
pub const MAX_THREADS: usize = 64;

/// How to recognise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Strand resampling (n1 finger segments, n2 pen segments).
    pub strands: StrandConfig,
    /// Thresholds of the segmentation.
    pub thresholds: ThresholdChoice,
    /// Hysteresis debounce (core `Hysteresis::with_debounce`): how long the feature must stay
    /// beyond the opposite threshold before the type switches (the boundary is then backdated
    /// to the first such frame). Default [`Debounce::DEFAULT`].
    pub debounce: Debounce,
    /// Worker threads for the per-frame pass; 0 = one per available core.
    pub threads: usize,
    /// Gaussian fit tuning (core default).
    pub fit: FitConfig<f64>,
    /// Sign-change significance (see [`signs`]).
    pub signs: SignConfig,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            strands: StrandConfig::default(),
            thresholds: ThresholdChoice::Default,
            debounce: Debounce::DEFAULT,
            threads: 0,
            fit: FitConfig::default(),
            signs: SignConfig::default(),
        }
    }
}

impl Options {
    /// The number of workers to use: `threads`, or the available cores when 0.
    pub fn worker_threads(&self) -> usize {
        match self.threads {
            0 => std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
                .min(MAX_THREADS),
            n => n.min(MAX_THREADS),
        }
    }

    fn validate(&self) -> Result<(), RecognizeError> {
        if self.strands.finger_segments == 0 || self.strands.pen_segments == 0 {
            return Err(RecognizeError::Options(format!(
                "segment counts must be at least 1 (finger {}, pen {})",
                self.strands.finger_segments, self.strands.pen_segments
            )));
        }
        if self.strands.finger_segments > 1000 || self.strands.pen_segments > 1000 {
            return Err(RecognizeError::Options(format!(
                "segment counts must be at most 1000 (finger {}, pen {})",
                self.strands.finger_segments, self.strands.pen_segments
            )));
        }
        if let Debounce::Seconds(s) = self.debounce {
            if !(s.is_finite() && s >= 0.0) {
                return Err(RecognizeError::Options(format!(
                    "debounce must be a non-negative number of seconds (found {s})"
                )));
            }
        }
        if let ThresholdChoice::Manual { low, high } = self.thresholds {
            regrasp_core::segment::Thresholds::new(low, high)
                .map_err(|e| RecognizeError::Thresholds(threshold_message(e)))?;
        }
        Ok(())
    }
}

fn threshold_message(e: ThresholdError<f64>) -> String {
    e.to_string()
}

/// How long a threshold crossing must last to switch a segment's type.
///
/// Noise makes the feature wander across a threshold for a frame or two while a finger passes
/// through the band between contact and apart; the faster the capture, the more frames it
/// spends there. A duration in seconds makes the rule the same at every frame rate: with the
/// default 40 ms a switch needs 2 consecutive frames at 30 Hz and 10 at 240 Hz
/// (`floor(rate x seconds)` extra frames). Contacts change over a tenth of a second or more,
/// so no real change is that short.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Debounce {
    /// Extra consecutive frames, whatever the rate.
    Frames(u16),
    /// A duration, converted with the recording's mean frame rate.
    Seconds(f64),
}

impl Debounce {
    /// 40 ms.
    pub const DEFAULT: Debounce = Debounce::Seconds(0.04);

    /// The extra frames at `rate_hz`.
    pub fn frames(self, rate_hz: f64) -> u16 {
        match self {
            Debounce::Frames(n) => n,
            Debounce::Seconds(s) => {
                let n = (s * rate_hz).floor();
                if n.is_finite() && n > 0.0 {
                    n.min(f64::from(u16::MAX)) as u16
                } else {
                    0
                }
            }
        }
    }
}

/// Everything recognition produces.
#[derive(Clone, Debug)]
pub struct Recognition {
    /// The SPEC report (JSON and text forms).
    pub report: Report,
    /// The task model for mapping.
    pub task: TaskModel,
    /// The per-frame samples (for plots).
    pub trace: Trace,
    /// Per finger, its segments with their signs.
    pub signs: [Vec<SegmentSigns>; 3],
}

/// Recognises a demonstration given as frames that may fail to read (the first error, in
/// frame order, is returned and nothing else).
pub fn recognize<I, E>(frames: I, options: &Options) -> Result<Recognition, RecognizeError>
where
    I: IntoIterator<Item = Result<Frame, E>>,
    E: Into<RecognizeError>,
{
    options.validate()?;
    let trace = pipeline::run(
        frames,
        options.strands,
        &options.fit,
        options.worker_threads(),
    )?;
    analyse(trace, options)
}

/// Recognises a demonstration given as frames that cannot fail (e.g. generated ones).
pub fn recognize_frames<I>(frames: I, options: &Options) -> Result<Recognition, RecognizeError>
where
    I: IntoIterator<Item = Frame>,
{
    recognize(
        frames.into_iter().map(Ok::<_, std::convert::Infallible>),
        options,
    )
}

/// Segments one finger's features with the core's streaming hysteresis.
pub fn segment_features(
    features: impl Iterator<Item = f64>,
    hysteresis: Hysteresis<f64>,
) -> Vec<Segment> {
    let mut h = hysteresis;
    let mut out = Vec::new();
    for f in features {
        if let Some(closed) = h.push(f).closed {
            out.push(closed);
        }
    }
    let frames = h.frames();
    match h.finish() {
        Some(last) => out.push(last),
        // Every feature was NaN (cannot happen with core features): one span segment.
        None if frames > 0 => out.push(Segment {
            kind: WmType::Span,
            start: 0,
            end: frames - 1,
        }),
        None => {}
    }
    out
}

/// A run of one finger state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct FingerRun {
    state: FingerState,
    start: usize,
    end: usize,
}

fn finger_runs(signs: &[SegmentSigns]) -> Vec<FingerRun> {
    let mut out = Vec::with_capacity(signs.len() + 4);
    for s in signs {
        let g = s.segment;
        match s.flip {
            Some(c) if c > g.start && c <= g.end => {
                out.push(FingerRun {
                    state: FingerState::new(s.first, g.kind),
                    start: g.start,
                    end: c - 1,
                });
                out.push(FingerRun {
                    state: FingerState::new(s.first.flipped(), g.kind),
                    start: c,
                    end: g.end,
                });
            }
            _ => out.push(FingerRun {
                state: FingerState::new(s.first, g.kind),
                start: g.start,
                end: g.end,
            }),
        }
    }
    out
}

/// Merges the three fingers' runs into runs of grasp state covering `0..frames`.
fn state_runs(runs: &[Vec<FingerRun>; 3], frames: usize) -> Vec<(GraspState, usize, usize)> {
    let mut out: Vec<(GraspState, usize, usize)> = Vec::new();
    let mut idx = [0usize; 3];
    let mut k = 0usize;
    while k < frames {
        let mut fs = [FingerState::new(regrasp_core::taxonomy::Sign::Plus, WmType::Span); 3];
        let mut until = frames - 1;
        for f in 0..3 {
            while runs[f].get(idx[f]).is_some_and(|r| r.end < k) {
                idx[f] += 1;
            }
            if let Some(r) = runs[f].get(idx[f]) {
                fs[f] = r.state;
                until = until.min(r.end);
            }
        }
        let state = GraspState::from_fingers(fs);
        match out.last_mut() {
            Some(last) if last.0 == state => last.2 = until,
            _ => out.push((state, k, until)),
        }
        k = until + 1;
    }
    out
}

/// The grasp state at frame `k` of `runs` (which cover every frame).
fn state_at(runs: &[(GraspState, usize, usize)], k: usize) -> Option<GraspState> {
    let i = runs.partition_point(|r| r.2 < k);
    runs.get(i).map(|r| r.0)
}

/// The writhe-matrix parameters of `finger` at frame `k`, as a `kind` matrix.
fn params_at(
    trace: &Trace,
    k: usize,
    finger: Finger,
    kind: WmType,
    n1: usize,
    n2: usize,
) -> WmParams {
    let Some(sample) = trace.get(k) else {
        // Not reached (ranges lie inside the recording); stay total.
        return WmParams::Span(regrasp_core::params::SpanParams {
            w: 0.0,
            alpha: 0.0,
            ly: 0.0,
        });
    };
    let s = sample.finger(finger);
    let g = s.gaussian();
    let w = f64::from(s.w);
    match kind {
        WmType::Peak => WmParams::Peak(peak_params(&g, w, n1, n2)),
        WmType::Span => WmParams::Span(span_params(&g, w, n1, n2)),
    }
}

fn hand_params(trace: &Trace, k: usize, state: GraspState, n1: usize, n2: usize) -> HandParams {
    let p = |f: Finger| params_at(trace, k, f, state.finger(f).kind, n1, n2);
    HandParams {
        thumb: p(Finger::Thumb),
        index: p(Finger::Index),
        middle: p(Finger::Middle),
    }
}

/// Everything after the per-frame pass: thresholds, segmentation, signs, states, primitives,
/// skill parameters, reports.
pub fn analyse(trace: Trace, options: &Options) -> Result<Recognition, RecognizeError> {
    options.validate()?;
    let frames = trace.len();
    if frames < 2 {
        return Err(RecognizeError::TooFewFrames { frames });
    }
    let (n1, n2) = (
        options.strands.finger_segments,
        options.strands.pen_segments,
    );
    let thresholds: ThresholdReport = thresholds::choose(
        options.thresholds,
        trace
            .iter()
            .flat_map(|s| s.fingers.iter().map(|f| f64::from(f.feature))),
    );
    let core_thresholds = thresholds
        .thresholds()
        .map_err(|e| RecognizeError::Thresholds(threshold_message(e)))?;
    let time = |k: usize| trace.get(k).map(|s| s.t).unwrap_or(f64::NAN);
    let duration_s = time(frames - 1) - time(0);
    let rate_hz = (frames - 1) as f64 / duration_s;
    let debounce_frames = options.debounce.frames(rate_hz);
    // A debounce as long as the recording would keep every finger's first type: no
    // primitive, and no word why. (Frames are clamped to u16 only past this check.)
    let debounce_raw = match options.debounce {
        Debounce::Frames(n) => f64::from(n),
        Debounce::Seconds(s) => (s * rate_hz).floor(),
    };
    if debounce_raw >= (frames - 1) as f64 {
        return Err(RecognizeError::Options(format!(
            "the debounce ({debounce_raw} frames at {rate_hz:.1} Hz) is as long as the \
             recording ({frames} frames, {duration_s:.3} s): no segment could ever switch type; \
             give a shorter --debounce-ms (the default is 40)"
        )));
    }
    let hysteresis = Hysteresis::with_debounce(core_thresholds, debounce_frames);
    let mut warnings = Vec::new();

    let mut all_signs: [Vec<SegmentSigns>; 3] = Default::default();
    let mut noise = [0.0; 3];
    for finger in Finger::ALL {
        let i = finger.index();
        let segments = segment_features(
            trace.iter().map(|s| f64::from(s.fingers[i].feature)),
            hysteresis,
        );
        let w: Vec<f64> = trace.iter().map(|s| f64::from(s.fingers[i].w)).collect();
        noise[i] = signs::noise_sigma(&w);
        all_signs[i] = signs::assign(&segments, &w, &options.signs);
        for s in &all_signs[i] {
            let (a, b) = (s.segment.start, s.segment.end);
            let none = w
                .get(a..=b)
                .is_some_and(|part| part.iter().all(|x| x.abs() <= ZERO_WRITHE));
            if none {
                warnings.push(format!(
                    "{finger}: the total writhe is zero over frames {a}-{b} (the finger lies along the pen's axis, or in one plane with it): its sign there is undefined and was taken as {} by convention",
                    s.first
                ));
            }
        }
    }

    let runs = [
        finger_runs(&all_signs[0]),
        finger_runs(&all_signs[1]),
        finger_runs(&all_signs[2]),
    ];
    let states = state_runs(&runs, frames);

    let mut planned: Vec<Planned> = Finger::ALL
        .iter()
        .flat_map(|&f| ranges::plan_finger(f, &all_signs[f.index()]))
        .collect();
    planned.sort_by_key(|p| (p.start, p.event, p.end, p.finger));

    let mut primitives = Vec::new();
    let mut reports = Vec::new();
    let mut unrecognised = Vec::new();
    for p in &planned {
        let before = p.event.checked_sub(1).and_then(|k| state_at(&states, k));
        let after = state_at(&states, p.event);
        let (Some(from), Some(to)) = (before, after) else {
            continue;
        };
        match Transition::between(from, to) {
            Ok(transition)
                if transition.finger() == p.finger && transition.primitive() == p.primitive =>
            {
                let skill = SkillParams {
                    initial: hand_params(&trace, p.start, from, n1, n2),
                    final_: hand_params(&trace, p.end, to, n1, n2),
                };
                let major = p.finger;
                let [m1, m2] = transition.minor_fingers();
                let fs = |f: Finger| FingerSkill {
                    finger: f,
                    initial: *skill.initial.get(f),
                    final_: *skill.final_.get(f),
                };
                reports.push(PrimitiveReport {
                    primitive: p.primitive,
                    finger: major,
                    start: p.start,
                    end: p.end,
                    start_s: time(p.start),
                    end_s: time(p.end),
                    event: p.event,
                    case: p.case,
                    initial_state: from,
                    final_state: to,
                    skill: SkillReport {
                        major: fs(major),
                        minor: [fs(m1), fs(m2)],
                    },
                });
                primitives.push(TaskPrimitive {
                    transition,
                    start: p.start,
                    end: p.end,
                    skill,
                });
            }
            Ok(transition) => unrecognised.push(Unrecognised {
                primitive: p.primitive,
                finger: p.finger,
                start: p.start,
                end: p.end,
                event: p.event,
                case: p.case,
                initial_state: from,
                final_state: to,
                reason: format!(
                    "the states differ by a {} of the {}",
                    transition.primitive(),
                    transition.finger()
                ),
            }),
            Err(e) => unrecognised.push(Unrecognised {
                primitive: p.primitive,
                finger: p.finger,
                start: p.start,
                end: p.end,
                event: p.event,
                case: p.case,
                initial_state: from,
                final_state: to,
                reason: e.to_string(),
            }),
        }
    }

    let infeasible = states
        .iter()
        .filter_map(|&(state, start, end)| {
            state.feasibility().err().map(|rule| InfeasibleRun {
                state,
                start,
                end,
                rule,
                reason: rule.to_string(),
            })
        })
        .collect();
    let finger_report = |f: Finger| FingerReport {
        segments: all_signs[f.index()].iter().map(|s| s.segment).collect(),
        sign_changes: all_signs[f.index()].iter().filter_map(|s| s.flip).collect(),
        noise_sigma_w: noise[f.index()],
    };
    let report = Report {
        frames,
        duration_s,
        rate_hz,
        debounce_frames,
        finger_segments: n1,
        pen_segments: n2,
        thresholds,
        fingers: Fingers {
            thumb: finger_report(Finger::Thumb),
            index: finger_report(Finger::Index),
            middle: finger_report(Finger::Middle),
        },
        states: states
            .iter()
            .map(|&(state, start, end)| StateRun {
                state,
                start,
                end,
                start_s: time(start),
                end_s: time(end),
                feasible: state.is_feasible(),
            })
            .collect(),
        primitives: reports,
        infeasible,
        unrecognised,
        warnings,
    };
    let task = TaskModel {
        finger_segments: n1,
        pen_segments: n2,
        frames,
        initial_state: states.first().map(|s| s.0).unwrap_or_else(|| {
            GraspState::from_fingers(
                [FingerState::new(regrasp_core::taxonomy::Sign::Plus, WmType::Peak); 3],
            )
        }),
        primitives,
    };
    Ok(Recognition {
        report,
        task,
        trace,
        signs: all_signs,
    })
}

#[cfg(test)]
mod tests;
