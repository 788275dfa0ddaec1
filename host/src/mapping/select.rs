//! Choosing the mapping by its round trip: the task is mapped with the recognition goals
//! ([`MappingConfig::for_hand`]: contact goals and feature goals beside the writhe target) and,
//! if that trajectory is not safe or its round trip diverges, with the paper's objective alone
//! ([`MappingConfig::paper_objective`]). The first variant that is safe (eq. 18 and the
//! clearance guard hold along every straight segment, not only at the waypoints) and whose
//! round trip holds is taken; otherwise the first safe one, so that `regrasp plan` reports
//! the divergence of a plan that could be run; otherwise the first.
//!
//! Why two: the goals make fingers touch the pen the way recognition reads a contact (the
//! round trip holds on more sequences and hands), but they also park fingers at the guard
//! distance, where a straight joint-space move between two such postures can cut the
//! guard's corner (measured: 0.91 of the guard distance on the quad hand's Interdigital
//! Step). The round trip is the acceptance test; both variants are the same algorithm with
//! different weights, and the report names the one used.

use super::roundtrip::{round_trip, RoundTrip, RoundTripError, Verdict};
use super::trajectory::{map_task, MappingConfig, MappingError, Trajectory};
use crate::hand::HandModel;
use crate::recognize::Options;
use crate::task::TaskModel;

/// Which objective produced the chosen trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Writhe target with contact and feature goals.
    RecognitionGoals,
    /// The paper's writhe objective (with the total-writhe weight) alone.
    PaperObjective,
}

/// The chosen mapping.
pub struct Selected {
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Its round trip.
    pub round_trip: RoundTrip,
    /// Which variant it is.
    pub variant: Variant,
    /// Whether eq. 18 and the clearance guard hold along the whole trajectory.
    pub safe: bool,
}

/// Why no mapping could be chosen.
#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    /// Every variant failed to map; the first variant's error.
    #[error(transparent)]
    Mapping(#[from] MappingError),
    /// The round trip could not be run.
    #[error(transparent)]
    RoundTrip(#[from] RoundTripError),
}

/// Resolution of the safety check along straight segments, radians of the largest joint
/// change between samples.
const SAFETY_RESOLUTION: f64 = 0.01;

/// Maps `task` with each variant of `base` (see the module docs) and returns the one chosen.
/// `rate_hz` and `options` are the round trip's (see [`round_trip`]).
pub fn map_verified(
    hand: &HandModel,
    task: &TaskModel,
    base: &MappingConfig,
    rate_hz: f64,
    options: &Options,
) -> Result<Selected, SelectError> {
    let variants = [
        (Variant::RecognitionGoals, base.clone()),
        (Variant::PaperObjective, base.paper_objective()),
    ];
    let (n1, n2) = (task.finger_segments, task.pen_segments);
    let mut candidates: Vec<Selected> = Vec::new();
    let mut first_error = None;
    for (variant, cfg) in variants {
        let trajectory = match map_task(hand, task, &cfg) {
            Ok(t) => t,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        let safe = trajectory
            .worst_along(
                hand,
                n1,
                n2,
                &cfg.ik.collision_bound,
                cfg.ik.min_distance,
                SAFETY_RESOLUTION,
            )
            .is_ok_and(|(ratio, clearance)| ratio <= 1.0 && clearance >= 1.0 - 1e-6);
        let round_trip = round_trip(hand, &trajectory, task, rate_hz, options)?;
        let done = safe && round_trip.verdict == Verdict::Same;
        candidates.push(Selected {
            trajectory,
            round_trip,
            variant,
            safe,
        });
        if done {
            break;
        }
    }
    let pick = candidates
        .iter()
        .position(|c| c.safe && c.round_trip.verdict == Verdict::Same)
        .or_else(|| candidates.iter().position(|c| c.safe))
        .unwrap_or(0);
    if candidates.is_empty() {
        return Err(first_error.map_or_else(
            || SelectError::Mapping(MappingError::NoPrimitives),
            SelectError::Mapping,
        ));
    }
    Ok(candidates.swap_remove(pick))
}
