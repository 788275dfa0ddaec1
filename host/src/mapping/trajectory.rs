//! From a task model to one continuous joint trajectory of the robot hand (paper section
//! 6.2: step 1 maps skill parameters to postures, step 2 interpolates between them in
//! topology space).
//!
//! # The procedure
//!
//! 1. The first primitive's initial state picks the initial posture of its sign group
//!    (section 6.2.2: the hand's map, or [`find_sign_posture`]). The IK solves its skill
//!    parameters from there with the pen pose free ("a relative location of the hand to the pen,
//!    which can then be adjusted"), once.
//! 2. The pen then stays where that solve put it, in the hand frame, for the whole task: the
//!    paper's refinement assumes the pen does not move within a primitive, and between
//!    primitives only the fingers could move it (rolling), which the writhe model does not
//!    describe. The plan and the controller's monitor get one pen pose.
//! 3. Per primitive, warm-started from the previous posture: the initial posture (a small
//!    correction when the previous primitive ended in the same state), then the IK along the
//!    intermediate targets of [`super::intermediate`] for the major finger, with the minor
//!    fingers' interpolated peaks.
//! 4. Attaching is solved as the paper describes it, a detaching in reverse: the final
//!    (contact) posture first, from the start nearest its target, then the detaching
//!    `P_j -> S_i` from it, run backward and joined to the current posture.
//! 5. A crossover's final posture changes a sign, which no IK step can do (the finger would
//!    have to pass through the pen, eq. 18 forbids it). Its major finger starts from the final
//!    sign group's posture (or a search at the current pen pose), the final posture is solved
//!    from there, and the backward half (`S_j -> S_m`) from it; the trajectory joins the
//!    forward half with the reverse of the backward half. The two postures where the halves
//!    meet lie on opposite sides of the pen; [`super::join`] keeps the straight move between
//!    them when it is clear of the pen and otherwise plans a path around it.
//!
//! # Time
//!
//! Waypoints are joined by straight joint-space segments. A segment's nominal duration is
//! the demonstration's (the primitive's frame range times the frame period, shared equally by
//! its segments; gaps between primitives become holds) or [`MappingConfig::step_duration`]
//! without a frame period. It is stretched where needed so that no joint exceeds its speed
//! limit: `dt >= max_k |dq_k| / v_max_k`. Every waypoint is an IK solution, inside the joint
//! limits, and the limits are a box, so every point of every segment is inside them too.

use regrasp_core::params::SynthError;
use regrasp_core::taxonomy::{Finger, Primitive, Sign};

use super::intermediate::{major_sequence, minor_params, SequenceError};
use super::join::{plan_join, JoinLimits, JoinPath, JoinPlanner};
use crate::hand::pen::PenPose;
use crate::hand::{HandModel, SignPattern};
use crate::ik::postures::{
    clearance_of, find_finger_posture_for, find_sign_posture, map_posture, measured_signs,
    PostureSearch, Preference,
};
use crate::ik::target::synthesise_finger;
use crate::ik::{
    finger_feature, solve_with_goals, ContactGoal, FeatureGoal, Goals, HandState, IkConfig,
    IkError, IkStatus, StrandPoint, Synthesis, TopologyError, TopologyModel,
};
use crate::task::{HandParams, TaskModel, WmParams};
use regrasp_core::params::denormalise;

/// The weight of each finger's total writhe in the mapping's IK objective
/// ([`IkConfig::total_weight`]). Without it (0) the robot matches the target cells' shape
/// but not their total: on the Interdigital Step the rs303 index's first posture had
/// `w = -0.03` against a target of -0.28, and recognition read it as apart. 0.3 brought the
/// totals within ~30 % and made the round trip hold on the quad hand; 0.6 and above made the
/// crossover posture searches fail on both hands (measured, docs/decisions.md "mapping: round
/// trip").
pub const MAPPING_TOTAL_WEIGHT: f64 = 0.3;

/// The weight of the contact goals in the mapping's IK objective
/// ([`IkConfig::contact_weight`], per metre): a peak-target finger 10 mm short of its contact
/// distance costs as much as a writhe error of 0.3, about a contact's whole total writhe, so
/// the IK closes the gap before it shapes the matrix (see [`solve_with_contacts`] and
/// docs/decisions.md, "mapping: contact goals").
pub const MAPPING_CONTACT_WEIGHT: f64 = 30.0;

/// How far, in segments, a contact goal's point stays from the ends of the strand (see
/// `goals_for`).
pub const CONTACT_END_MARGIN: f64 = 0.5;

/// How far inside recognition's thresholds the mapping keeps a finger whose state is fixed:
/// a peak's feature at most `low / FEATURE_MARGIN`, a span's at least `high * FEATURE_MARGIN`,
/// so that straight joint-space moves between waypoints and the servos' tracking error do not
/// carry it over a threshold.
pub const FEATURE_MARGIN: f64 = 1.1;

/// Settings of the mapping.
#[derive(Clone, Debug, PartialEq)]
pub struct MappingConfig {
    /// How targets are synthesised.
    pub synthesis: Synthesis,
    /// The IK's settings (its collision bounds are the hand's).
    pub ik: IkConfig,
    /// Intermediate targets per phase (`n` of eq. 21).
    pub steps_per_phase: usize,
    /// Seconds per demonstration frame, when known.
    pub frame_period: Option<f64>,
    /// Nominal seconds per segment when no frame period is known.
    pub step_duration: f64,
    /// Solve the pen pose with the first posture.
    pub free_pen_pose: bool,
    /// Posture search settings (sign groups the map lacks, crossover final postures).
    pub search: PostureSearch,
    /// The crossover join planner.
    pub join: JoinPlanner,
    /// Recognition's thresholds `(low, high)` on the contact feature as the round trip applies
    /// them to this hand (`roundtrip::robot_options`); the mapping keeps fingers whose state
    /// is fixed on the right side of them ([`FEATURE_MARGIN`]). `None`: no feature goals.
    pub classes: Option<(f64, f64)>,
    /// Seconds the last posture is held at the end (0: none).
    pub settle: f64,
}

impl MappingConfig {
    /// Defaults for `hand` with `n1 x n2` matrices: [`IkConfig::for_hand`] (eq. 18's bound
    /// and the clearance guard at contact distance) with the total-writhe weight
    /// [`MAPPING_TOTAL_WEIGHT`], 6 steps per phase, 0.1 s per step without a frame period.
    pub fn for_hand(hand: &HandModel, n1: usize, n2: usize) -> Self {
        let mut ik = IkConfig::for_hand(hand, n1, n2);
        ik.total_weight = MAPPING_TOTAL_WEIGHT;
        ik.contact_weight = MAPPING_CONTACT_WEIGHT;
        Self {
            synthesis: Synthesis::default(),
            ik,
            steps_per_phase: 6,
            frame_period: None,
            step_duration: 0.1,
            free_pen_pose: true,
            search: PostureSearch::default(),
            join: JoinPlanner::default(),
            classes: Some(super::roundtrip::default_robot_thresholds(hand)),
            settle: 0.3,
        }
    }
}

impl MappingConfig {
    /// This configuration with the paper's objective alone: no contact goals, no feature
    /// goals (the total-writhe weight and everything else kept). See [`super::select`].
    pub fn paper_objective(&self) -> Self {
        let mut cfg = self.clone();
        cfg.ik.contact_weight = 0.0;
        cfg.classes = None;
        cfg
    }
}

/// What a waypoint is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaypointKind {
    /// The first posture (first primitive's initial state).
    Initial,
    /// Holding still through a gap between primitives.
    Hold,
    /// A primitive's initial posture.
    PrimitiveStart,
    /// An IK solution along a primitive's intermediate targets.
    Step,
    /// A crossover's final posture (end of the primitive).
    PrimitiveEnd,
    /// A point of a crossover's planned join (timed by speed limits only).
    Join,
}

/// One point of the trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoint {
    /// Seconds from the start.
    pub time: f64,
    /// Every joint angle, radians (the hand's joint order).
    pub angles: Vec<f64>,
    /// What it is.
    pub kind: WaypointKind,
    /// The primitive it belongs to (`None` for the initial posture).
    pub primitive: Option<usize>,
}

/// How one IK solve along the trajectory went.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// How it ended.
    pub status: IkStatus,
    /// IK iterations.
    pub iterations: usize,
    /// `|t_d - t(r)|` at the end.
    pub residual: f64,
    /// `|t_d - t(r)| / |t_d|`, the matrices alone (0 for a zero target).
    pub relative_residual: f64,
    /// The target `t_d` (thumb, index, middle blocks of `n1 x n2`, row-major), for the plot
    /// of target versus achieved writhe.
    pub target: Vec<f64>,
    /// The achieved `t(r)`, laid out as `target`.
    pub achieved: Vec<f64>,
    /// Feature goals (what recognition must read from fingers whose state is fixed here)
    /// the solution misses.
    pub missed: usize,
}

/// How a crossover's two halves were joined.
#[derive(Clone, Debug, PartialEq)]
pub struct JoinReport {
    /// Largest `|cell| / sigma` of the major finger along the straight move (above 1: the
    /// straight move would pass through the pen).
    pub straight_ratio: f64,
    /// Largest `|cell| / sigma` of all fingers along the path taken.
    pub path_ratio: f64,
    /// Waypoints inserted between the halves (0: the straight move).
    pub inserted: usize,
    /// Nodes the planner grew.
    pub nodes: usize,
    /// Largest joint change across the join, radians.
    pub max_joint_change: f64,
}

/// The mapping of one primitive.
#[derive(Clone, Debug, PartialEq)]
pub struct PrimitiveMapping {
    /// Position in the task.
    pub index: usize,
    /// The primitive.
    pub primitive: Primitive,
    /// Its major finger.
    pub finger: Finger,
    /// Waypoints `first..=last` belong to it.
    pub first_waypoint: usize,
    /// Last waypoint.
    pub last_waypoint: usize,
    /// Every IK solve of the primitive, in the order solved.
    pub steps: Vec<StepReport>,
    /// The join of a crossover's halves, or of an attaching's backward-solved path to the
    /// current posture.
    pub join: Option<JoinReport>,
    /// Fingers whose sign had to be set by a posture rather than reached by IK (a crossover's
    /// major finger; any other entry means the task's states were inconsistent).
    pub sign_resets: Vec<Finger>,
}

/// The robot's trajectory for a task.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The pen's pose in the hand frame throughout.
    pub pen: PenPose,
    /// Waypoints in time order (strictly increasing times after the first, except holds of
    /// zero length are not emitted).
    pub waypoints: Vec<Waypoint>,
    /// The first posture's solve.
    pub initial: StepReport,
    /// Per primitive.
    pub primitives: Vec<PrimitiveMapping>,
}

/// Why a task could not be mapped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MappingError {
    /// The task has no primitives (no skill parameters to map).
    #[error("the task has no primitives to map")]
    NoPrimitives,
    /// No posture with the needed sign could be found for a finger.
    #[error(
        "primitive {primitive:?}: no posture puts the {finger:?} on the {sign:?} side of the pen"
    )]
    NoPosture {
        /// The primitive (`None`: the first posture).
        primitive: Option<usize>,
        /// The finger.
        finger: Finger,
        /// The sign wanted.
        sign: Sign,
    },
    /// The primitive's targets could not be made.
    #[error("primitive {primitive}: {source}")]
    Sequence {
        /// The primitive.
        primitive: usize,
        /// The cause.
        source: SequenceError,
    },
    /// A target could not be synthesised.
    #[error("primitive {primitive:?}: target synthesis failed: {cause:?}")]
    Synthesis {
        /// The primitive (`None`: the first posture).
        primitive: Option<usize>,
        /// The cause.
        cause: SynthError,
    },
    /// The IK refused to start.
    #[error("primitive {primitive:?}: {source}")]
    Ik {
        /// The primitive (`None`: the first posture).
        primitive: Option<usize>,
        /// The cause.
        source: IkError,
    },
    /// No clear path for a move of the major finger: a crossover's or an attaching's join,
    /// or the move to a restarted solve.
    #[error("primitive {primitive}: no path around the pen for the major finger's move (a crossover's join or a restarted IK solve; the straight move reaches {straight_ratio:.1} x the collision bound)")]
    JoinBlocked {
        /// The primitive.
        primitive: usize,
        /// Largest collision ratio of the straight move.
        straight_ratio: f64,
    },
    /// The writhe could not be evaluated.
    #[error(transparent)]
    Topology(#[from] TopologyError),
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn synth_hand(
    params: [WmParams; 3],
    n1: usize,
    n2: usize,
    synthesis: &Synthesis,
    primitive: Option<usize>,
) -> Result<Vec<f64>, MappingError> {
    let cells = n1 * n2;
    let mut out = vec![0.0; 3 * cells];
    for f in Finger::ALL {
        let block = out
            .get_mut(f.index() * cells..(f.index() + 1) * cells)
            .unwrap_or(&mut []);
        synthesise_finger(&params[f.index()], n1, n2, synthesis, block)
            .map_err(|cause| MappingError::Synthesis { primitive, cause })?;
    }
    Ok(out)
}

fn as_array(p: &HandParams) -> [WmParams; 3] {
    [p.thumb, p.index, p.middle]
}

/// The contact goals of the fingers whose parameters in `params` are a peak-wm and that
/// `include` admits: the strand point at the peak's `px`, at the clearance guard's distance
/// plus the IK's margin (the distance the guard's rows aim at, so that goal and guard agree).
/// None without a guard (no contact distance is known then).
///
/// The point is kept [`CONTACT_END_MARGIN`] segments from either end of the strand: a peak
/// at `px = 1` (the human's thumb, fitted at the tip) asked of the robot's tip *vertex* makes
/// the fingertip press end-on into the pen, which has almost no writhe (measured on rs303:
/// tip on the pen, feature 1.2 to 1.9, read as apart). The pen has to cross under the pad.
fn contact_goals(
    params: &[WmParams; 3],
    include: &impl Fn(Finger) -> bool,
    n1: usize,
    cfg: &IkConfig,
) -> Vec<ContactGoal> {
    let Some(distances) = cfg.min_distance else {
        return Vec::new();
    };
    let last = n1.saturating_sub(1);
    Finger::ALL
        .into_iter()
        .filter(|f| include(*f))
        .filter_map(|f| match params[f.index()] {
            WmParams::Peak(p) => {
                let cell = denormalise(p.px, n1);
                let cell = if cell.is_finite() { cell } else { n1 as f64 };
                let cell = cell.clamp(CONTACT_END_MARGIN, n1 as f64 - CONTACT_END_MARGIN);
                let segment = (cell.floor().max(0.0) as usize).min(last);
                Some(ContactGoal {
                    point: StrandPoint {
                        finger: f,
                        segment,
                        fraction: cell - segment as f64,
                    },
                    distance: distances[f.index()] * (1.0 + cfg.collision_margin),
                })
            }
            WmParams::Span(_) => None,
        })
        .collect()
}

/// The goals of one solve for the fingers `fixed` admits, whose state is fixed at this
/// waypoint (the others are on their way between states): contact goals for those of them in
/// a peak-wm, feature goals (peak or span, [`FEATURE_MARGIN`] inside the thresholds) for all
/// of them.
fn goals_for(
    params: &[WmParams; 3],
    fixed: impl Fn(Finger) -> bool,
    n1: usize,
    cfg: &MappingConfig,
) -> Goals {
    let mut features = [None; 3];
    if let Some((low, high)) = cfg.classes {
        for f in Finger::ALL.into_iter().filter(|f| fixed(*f)) {
            features[f.index()] = Some(match params[f.index()] {
                WmParams::Peak(_) => FeatureGoal::AtMost(low / FEATURE_MARGIN),
                WmParams::Span(_) => FeatureGoal::AtLeast(high * FEATURE_MARGIN),
            });
        }
    }
    Goals {
        contacts: contact_goals(params, &fixed, n1, &cfg.ik),
        features,
    }
}

/// Runs one IK solve and reports it. A finger whose feature goal the solution misses is
/// restarted from a searched posture that meets it (its matrix nearest the target among
/// those), and the solve repeated from there; the repeat is kept when it meets more goals.
/// Only `repair` is restarted (`None`: any finger, for the first posture): a restart is a
/// jump of the finger's joints, and the straight move to it is checked against the pen only
/// for a primitive's major finger (by the join planner).
fn solve_to(
    model: &TopologyModel<'_>,
    target: &[f64],
    goals: &Goals,
    start: &HandState,
    cfg: &MappingConfig,
    primitive: Option<usize>,
    repair: Option<Finger>,
) -> Result<(HandState, StepReport), MappingError> {
    let ik = &cfg.ik;
    let run = |from: &HandState| {
        solve_with_goals(model, target, goals, from, ik)
            .map_err(|source| MappingError::Ik { primitive, source })
    };
    let (n1, n2) = (model.n1(), model.n2());
    let missed = |t: &[f64]| -> Vec<(Finger, FeatureGoal)> {
        Finger::ALL
            .into_iter()
            .filter_map(|f| goals.features[f.index()].map(|g| (f, g)))
            .filter(|(f, g)| !g.holds(finger_feature(t, *f, n1, n2)))
            .collect()
    };
    let mut out = run(start)?;
    let misses = missed(&out.writhe);
    if !misses.is_empty() {
        let cells = model.cells_per_finger();
        let mut restart = out.state.clone();
        let mut moved = false;
        for (f, goal) in misses
            .iter()
            .filter(|(f, _)| repair.is_none_or(|r| r == *f))
        {
            let block = target
                .get(f.index() * cells..(f.index() + 1) * cells)
                .unwrap_or(&[]);
            let sign = match regrasp_core::taxonomy::Sign::of(block.iter().sum::<f64>()) {
                Some(sign) => sign,
                None => continue,
            };
            // A contact start may lie as near the pen as the guard lets the IK go, and need
            // only be on the threshold itself: the contact goal then pulls it further in.
            let mut search = cfg.search;
            let wanted = match *goal {
                FeatureGoal::AtMost(v) => {
                    search.clearance = 1.0 + ik.collision_margin;
                    search.max_ratio = 1.0 - ik.collision_margin;
                    FeatureGoal::AtMost(v * FEATURE_MARGIN)
                }
                other => other,
            };
            if let Some((angles, _)) = find_finger_posture_for(
                model,
                *f,
                sign,
                &restart.angles,
                &ik.collision_bound,
                &search,
                Preference::TargetMeeting(block, wanted),
            ) {
                restart.angles = angles;
                moved = true;
            }
        }
        if moved {
            let again = run(&restart)?;
            if missed(&again.writhe).len() < misses.len() {
                out = again;
            }
        }
    }
    let t = norm(target);
    let report = StepReport {
        status: out.status.clone(),
        iterations: out.iterations,
        residual: out.residual,
        // The matrices' distance alone (`residual` is the whole objective, goals included).
        relative_residual: if t > 0.0 {
            norm(
                &target
                    .iter()
                    .zip(&out.writhe)
                    .map(|(a, b)| a - b)
                    .collect::<Vec<_>>(),
            ) / t
        } else {
            0.0
        },
        target: target.to_vec(),
        achieved: out.writhe.clone(),
        missed: missed(&out.writhe).len(),
    };
    Ok((out.state, report))
}

/// Sets every finger whose total-writhe sign is not `signs`' to a posture that has it: the
/// sign group's posture from the map when it has the sign at this pen and is clear of it,
/// else the searched posture whose matrix is nearest to the finger's block of `target` (the
/// matrix the IK will be asked for next). Returns the fingers changed.
fn reset_signs(
    model: &TopologyModel<'_>,
    state: &mut HandState,
    signs: SignPattern,
    target: &[f64],
    cfg: &MappingConfig,
    primitive: Option<usize>,
) -> Result<Vec<Finger>, MappingError> {
    let hand = model.hand();
    let measured = measured_signs(model, state)?;
    let mut changed = Vec::new();
    let cells = model.cells_per_finger();
    let mut block = vec![0.0; cells];
    for f in Finger::ALL {
        let want = signs.sign(f);
        if measured[f.index()] == Some(want) {
            continue;
        }
        let joints = &hand.finger(f).joints;
        let mut placed = false;
        if let Some(p) = map_posture(hand, signs) {
            let mut trial = state.clone();
            for &j in joints {
                if let (Some(a), Some(v)) = (trial.angles.get_mut(j), p.state.angles.get(j)) {
                    *a = *v;
                }
            }
            model.finger_writhe_into(&trial, f, &mut block)?;
            let w: f64 = block.iter().sum();
            let ratio = block
                .iter()
                .map(|v| v.abs() / cfg.ik.collision_bound[f.index()])
                .fold(0.0, f64::max);
            let contact = hand.finger(f).radius + hand.pen().radius;
            let clear = clearance_of(model, &trial, f)? >= cfg.search.clearance * contact;
            if Sign::of(w) == Some(want) && ratio < 1.0 && clear {
                *state = trial;
                placed = true;
            }
        }
        if !placed {
            let block = target
                .get(f.index() * cells..(f.index() + 1) * cells)
                .unwrap_or(&[]);
            let (angles, _) = find_finger_posture_for(
                model,
                f,
                want,
                &state.angles,
                &cfg.ik.collision_bound,
                &cfg.search,
                Preference::Target(block),
            )
            .ok_or(MappingError::NoPosture {
                primitive,
                finger: f,
                sign: want,
            })?;
            state.angles = angles;
        }
        changed.push(f);
    }
    Ok(changed)
}

/// Replaces `finger`'s joints in `state` by a searched posture with total-writhe sign `sign`
/// whose matrix is nearer to the finger's block of `target`, if the search finds one nearer
/// than the present joints. Returns whether it did.
fn prefer_target_start(
    model: &TopologyModel<'_>,
    state: &mut HandState,
    finger: Finger,
    sign: Sign,
    target: &[f64],
    cfg: &MappingConfig,
) -> Result<bool, MappingError> {
    let cells = model.cells_per_finger();
    let block = target
        .get(finger.index() * cells..(finger.index() + 1) * cells)
        .unwrap_or(&[]);
    let mut current = vec![0.0; cells];
    model.finger_writhe_into(state, finger, &mut current)?;
    let distance = |m: &[f64]| -> f64 { m.iter().zip(block).map(|(a, b)| (a - b) * (a - b)).sum() };
    let Some((angles, _)) = find_finger_posture_for(
        model,
        finger,
        sign,
        &state.angles,
        &cfg.ik.collision_bound,
        &cfg.search,
        Preference::Target(block),
    ) else {
        return Ok(false);
    };
    let trial = HandState {
        angles,
        pen: state.pen,
    };
    let mut found = vec![0.0; cells];
    model.finger_writhe_into(&trial, finger, &mut found)?;
    if distance(&found) < distance(&current) {
        *state = trial;
        return Ok(true);
    }
    Ok(false)
}

/// The states to insert so that the move of `major` from `from` to `to` keeps clear of the
/// pen: none when the straight move is clear, else a path planned around it
/// ([`plan_join`]). An IK step is short and almost always straight; but a solve that restarts
/// the major finger from a searched posture (`solve_to`'s repair) jumps its joints, and the
/// straight move to the restart can pass through the pen (measured on rs303's
/// Lift-and-Return: a 1.75 rad jump reaching 1.55 x eq. 18's bound). `min_feature`: the
/// finger is in a span-wm at both ends and must not be read as touching on the way.
fn connect(
    model: &TopologyModel<'_>,
    major: Finger,
    from: &HandState,
    to: &HandState,
    min_feature: Option<f64>,
    cfg: &MappingConfig,
    primitive: usize,
) -> Result<Vec<HandState>, MappingError> {
    let planned = plan_join(
        model,
        major,
        from,
        to,
        &cfg.ik.collision_bound,
        JoinLimits {
            min_distance: cfg.ik.min_distance.map(|d| d[major.index()]),
            min_feature,
        },
        &cfg.join,
    )?;
    match planned.path {
        JoinPath::Straight => Ok(Vec::new()),
        JoinPath::Planned(states) => Ok(states),
        JoinPath::NotFound => Err(MappingError::JoinBlocked {
            primitive,
            straight_ratio: planned.straight_ratio,
        }),
    }
}

/// Appends the states `connect` inserted before a move, as join waypoints of primitive `k`
/// (untimed: the speed limits time them).
fn push_vias(hand: &HandModel, waypoints: &mut Vec<Waypoint>, vias: Vec<HandState>, k: usize) {
    for via in vias {
        push_waypoint(
            hand,
            waypoints,
            via.angles,
            0.0,
            WaypointKind::Join,
            Some(k),
        );
    }
}

/// Appends a waypoint after the last one, its segment timed as the module docs say.
fn push_waypoint(
    hand: &HandModel,
    waypoints: &mut Vec<Waypoint>,
    angles: Vec<f64>,
    nominal: f64,
    kind: WaypointKind,
    primitive: Option<usize>,
) {
    let time = match waypoints.last() {
        None => 0.0,
        Some(prev) => {
            let needed = hand
                .joints()
                .iter()
                .zip(prev.angles.iter().zip(&angles))
                .map(|(spec, (a, b))| (b - a).abs() / spec.max_velocity)
                .fold(0.0, f64::max);
            prev.time + nominal.max(needed)
        }
    };
    waypoints.push(Waypoint {
        time,
        angles,
        kind,
        primitive,
    });
}

/// Maps `task` onto `hand` (see the module docs).
///
/// With a non-zero total-writhe weight ([`IkConfig::total_weight`]) the postures differ, and
/// a crossover's posture search or join can fail where the paper's objective alone succeeds
/// (found on a synthetic half of the Interdigital Step: a join blocked at 16 x the bound).
/// Then the whole task is mapped again with the weight 0, so the weight never makes a task
/// unmappable; the first error is returned if that fails too.
pub fn map_task(
    hand: &HandModel,
    task: &TaskModel,
    cfg: &MappingConfig,
) -> Result<Trajectory, MappingError> {
    match map_task_once(hand, task, cfg) {
        Err(e) if cfg.ik.total_weight != 0.0 => {
            let mut plain = cfg.clone();
            plain.ik.total_weight = 0.0;
            map_task_once(hand, task, &plain).map_err(|_| e)
        }
        other => other,
    }
}

fn map_task_once(
    hand: &HandModel,
    task: &TaskModel,
    cfg: &MappingConfig,
) -> Result<Trajectory, MappingError> {
    let (n1, n2) = (task.finger_segments, task.pen_segments);
    let first = task.primitives.first().ok_or(MappingError::NoPrimitives)?;

    // --- step 1: the first posture, pen pose free ---
    let signs0 = SignPattern::of_state(first.initial_state());
    let start = match map_posture(hand, signs0) {
        Some(p) => p,
        None => {
            let model = TopologyModel::new(hand, n1, n2, hand.pen().nominal, false)?;
            find_sign_posture(&model, signs0, &cfg.ik.collision_bound, &cfg.search)
                .map_err(|finger| MappingError::NoPosture {
                    primitive: None,
                    finger,
                    sign: signs0.sign(finger),
                })?
                .0
        }
    };
    let free = TopologyModel::new(hand, n1, n2, start.pen, cfg.free_pen_pose)?;
    let target0 = synth_hand(as_array(&first.skill.initial), n1, n2, &cfg.synthesis, None)?;
    // Each finger from the sign group's posture, or from a searched one nearer its target.
    let mut start_state = start.state.clone();
    let fixed = TopologyModel::new(hand, n1, n2, start.pen, false)?;
    for f in Finger::ALL {
        prefer_target_start(&fixed, &mut start_state, f, signs0.sign(f), &target0, cfg)?;
    }
    let goals0 = goals_for(&as_array(&first.skill.initial), |_| true, n1, cfg);
    let (state0, initial) = solve_to(&free, &target0, &goals0, &start_state, cfg, None, None)?;
    let pen = free.pen_pose(&state0);
    let model = TopologyModel::new(hand, n1, n2, pen, false)?;
    let mut current = HandState {
        angles: state0.angles,
        pen: [0.0; 6],
    };

    let mut waypoints = Vec::new();
    push_waypoint(
        hand,
        &mut waypoints,
        current.angles.clone(),
        0.0,
        WaypointKind::Initial,
        None,
    );
    let mut primitives = Vec::with_capacity(task.primitives.len());
    let mut previous_end = first.start;
    let steps = cfg.steps_per_phase;

    for (k, p) in task.primitives.iter().enumerate() {
        let mut reports = Vec::new();
        let mut sign_resets = Vec::new();
        // Gap: hold.
        if let Some(period) = cfg.frame_period {
            if p.start > previous_end {
                let hold = (p.start - previous_end) as f64 * period;
                push_waypoint(
                    hand,
                    &mut waypoints,
                    current.angles.clone(),
                    hold,
                    WaypointKind::Hold,
                    Some(k),
                );
            }
        }
        let first_waypoint = waypoints.len();
        let total_segments = match p.primitive() {
            Primitive::Crossover => 2 * (steps + 1) + 2,
            _ => 2 * steps + 3,
        };
        let nominal = match cfg.frame_period {
            Some(period) => {
                (p.end.saturating_sub(p.start).max(1)) as f64 * period / total_segments as f64
            }
            None => cfg.step_duration,
        };
        let major = p.finger();
        // The primitive's initial posture.
        let signs_i = SignPattern::of_state(p.initial_state());
        let initial_params = as_array(&p.skill.initial);
        let final_params = as_array(&p.skill.final_);
        let initial_target = synth_hand(initial_params, n1, n2, &cfg.synthesis, Some(k))?;
        sign_resets.extend(reset_signs(
            &model,
            &mut current,
            signs_i,
            &initial_target,
            cfg,
            Some(k),
        )?);
        // Recognition reads a contact below its low threshold: a finger in a span-wm at both
        // ends of a move keeps its feature above it, with the margin.
        let span_floor = cfg.classes.map(|(low, _)| low * FEATURE_MARGIN);
        if k > 0 || !sign_resets.is_empty() {
            let target = initial_target;
            let goals = goals_for(&initial_params, |_| true, n1, cfg);
            let (s, r) = solve_to(&model, &target, &goals, &current, cfg, Some(k), Some(major))?;
            // From the last waypoint (the previous primitive's end) to this start: the major
            // finger's state is the same at both.
            let start_floor =
                span_floor.filter(|_| matches!(initial_params[major.index()], WmParams::Span(_)));
            if let Some(last) = waypoints.last().map(|w| HandState {
                angles: w.angles.clone(),
                pen: current.pen,
            }) {
                push_vias(
                    hand,
                    &mut waypoints,
                    connect(&model, major, &last, &s, start_floor, cfg, k)?,
                    k,
                );
            }
            current = s;
            reports.push(r);
            push_waypoint(
                hand,
                &mut waypoints,
                current.angles.clone(),
                nominal,
                WaypointKind::PrimitiveStart,
                Some(k),
            );
        }

        let seq = major_sequence(
            p.primitive(),
            &initial_params[major.index()],
            &final_params[major.index()],
            n1,
            n2,
            &cfg.synthesis,
            steps,
        )
        .map_err(|source| MappingError::Sequence {
            primitive: k,
            source,
        })?;
        let cells = n1 * n2;
        // An intermediate target, and the contact goals of the minor fingers in contact (the
        // major finger is on its way between states: its matrix alone guides it).
        type Target = (Vec<f64>, Goals);
        let target_at = |major_matrix: &[f64], progress: f64| -> Result<Target, MappingError> {
            let mut params = [initial_params[0]; 3];
            for f in Finger::ALL {
                params[f.index()] = minor_params(
                    &initial_params[f.index()],
                    &final_params[f.index()],
                    progress,
                );
            }
            let mut t = synth_hand(params, n1, n2, &cfg.synthesis, Some(k))?;
            if let Some(block) = t.get_mut(major.index() * cells..(major.index() + 1) * cells) {
                block.copy_from_slice(major_matrix);
            }
            // The major finger's state is fixed at the primitive's ends, and throughout a
            // crossover (span-wm from S_i to S_m: only its sign changes, through the zero-wm;
            // without the goal the IK let the rs303 middle graze the pen on its way, which
            // recognition rightly read as an attaching and a detaching).
            let major_fixed =
                progress <= 0.0 || progress >= 1.0 || p.primitive() == Primitive::Crossover;
            Ok((
                t,
                goals_for(&params, |f| f != major || major_fixed, n1, cfg),
            ))
        };
        // Targets solved forward from the current posture, and (crossover, attaching) targets
        // solved backward from the final posture, each with the minor fingers' progress.
        let mut forward: Vec<(Vec<f64>, f64)> = Vec::new();
        let mut backward: Vec<(Vec<f64>, f64)> = Vec::new();
        match p.primitive() {
            Primitive::Detaching => {
                let nf = seq.forward.len().max(1) as f64;
                for (i, m) in seq.forward.iter().enumerate() {
                    forward.push((m.clone(), (i + 1) as f64 / nf));
                }
            }
            Primitive::Crossover => {
                let nf = seq.forward.len().max(1) as f64;
                for (i, m) in seq.forward.iter().enumerate() {
                    forward.push((m.clone(), 0.5 * (i + 1) as f64 / nf));
                }
                let nb = seq.backward.len().max(1) as f64;
                for (i, m) in seq.backward.iter().enumerate() {
                    backward.push((m.clone(), 1.0 - 0.5 * (i + 1) as f64 / nb));
                }
            }
            Primitive::Attaching => {
                // "The same algorithm as detaching, in the reversed direction": the detaching
                // P_j -> S_i solved from the final contact posture, then run backward. Leaving
                // a contact is what the IK does well (the finger starts where the writhe
                // responds to it); approaching from afar is not (a far finger's Jacobian is
                // small and its residual landscape flat).
                let det = major_sequence(
                    Primitive::Detaching,
                    &final_params[major.index()],
                    &initial_params[major.index()],
                    n1,
                    n2,
                    &cfg.synthesis,
                    steps,
                )
                .map_err(|source| MappingError::Sequence {
                    primitive: k,
                    source,
                })?;
                let nb = det.forward.len().max(1) as f64;
                for (i, m) in det.forward.iter().enumerate() {
                    backward.push((m.clone(), 1.0 - (i + 1) as f64 / nb));
                }
            }
        }
        // A crossover's major finger is in a span-wm all along; a detaching's changes type.
        let forward_floor = span_floor.filter(|_| p.primitive() == Primitive::Crossover);
        for (m, progress) in &forward {
            let (target, goals) = target_at(m, *progress)?;
            let (s, r) = solve_to(&model, &target, &goals, &current, cfg, Some(k), Some(major))?;
            push_vias(
                hand,
                &mut waypoints,
                connect(&model, major, &current, &s, forward_floor, cfg, k)?,
                k,
            );
            current = s;
            reports.push(r);
            push_waypoint(
                hand,
                &mut waypoints,
                current.angles.clone(),
                nominal,
                WaypointKind::Step,
                Some(k),
            );
        }
        let mut join = None;
        if !backward.is_empty() {
            // The final posture. A crossover's major finger comes from the final sign group's
            // side; an attaching's from the start nearest its contact target.
            let signs_f = SignPattern::of_state(p.final_state());
            let mut fin = current.clone();
            let target = synth_hand(final_params, n1, n2, &cfg.synthesis, Some(k))?;
            if p.primitive() == Primitive::Crossover {
                sign_resets.extend(reset_signs(
                    &model,
                    &mut fin,
                    signs_f,
                    &target,
                    cfg,
                    Some(k),
                )?);
            } else {
                prefer_target_start(&model, &mut fin, major, signs_f.sign(major), &target, cfg)?;
            }
            let goals = goals_for(&final_params, |_| true, n1, cfg);
            let (final_state, final_report) =
                solve_to(&model, &target, &goals, &fin, cfg, Some(k), Some(major))?;
            let mut back_states = Vec::with_capacity(backward.len());
            let mut back = final_state.clone();
            for (m, progress) in &backward {
                let (target, goals) = target_at(m, *progress)?;
                let (s, r) = solve_to(&model, &target, &goals, &back, cfg, Some(k), Some(major))?;
                back = s.clone();
                back_states.push(s);
                reports.push(r);
            }
            // The final posture was solved from afar; the first backward solve from it may
            // have found a contact posture the final solve missed (its feature goals keep the
            // IK from crossing a ridge of the feature). Polish the final from there.
            let (final_state, final_report) = match back_states.first() {
                Some(near) if final_report.missed > 0 => {
                    let (s2, r2) =
                        solve_to(&model, &target, &goals, near, cfg, Some(k), Some(major))?;
                    if r2.missed < final_report.missed {
                        (s2, r2)
                    } else {
                        (final_state, final_report)
                    }
                }
                _ => (final_state, final_report),
            };
            reports.push(final_report);
            // The join: the current posture to the backward path's far end, around the pen.
            if let Some(meet) = back_states.last() {
                let planned = plan_join(
                    &model,
                    major,
                    &current,
                    meet,
                    &cfg.ik.collision_bound,
                    JoinLimits {
                        min_distance: cfg.ik.min_distance.map(|d| d[major.index()]),
                        min_feature: span_floor,
                    },
                    &cfg.join,
                )?;
                let inserted = match &planned.path {
                    JoinPath::Straight => Vec::new(),
                    JoinPath::Planned(states) => states.clone(),
                    JoinPath::NotFound => {
                        return Err(MappingError::JoinBlocked {
                            primitive: k,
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
                    push_waypoint(
                        hand,
                        &mut waypoints,
                        s.angles.clone(),
                        0.0,
                        WaypointKind::Join,
                        Some(k),
                    );
                }
                join = Some(JoinReport {
                    straight_ratio: planned.straight_ratio,
                    path_ratio: planned.path_ratio,
                    inserted: inserted.len(),
                    nodes: planned.nodes,
                    max_joint_change,
                });
            }
            // The backward path run forward, each move checked as the forward steps are (the
            // span floor again only for a crossover: an attaching's major finger turns to a
            // contact somewhere along it).
            let mut previous: Option<&HandState> = back_states.last();
            for (n, s) in back_states.iter().rev().enumerate() {
                if let Some(from) = previous.filter(|_| n > 0) {
                    push_vias(
                        hand,
                        &mut waypoints,
                        connect(&model, major, from, s, forward_floor, cfg, k)?,
                        k,
                    );
                }
                push_waypoint(
                    hand,
                    &mut waypoints,
                    s.angles.clone(),
                    nominal,
                    WaypointKind::Step,
                    Some(k),
                );
                previous = Some(s);
            }
            if let Some(from) = back_states.first() {
                push_vias(
                    hand,
                    &mut waypoints,
                    connect(&model, major, from, &final_state, forward_floor, cfg, k)?,
                    k,
                );
            }
            push_waypoint(
                hand,
                &mut waypoints,
                final_state.angles.clone(),
                nominal,
                WaypointKind::PrimitiveEnd,
                Some(k),
            );
            current = final_state;
        }
        primitives.push(PrimitiveMapping {
            index: k,
            primitive: p.primitive(),
            finger: major,
            first_waypoint,
            last_waypoint: waypoints.len().saturating_sub(1),
            steps: reports,
            join,
            sign_resets,
        });
        previous_end = p.end;
    }
    // Settle: hold the last posture long enough for the servos to arrive and for the last
    // state to be the one read (recognition debounces, the monitor needs samples).
    if let Some(last) = waypoints.last().map(|w| w.angles.clone()) {
        push_waypoint(
            hand,
            &mut waypoints,
            last,
            cfg.settle,
            WaypointKind::Hold,
            task.primitives.len().checked_sub(1),
        );
    }
    Ok(Trajectory {
        pen,
        waypoints,
        initial,
        primitives,
    })
}

impl Trajectory {
    /// Duration, seconds.
    pub fn duration(&self) -> f64 {
        self.waypoints.last().map(|w| w.time).unwrap_or(0.0)
    }

    /// The joint angles at time `t` (straight segments between waypoints; clamped to the ends).
    pub fn sample(&self, t: f64) -> Vec<f64> {
        let (Some(first), Some(last)) = (self.waypoints.first(), self.waypoints.last()) else {
            return Vec::new();
        };
        if t <= first.time {
            return first.angles.clone();
        }
        for pair in self.waypoints.windows(2) {
            if let [a, b] = pair {
                if t <= b.time {
                    let dt = b.time - a.time;
                    let s = if dt > 0.0 { (t - a.time) / dt } else { 1.0 };
                    return a
                        .angles
                        .iter()
                        .zip(&b.angles)
                        .map(|(x, y)| x + s * (y - x))
                        .collect();
                }
            }
        }
        last.angles.clone()
    }

    /// The largest `|dq_k / dt| / v_max_k` over all segments (at most 1 when every speed
    /// limit holds).
    pub fn max_speed_ratio(&self, hand: &HandModel) -> f64 {
        self.waypoints
            .windows(2)
            .map(|pair| match pair {
                [a, b] => {
                    let dt = b.time - a.time;
                    hand.joints()
                        .iter()
                        .zip(a.angles.iter().zip(&b.angles))
                        .map(|(spec, (x, y))| {
                            let d = (y - x).abs();
                            if d == 0.0 {
                                0.0
                            } else if dt > 0.0 {
                                d / dt / spec.max_velocity
                            } else {
                                f64::INFINITY
                            }
                        })
                        .fold(0.0, f64::max)
                }
                _ => 0.0,
            })
            .fold(0.0, f64::max)
    }

    /// The worst collision ratio (largest `|cell| / sigma`, eq. 18) and the worst clearance
    /// ratio (smallest segment distance over its guard distance; infinite without `min_distance`)
    /// along the whole trajectory, straight segments sampled every `resolution` radians (max
    /// joint change).
    pub fn worst_along(
        &self,
        hand: &HandModel,
        n1: usize,
        n2: usize,
        collision_bound: &[f64; 3],
        min_distance: Option<[f64; 3]>,
        resolution: f64,
    ) -> Result<(f64, f64), TopologyError> {
        let model = TopologyModel::new(hand, n1, n2, self.pen, false)?;
        let sigma = crate::ik::solve::bound_vector(&model, collision_bound);
        let mut t = vec![0.0; model.dimension()];
        let mut d = vec![0.0; 3 * n1];
        let (mut worst_ratio, mut worst_clearance) = (0.0f64, f64::INFINITY);
        for pair in self.waypoints.windows(2) {
            let [a, b] = pair else { continue };
            let change = a
                .angles
                .iter()
                .zip(&b.angles)
                .map(|(x, y)| (y - x).abs())
                .fold(0.0, f64::max);
            let n = (change / resolution.max(1e-9)).ceil().max(1.0) as usize;
            for i in 0..=n {
                let s = i as f64 / n as f64;
                let angles: Vec<f64> = a
                    .angles
                    .iter()
                    .zip(&b.angles)
                    .map(|(x, y)| x + s * (y - x))
                    .collect();
                let state = HandState {
                    angles,
                    pen: [0.0; 6],
                };
                model.writhe_into(&state, &mut t)?;
                worst_ratio = worst_ratio.max(crate::ik::solve::collision_ratio(&t, &sigma));
                if let Some(md) = min_distance {
                    model.clearance_into(&state, &mut d)?;
                    for f in Finger::ALL {
                        for k in 0..n1 {
                            if let Some(v) = d.get(f.index() * n1 + k) {
                                worst_clearance = worst_clearance.min(v / md[f.index()]);
                            }
                        }
                    }
                }
            }
        }
        Ok((worst_ratio, worst_clearance))
    }

    /// The primitive's waypoints.
    pub fn primitive_waypoints(&self, index: usize) -> &[Waypoint] {
        match self.primitives.get(index) {
            Some(p) => self
                .waypoints
                .get(p.first_waypoint..=p.last_waypoint)
                .unwrap_or(&[]),
            None => &[],
        }
    }

    /// The writhe matrices `t` of every waypoint (for plots and the round trip).
    pub fn writhe_at_waypoints(
        &self,
        hand: &HandModel,
        n1: usize,
        n2: usize,
    ) -> Result<Vec<Vec<f64>>, TopologyError> {
        let model = TopologyModel::new(hand, n1, n2, self.pen, false)?;
        self.waypoints
            .iter()
            .map(|w| {
                model.writhe(&HandState {
                    angles: w.angles.clone(),
                    pen: [0.0; 6],
                })
            })
            .collect()
    }
}
