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
use regrasp_core::taxonomy::{Finger, Sign};

use super::intermediate::SequenceError;
use super::path::{StepReport, Trajectory, WaypointKind};
use super::primitive::PrimitiveMapper;
use super::solve::{as_array, goals_for, prefer_target_start, solve_to, synth_hand};
use super::waypoints::WaypointBuilder;
use crate::hand::pen::PenPose;
use crate::hand::{HandModel, SignPattern};
use crate::ik::postures::{find_sign_posture, map_posture, PostureSearch};
use crate::ik::{HandState, IkConfig, IkError, Synthesis, TopologyError, TopologyModel};
use crate::mapping::join::JoinPlanner;
use crate::task::{TaskModel, TaskPrimitive};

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
/// the IK closes the gap before it shapes the matrix (see [`crate::ik::solve_with_goals`] and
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
    /// them to this hand ([`crate::hand::contact::contact_thresholds`]); the mapping keeps fingers whose state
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
            classes: Some(crate::hand::contact::contact_thresholds(hand)),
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

/// The first posture (step 1 of the module docs): the sign group's posture of the first
/// primitive's initial state, each finger from it or from a searched posture nearer its
/// target, solved toward the first skill parameters with the pen pose free.
struct FirstPosture {
    /// The solved posture.
    state: HandState,
    /// Where the solve put the pen, in the hand frame; it stays there for the whole task.
    pen: PenPose,
    /// The solve's report.
    report: StepReport,
}

fn first_posture(
    hand: &HandModel,
    first: &TaskPrimitive,
    (n1, n2): (usize, usize),
    cfg: &MappingConfig,
) -> Result<FirstPosture, MappingError> {
    let signs = SignPattern::of_state(first.initial_state());
    let start = match map_posture(hand, signs) {
        Some(p) => p,
        None => {
            let model = TopologyModel::new(hand, n1, n2, hand.pen().nominal, false)?;
            find_sign_posture(&model, signs, &cfg.ik.collision_bound, &cfg.search)
                .map_err(|finger| MappingError::NoPosture {
                    primitive: None,
                    finger,
                    sign: signs.sign(finger),
                })?
                .0
        }
    };
    let free = TopologyModel::new(hand, n1, n2, start.pen, cfg.free_pen_pose)?;
    let target = synth_hand(as_array(&first.skill.initial), n1, n2, &cfg.synthesis, None)?;
    let mut start_state = start.state.clone();
    let fixed = TopologyModel::new(hand, n1, n2, start.pen, false)?;
    for f in Finger::ALL {
        prefer_target_start(&fixed, &mut start_state, f, signs.sign(f), &target, cfg)?;
    }
    let goals = goals_for(&as_array(&first.skill.initial), |_| true, n1, cfg);
    let (state, report) = solve_to(&free, &target, &goals, &start_state, cfg, None, None)?;
    let pen = free.pen_pose(&state);
    Ok(FirstPosture {
        state: HandState {
            angles: state.angles,
            pen: [0.0; 6],
        },
        pen,
        report,
    })
}

/// One mapping of `task` with `cfg` (see [`map_task`] for the retry around it): the first
/// posture, then each primitive from where the one before ended ([`PrimitiveMapper`]), with
/// the demonstration's gaps as holds and a settling hold at the end.
fn map_task_once(
    hand: &HandModel,
    task: &TaskModel,
    cfg: &MappingConfig,
) -> Result<Trajectory, MappingError> {
    let (n1, n2) = (task.finger_segments, task.pen_segments);
    let first = task.primitives.first().ok_or(MappingError::NoPrimitives)?;
    let FirstPosture {
        state: mut current,
        pen,
        report: initial,
    } = first_posture(hand, first, (n1, n2), cfg)?;
    let model = TopologyModel::new(hand, n1, n2, pen, false)?;

    let mut waypoints = WaypointBuilder::new(hand, &model, cfg);
    waypoints.push(current.angles.clone(), 0.0, WaypointKind::Initial, None);
    let mapper = PrimitiveMapper {
        model: &model,
        cfg,
        segments: (n1, n2),
    };
    let mut primitives = Vec::with_capacity(task.primitives.len());
    let mut previous_end = first.start;
    for (k, p) in task.primitives.iter().enumerate() {
        // A gap between primitives in the demonstration: hold.
        if let Some(period) = cfg.frame_period {
            if p.start > previous_end {
                let hold = (p.start - previous_end) as f64 * period;
                waypoints.push(current.angles.clone(), hold, WaypointKind::Hold, Some(k));
            }
        }
        primitives.push(mapper.map(&mut waypoints, &mut current, k, p)?);
        previous_end = p.end;
    }
    // Settle: hold the last posture long enough for the servos to arrive and for the last
    // state to be the one read (recognition debounces, the monitor needs samples).
    if let Some(last) = waypoints.last_state() {
        waypoints.push(
            last.angles,
            cfg.settle,
            WaypointKind::Hold,
            task.primitives.len().checked_sub(1),
        );
    }
    Ok(Trajectory {
        pen,
        waypoints: waypoints.finish(),
        initial,
        primitives,
    })
}
