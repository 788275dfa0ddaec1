//! One primitive of the mapping, phase by phase (steps 3 to 5 of [`super::trajectory`]'s
//! module docs): its start posture, the forward steps toward its final state, and for a
//! crossover or an attaching the half solved backward from the final posture and joined to
//! the forward one around the pen. Every phase asks the [`WaypointBuilder`] for its moves;
//! this module decides which targets each phase solves, in which order and from where.

use regrasp_core::taxonomy::{Finger, Primitive};

use super::intermediate::{major_sequence, minor_params, MajorSequence};
use super::join::JoinPath;
use super::path::{JoinReport, PrimitiveMapping, StepReport, WaypointKind};
use super::solve::{as_array, goals_for, prefer_target_start, reset_signs, solve_to, synth_hand};
use super::trajectory::{MappingConfig, MappingError, FEATURE_MARGIN};
use super::waypoints::{Phase, WaypointBuilder};
use crate::hand::SignPattern;
use crate::ik::{Goals, HandState, TopologyModel};
use crate::task::{TaskPrimitive, WmParams};

/// An intermediate target: the matrices of all three fingers and the goals of the solve.
type Target = (Vec<f64>, Goals);

/// A major-finger matrix of the intermediate sequence and the minor fingers' progress
/// (0 at the primitive's initial state, 1 at its final one) at which it is solved.
type Step = (Vec<f64>, f64);

/// Maps the primitives of one task, one at a time, on a hand whose pen pose is fixed.
pub(super) struct PrimitiveMapper<'a> {
    /// The hand with the pen where the first posture put it.
    pub model: &'a TopologyModel<'a>,
    /// The mapping's settings.
    pub cfg: &'a MappingConfig,
    /// Finger and pen segments of the matrices.
    pub segments: (usize, usize),
}

/// What every phase of one primitive shares.
struct Context<'p> {
    k: usize,
    primitive: &'p TaskPrimitive,
    phase: Phase,
    initial: [WmParams; 3],
    final_: [WmParams; 3],
    /// The span-wm floor for a major finger in a span-wm at both ends of a move: recognition
    /// reads a contact below its low threshold.
    span_floor: Option<f64>,
}

impl Context<'_> {
    /// The floor on the major finger's feature for its forward and backward moves: only a
    /// crossover's major finger is in a span-wm all along; a detaching's changes type, an
    /// attaching's turns to a contact somewhere along its path.
    fn step_floor(&self) -> Option<f64> {
        self.span_floor
            .filter(|_| self.primitive.primitive() == Primitive::Crossover)
    }
}

/// The backward-solved half of a crossover or an attaching.
struct BackwardHalf {
    /// The final posture.
    final_state: HandState,
    /// The postures solved backward from it, nearest the final posture first.
    states: Vec<HandState>,
}

impl PrimitiveMapper<'_> {
    /// Maps primitive `k` of the task from `current` (the last waypoint's posture), appending
    /// its waypoints; `current` ends as its final posture.
    pub fn map(
        &self,
        waypoints: &mut WaypointBuilder<'_>,
        current: &mut HandState,
        k: usize,
        primitive: &TaskPrimitive,
    ) -> Result<PrimitiveMapping, MappingError> {
        let ctx = Context {
            k,
            primitive,
            phase: self.phase(k, primitive),
            initial: as_array(&primitive.skill.initial),
            final_: as_array(&primitive.skill.final_),
            span_floor: self.cfg.classes.map(|(low, _)| low * FEATURE_MARGIN),
        };
        let first_waypoint = waypoints.len();
        let mut reports = Vec::new();
        let mut sign_resets = Vec::new();

        self.start(&ctx, waypoints, current, &mut reports, &mut sign_resets)?;
        let (forward, backward) = self.sequences(&ctx)?;
        for (matrix, progress) in &forward {
            let (target, goals) = self.target_at(&ctx, matrix, *progress)?;
            let (state, report) = waypoints.solve_and_move(
                &ctx.phase,
                current,
                (&target, &goals),
                ctx.step_floor(),
                WaypointKind::Step,
            )?;
            *current = state;
            reports.push(report);
        }
        let mut join = None;
        if !backward.is_empty() {
            let half =
                self.solve_backward(&ctx, current, &backward, &mut reports, &mut sign_resets)?;
            join = self.join_backward(&ctx, waypoints, current, &half)?;
            *current = half.final_state;
        }
        Ok(PrimitiveMapping {
            index: k,
            primitive: primitive.primitive(),
            finger: primitive.finger(),
            first_waypoint,
            last_waypoint: waypoints.len().saturating_sub(1),
            steps: reports,
            join,
            sign_resets,
        })
    }

    /// The primitive's phase: its nominal seconds per segment are the demonstration's frame
    /// range shared equally by the segments the mapping will make of it.
    fn phase(&self, k: usize, p: &TaskPrimitive) -> Phase {
        let steps = self.cfg.steps_per_phase;
        let total_segments = match p.primitive() {
            Primitive::Crossover => 2 * (steps + 1) + 2,
            _ => 2 * steps + 3,
        };
        let nominal = match self.cfg.frame_period {
            Some(period) => {
                (p.end.saturating_sub(p.start).max(1)) as f64 * period / total_segments as f64
            }
            None => self.cfg.step_duration,
        };
        Phase {
            index: k,
            major: p.finger(),
            nominal,
        }
    }

    /// The primitive's initial posture: the signs its initial state needs set by postures
    /// where the previous primitive left another, then (after the first primitive, or when a
    /// sign was set) a solve toward the initial skill parameters.
    fn start(
        &self,
        ctx: &Context<'_>,
        waypoints: &mut WaypointBuilder<'_>,
        current: &mut HandState,
        reports: &mut Vec<StepReport>,
        sign_resets: &mut Vec<Finger>,
    ) -> Result<(), MappingError> {
        let (n1, n2) = self.segments;
        let cfg = self.cfg;
        let signs = SignPattern::of_state(ctx.primitive.initial_state());
        let target = synth_hand(ctx.initial, n1, n2, &cfg.synthesis, Some(ctx.k))?;
        sign_resets.extend(reset_signs(
            self.model,
            current,
            signs,
            &target,
            cfg,
            Some(ctx.k),
        )?);
        if ctx.k > 0 || !sign_resets.is_empty() {
            let goals = goals_for(&ctx.initial, |_| true, n1, cfg);
            // From the last waypoint (the previous primitive's end) to this start: the major
            // finger's state is the same at both.
            let major = ctx.phase.major;
            let floor = ctx
                .span_floor
                .filter(|_| matches!(ctx.initial[major.index()], WmParams::Span(_)));
            let (state, report) = waypoints.solve_and_move(
                &ctx.phase,
                current,
                (&target, &goals),
                floor,
                WaypointKind::PrimitiveStart,
            )?;
            *current = state;
            reports.push(report);
        }
        Ok(())
    }

    /// The major finger's intermediate matrices (section 6.2.3), as the targets solved forward
    /// from the start and those solved backward from the final posture (crossover, attaching),
    /// each with the minor fingers' progress.
    fn sequences(&self, ctx: &Context<'_>) -> Result<(Vec<Step>, Vec<Step>), MappingError> {
        let major = ctx.phase.major.index();
        let sequence = |primitive, from: &WmParams, to: &WmParams| {
            let (n1, n2) = self.segments;
            major_sequence(
                primitive,
                from,
                to,
                n1,
                n2,
                &self.cfg.synthesis,
                self.cfg.steps_per_phase,
            )
            .map_err(|source| MappingError::Sequence {
                primitive: ctx.k,
                source,
            })
        };
        // Progress `start + span * (i + 1) / n` for the i-th of n matrices.
        let along = |matrices: Vec<Vec<f64>>, start: f64, span: f64| -> Vec<Step> {
            let n = matrices.len().max(1) as f64;
            matrices
                .into_iter()
                .enumerate()
                .map(|(i, m)| (m, start + span * (i + 1) as f64 / n))
                .collect()
        };
        let primitive = ctx.primitive.primitive();
        Ok(match primitive {
            Primitive::Detaching => {
                let seq = sequence(primitive, &ctx.initial[major], &ctx.final_[major])?;
                (along(seq.forward, 0.0, 1.0), Vec::new())
            }
            Primitive::Crossover => {
                let MajorSequence {
                    forward, backward, ..
                } = sequence(primitive, &ctx.initial[major], &ctx.final_[major])?;
                (along(forward, 0.0, 0.5), along(backward, 1.0, -0.5))
            }
            Primitive::Attaching => {
                // "The same algorithm as detaching, in the reversed direction": the detaching
                // P_j -> S_i solved from the final contact posture, then run backward. Leaving
                // a contact is what the IK does well (the finger starts where the writhe
                // responds to it); approaching from afar is not (a far finger's Jacobian is
                // small and its residual landscape flat).
                let det = sequence(
                    Primitive::Detaching,
                    &ctx.final_[major],
                    &ctx.initial[major],
                )?;
                (Vec::new(), along(det.forward, 1.0, -1.0))
            }
        })
    }

    /// An intermediate target: the major finger's matrix of the sequence, the minor fingers'
    /// matrices interpolated to `progress`, and the contact goals of the fingers whose state
    /// is fixed (the major finger is on its way between states: its matrix alone guides it).
    fn target_at(
        &self,
        ctx: &Context<'_>,
        major_matrix: &[f64],
        progress: f64,
    ) -> Result<Target, MappingError> {
        let (n1, n2) = self.segments;
        let cells = n1 * n2;
        let major = ctx.phase.major;
        let params = Finger::ALL
            .map(|f| minor_params(&ctx.initial[f.index()], &ctx.final_[f.index()], progress));
        let mut target = synth_hand(params, n1, n2, &self.cfg.synthesis, Some(ctx.k))?;
        if let Some(block) = target.get_mut(major.index() * cells..(major.index() + 1) * cells) {
            block.copy_from_slice(major_matrix);
        }
        // The major finger's state is fixed at the primitive's ends, and throughout a
        // crossover (span-wm from S_i to S_m: only its sign changes, through the zero-wm;
        // without the goal the IK let the rs303 middle graze the pen on its way, which
        // recognition rightly read as an attaching and a detaching).
        let major_fixed =
            progress <= 0.0 || progress >= 1.0 || ctx.primitive.primitive() == Primitive::Crossover;
        let goals = goals_for(&params, |f| f != major || major_fixed, n1, self.cfg);
        Ok((target, goals))
    }

    /// The final posture and the backward half solved from it. A crossover's major finger
    /// comes from the final sign group's side; an attaching's from the start nearest its
    /// contact target. Pushes the backward solves' reports, then the final posture's.
    fn solve_backward(
        &self,
        ctx: &Context<'_>,
        current: &HandState,
        backward: &[Step],
        reports: &mut Vec<StepReport>,
        sign_resets: &mut Vec<Finger>,
    ) -> Result<BackwardHalf, MappingError> {
        let (n1, n2) = self.segments;
        let (cfg, model, k) = (self.cfg, self.model, Some(ctx.k));
        let major = ctx.phase.major;
        let signs = SignPattern::of_state(ctx.primitive.final_state());
        let mut from = current.clone();
        let target = synth_hand(ctx.final_, n1, n2, &cfg.synthesis, k)?;
        if ctx.primitive.primitive() == Primitive::Crossover {
            sign_resets.extend(reset_signs(model, &mut from, signs, &target, cfg, k)?);
        } else {
            prefer_target_start(model, &mut from, major, signs.sign(major), &target, cfg)?;
        }
        let goals = goals_for(&ctx.final_, |_| true, n1, cfg);
        let (final_state, final_report) =
            solve_to(model, &target, &goals, &from, cfg, k, Some(major))?;
        let mut states: Vec<HandState> = Vec::with_capacity(backward.len());
        for (matrix, progress) in backward {
            let (step_target, step_goals) = self.target_at(ctx, matrix, *progress)?;
            let start = states.last().unwrap_or(&final_state);
            let (state, report) =
                solve_to(model, &step_target, &step_goals, start, cfg, k, Some(major))?;
            states.push(state);
            reports.push(report);
        }
        // The final posture was solved from afar; the first backward solve from it may have
        // found a contact posture the final solve missed (its feature goals keep the IK from
        // crossing a ridge of the feature). Polish the final from there.
        let (final_state, final_report) = match states.first() {
            Some(near) if final_report.missed > 0 => {
                let (polished, report) =
                    solve_to(model, &target, &goals, near, cfg, k, Some(major))?;
                if report.missed < final_report.missed {
                    (polished, report)
                } else {
                    (final_state, final_report)
                }
            }
            _ => (final_state, final_report),
        };
        reports.push(final_report);
        Ok(BackwardHalf {
            final_state,
            states,
        })
    }

    /// The join from `current` to the backward half's far end, around the pen, then the
    /// backward half run forward, each move checked as the forward steps are, and the final
    /// posture. Returns the join's report (`None` for an empty half).
    fn join_backward(
        &self,
        ctx: &Context<'_>,
        waypoints: &mut WaypointBuilder<'_>,
        current: &HandState,
        half: &BackwardHalf,
    ) -> Result<Option<JoinReport>, MappingError> {
        let phase = &ctx.phase;
        let mut path = half.states.iter().rev();
        let mut join = None;
        if let Some(meet) = path.next() {
            let planned = waypoints.plan_move(phase, current, meet, ctx.span_floor)?;
            let inserted = match &planned.path {
                JoinPath::Straight => Vec::new(),
                JoinPath::Planned(states) => states.clone(),
                JoinPath::NotFound => {
                    return Err(MappingError::JoinBlocked {
                        primitive: ctx.k,
                        straight_ratio: planned.straight_ratio,
                    })
                }
            };
            let max_joint_change = current
                .angles
                .iter()
                .zip(&meet.angles)
                .map(|(a, b)| (b - a).abs())
                .fold(0.0, f64::max);
            for s in &inserted {
                waypoints.push(s.angles.clone(), 0.0, WaypointKind::Join, Some(ctx.k));
            }
            join = Some(JoinReport {
                straight_ratio: planned.straight_ratio,
                path_ratio: planned.path_ratio,
                inserted: inserted.len(),
                nodes: planned.nodes,
                max_joint_change,
            });
            waypoints.push(
                meet.angles.clone(),
                phase.nominal,
                WaypointKind::Step,
                Some(ctx.k),
            );
        }
        for s in path {
            waypoints.move_to(phase, s, ctx.step_floor(), WaypointKind::Step)?;
        }
        waypoints.move_to(
            phase,
            &half.final_state,
            ctx.step_floor(),
            WaypointKind::PrimitiveEnd,
        )?;
        Ok(join)
    }
}
