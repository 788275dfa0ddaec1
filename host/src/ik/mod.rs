//! Inverse kinematics in topology space (paper section 6.2.1): find the hand's generalised
//! coordinate `r` (joint angles, and the pen's pose relative to the hand when enabled) whose
//! writhe matrices against the pen, `t(r)`, match a target `t_d` synthesised from skill
//! parameters.
//!
//! - [`topology`]: `t(r)` (eq. 14) and its Jacobian (eq. 16), exact by automatic
//!   differentiation of the core's writhe ([`dual`]) or by central differences;
//! - [`qp`]: one damped least-squares step (eq. 17) with the collision bound (eq. 18) and the
//!   limits (eq. 19) as QP constraints;
//! - [`solve`](mod@solve): the iteration, its stop rule (section 7.3.1) and typed outcome;
//! - [`target`]: synthesised targets and the collision bound sigma;
//! - [`postures`]: initial postures per sign group (section 6.2.2).

pub mod clearance;
pub mod dual;
pub mod postures;
pub mod qp;
pub mod solve;
pub mod target;
pub mod topology;

pub use solve::{
    finger_feature, solve, solve_with_goals, ContactGoal, FeatureGoal, Goals, IkConfig, IkError,
    IkIterate, IkOutcome, IkStatus, JacobianMethod, StallReason,
};
pub use target::{collision_bounds, synthesise_hand, Synthesis};
pub use topology::{
    CentralSteps, Coordinate, HandState, Layout, StrandPoint, TopologyError, TopologyModel,
};
