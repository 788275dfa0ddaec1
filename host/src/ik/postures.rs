//! Initial postures per sign group (section 6.2.2, figure 12).
//!
//! The IK of section 6.2.1 cannot move a finger to the other side of the pen: that would
//! pass the finger through it, which eq. 18 forbids. So each solve starts from a posture whose
//! three total-writhe signs already match the target's state ("it is only needed to have the
//! same correspondence of the sign of all writhe matrices with states it represented"). A
//! hand's map may list one per sign group ([`crate::hand::SignPosture`]); otherwise
//! [`find_sign_posture`] searches for one.
//!
//! The search is separable: with the pen fixed, a finger's matrix depends only on that
//! finger's joints, so each of thumb, index and middle is sampled on its own (uniformly within
//! its joint limits, a fixed seed so the result is reproducible), keeping, among the samples
//! whose total writhe has the wanted sign with `|w| >= min_writhe`, the one that comes closest
//! to the pen (largest `|cell| / sigma`) while staying within `max_ratio` of the collision
//! bound and `clearance` contact distances from the pen's axis: near contact, so that the IK
//! starts where the writhe responds to the joints, and clear of the pen. Joints of other
//! fingers stay at zero.

use regrasp_core::taxonomy::{Finger, Sign};

use super::solve::{finger_feature, FeatureGoal};
use super::topology::{HandState, TopologyError, TopologyModel};
use crate::hand::pen::PenPose;
use crate::hand::{HandModel, SignPattern};

/// A starting state for the IK and the pen pose it was made for.
#[derive(Clone, Debug, PartialEq)]
pub struct StartPosture {
    /// The state (pen offset zero relative to `pen`).
    pub state: HandState,
    /// The pen pose the posture's signs hold for (the IK's pen base).
    pub pen: PenPose,
}

/// The map's posture for `signs`, if any.
pub fn map_posture(hand: &HandModel, signs: SignPattern) -> Option<StartPosture> {
    hand.posture(signs).map(|p| StartPosture {
        state: HandState {
            angles: p.joints.clone(),
            pen: [0.0; 6],
        },
        pen: p.pen,
    })
}

/// The sign of each finger's total writhe in state `s` (`None` for an exact zero).
pub fn measured_signs(
    model: &TopologyModel<'_>,
    s: &HandState,
) -> Result<[Option<Sign>; 3], TopologyError> {
    let totals = model.totals(s)?;
    Ok(totals.map(Sign::of))
}

/// True when the measured signs of `s` are `signs`.
pub fn has_signs(
    model: &TopologyModel<'_>,
    s: &HandState,
    signs: SignPattern,
) -> Result<bool, TopologyError> {
    let m = measured_signs(model, s)?;
    Ok(Finger::ALL
        .iter()
        .all(|f| m[f.index()] == Some(signs.sign(*f))))
}

/// Settings of [`find_sign_posture`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostureSearch {
    /// Samples per finger.
    pub samples: usize,
    /// Largest `|cell| / sigma` allowed (below 1: the finger keeps clear of the pen).
    pub max_ratio: f64,
    /// Smallest `|w|` accepted (a clear sign, not rounding).
    pub min_writhe: f64,
    /// Every finger segment's axis must be at least this many contact distances (finger
    /// radius + pen radius) from the pen's axis: the clearance guard of the IK
    /// ([`super::clearance`]) with room to spare.
    pub clearance: f64,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for PostureSearch {
    fn default() -> Self {
        Self {
            samples: 3000,
            max_ratio: 0.7,
            min_writhe: 0.05,
            clearance: 1.2,
            seed: 0x005e_ed0f_9a1d,
        }
    }
}

/// SplitMix64: a tiny deterministic generator (reproducible postures need no more).
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What the search found for one finger.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerFound {
    /// Total writhe of the best sample.
    pub writhe: f64,
    /// Its largest `|cell| / sigma`.
    pub ratio: f64,
}

/// What a posture search prefers among the samples with the right sign.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Preference<'a> {
    /// The closest approach to the pen within the bound (no target known).
    ClosestApproach,
    /// The finger's matrix nearest (Euclidean) to this target matrix (`n1 x n2`): the best
    /// start for an IK toward it.
    Target(&'a [f64]),
    /// As `Target`, among the samples whose contact feature meets the goal only (a start
    /// recognition reads in the wanted state, see [`super::solve::solve_with_goals`]).
    TargetMeeting(&'a [f64], FeatureGoal),
}

/// Searches joint angles for one finger so that its total writhe has sign `sign` against the
/// model's pen (see the module docs), starting from the angles `base` (other joints are left
/// as they are). Returns the angles (all joints) and what was found, or `None`.
pub fn find_finger_posture(
    model: &TopologyModel<'_>,
    finger: Finger,
    sign: Sign,
    base: &[f64],
    sigma: &[f64; 3],
    search: &PostureSearch,
) -> Option<(Vec<f64>, FingerFound)> {
    find_finger_posture_for(
        model,
        finger,
        sign,
        base,
        sigma,
        search,
        Preference::ClosestApproach,
    )
}

/// [`find_finger_posture`] with a choice of what to prefer.
pub fn find_finger_posture_for(
    model: &TopologyModel<'_>,
    finger: Finger,
    sign: Sign,
    base: &[f64],
    sigma: &[f64; 3],
    search: &PostureSearch,
    preference: Preference<'_>,
) -> Option<(Vec<f64>, FingerFound)> {
    let hand = model.hand();
    let joints = hand.finger(finger).joints.clone();
    let mut rng = SplitMix(search.seed ^ (finger.index() as u64 + 1).wrapping_mul(0x9E37));
    let mut block = vec![0.0; model.cells_per_finger()];
    let mut best: Option<(f64, Vec<f64>, FingerFound)> = None;
    let contact = hand.finger(finger).radius + hand.pen().radius;
    for _ in 0..search.samples {
        let mut trial = base.to_vec();
        for &j in &joints {
            if let (Some(spec), Some(a)) = (hand.joints().get(j), trial.get_mut(j)) {
                *a = spec.lower + (spec.upper - spec.lower) * rng.next_f64();
            }
        }
        let s = HandState {
            angles: trial,
            pen: [0.0; 6],
        };
        if model.finger_writhe_into(&s, finger, &mut block).is_err() {
            continue;
        }
        let w: f64 = block.iter().sum();
        let ratio = block
            .iter()
            .map(|v| v.abs() / sigma[finger.index()])
            .fold(0.0, f64::max);
        if Sign::of(w) != Some(sign) || w.abs() < search.min_writhe || ratio > search.max_ratio {
            continue;
        }
        if clearance_of(model, &s, finger).is_ok_and(|d| d < search.clearance * contact) {
            continue;
        }
        if let Preference::TargetMeeting(_, goal) = preference {
            // The feature of this finger's block alone (laid out as the first finger's).
            if !goal.holds(finger_feature(
                &block,
                Finger::Thumb,
                model.n1(),
                model.n2(),
            )) {
                continue;
            }
        }
        // Without a target, the closest approach within the bound: a start near contact gives
        // the IK a large Jacobian (a far finger's writhe hardly changes with its joints).
        let score = match preference {
            Preference::ClosestApproach => ratio,
            Preference::Target(t) | Preference::TargetMeeting(t, _) => -block
                .iter()
                .zip(t)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>(),
        };
        if best
            .as_ref()
            .is_none_or(|(best_score, _, _)| score > *best_score)
        {
            best = Some((score, s.angles, FingerFound { writhe: w, ratio }));
        }
    }
    best.map(|(_, angles, found)| (angles, found))
}

/// Searches a posture with total-writhe signs `signs` for the pen at the model's base pose
/// (see the module docs). `sigma` is the collision bound per finger. Returns the posture and
/// what was found per finger, or the first finger no sample satisfied.
pub fn find_sign_posture(
    model: &TopologyModel<'_>,
    signs: SignPattern,
    sigma: &[f64; 3],
    search: &PostureSearch,
) -> Result<(StartPosture, [FingerFound; 3]), Finger> {
    let mut angles = model.hand().zero_angles();
    let mut found = [FingerFound {
        writhe: 0.0,
        ratio: 0.0,
    }; 3];
    for f in Finger::ALL {
        let (a, info) =
            find_finger_posture(model, f, signs.sign(f), &angles, sigma, search).ok_or(f)?;
        angles = a;
        found[f.index()] = info;
    }
    Ok((
        StartPosture {
            state: HandState {
                angles,
                pen: [0.0; 6],
            },
            pen: *model.pen_base(),
        },
        found,
    ))
}

/// The smallest distance of `finger`'s resampled segments from the pen's axis in state `s`.
pub fn clearance_of(
    model: &TopologyModel<'_>,
    s: &HandState,
    finger: Finger,
) -> Result<f64, TopologyError> {
    let mut d = vec![0.0; 3 * model.n1()];
    model.clearance_into(s, &mut d)?;
    Ok(
        d.get(finger.index() * model.n1()..(finger.index() + 1) * model.n1())
            .unwrap_or(&[])
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min),
    )
}
