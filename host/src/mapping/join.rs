//! Joining a crossover's two halves (section 6.2.3) without passing through the pen.
//!
//! The paper connects the forward half (`S_i -> S_m`) with the reversed backward half
//! (`S_j -> S_m`) directly: both end near the zero-wm. But the two meeting postures lie on
//! opposite sides of the pen (that is what a crossover is), so the straight joint-space move
//! between them generally sweeps the finger through it. On the real hand the finger has to go
//! around the pen's end, which a straight line in joint space rarely does.
//!
//! [`plan_join`] keeps the straight move when it stays within the collision bound of eq. 18
//! along the whole way, and otherwise searches a path with RRT-Connect (Kuffner and LaValle,
//! 2000) in the joint space of the major finger: two trees grown from both postures toward
//! random samples within the joint limits, joined when a straight edge connects them, then
//! shortened by random shortcuts. The other fingers move linearly along the path's progress.
//! A configuration is free when every cell of the major finger's writhe matrix is within the
//! collision bound and (with the IK's clearance guard) its segments keep their distance from
//! the pen's axis; an edge is free when its points, `edge_resolution` radians apart (2 mm at
//! a finger's length, far below the contact distance of about 14 mm a crossing would have to
//! come within), all are. The sampler is seeded: the same inputs give the same path.

use regrasp_core::taxonomy::Finger;

use crate::ik::solve::block_feature;
use crate::ik::{HandState, TopologyError, TopologyModel};

/// Settings of the join planner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JoinPlanner {
    /// Most nodes grown (both trees) before giving up.
    pub max_nodes: usize,
    /// Longest tree edge, radians (max norm over the finger's joints).
    pub step: f64,
    /// Spacing of the checked points along an edge, radians (max norm).
    pub edge_resolution: f64,
    /// Shortcut attempts on the found path.
    pub shortcuts: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for JoinPlanner {
    fn default() -> Self {
        Self {
            max_nodes: 3000,
            step: 0.15,
            edge_resolution: 0.02,
            shortcuts: 60,
            seed: 0x6a6f_696e,
        }
    }
}

/// How a join was made.
#[derive(Clone, Debug, PartialEq)]
pub enum JoinPath {
    /// The straight move was clear.
    Straight,
    /// A planned path, as the intermediate states (endpoints excluded).
    Planned(Vec<HandState>),
    /// The straight move is blocked and no path was found within the budget.
    NotFound,
}

/// The result of [`plan_join`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedJoin {
    /// The path.
    pub path: JoinPath,
    /// Largest `|cell| / sigma` of the major finger along the straight move.
    pub straight_ratio: f64,
    /// Largest `|cell| / sigma` of all three fingers along the path taken (checked at
    /// `edge_resolution`).
    pub path_ratio: f64,
    /// Nodes the planner grew (0 for a straight join).
    pub nodes: usize,
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Checker<'a, 'h> {
    model: &'a TopologyModel<'h>,
    finger: Finger,
    joints: Vec<usize>,
    from: &'a HandState,
    to: &'a HandState,
    sigma: f64,
    min_distance: Option<f64>,
    min_feature: Option<f64>,
    block: Vec<f64>,
    distances: Vec<f64>,
    resolution: f64,
}

impl Checker<'_, '_> {
    /// The full state for the major finger at `q` and the others at progress `s`.
    fn state(&self, q: &[f64], s: f64) -> HandState {
        let mut angles: Vec<f64> = self
            .from
            .angles
            .iter()
            .zip(&self.to.angles)
            .map(|(a, b)| a + s * (b - a))
            .collect();
        for (&j, v) in self.joints.iter().zip(q) {
            if let Some(a) = angles.get_mut(j) {
                *a = *v;
            }
        }
        HandState {
            angles,
            pen: self.from.pen,
        }
    }

    fn ratio(&mut self, q: &[f64]) -> Result<f64, TopologyError> {
        let s = self.state(q, 0.0);
        self.model
            .finger_writhe_into(&s, self.finger, &mut self.block)?;
        Ok(self
            .block
            .iter()
            .map(|v| v.abs() / self.sigma)
            .fold(0.0, f64::max))
    }

    fn free(&mut self, q: &[f64]) -> Result<bool, TopologyError> {
        if self.ratio(q)? > 1.0 {
            return Ok(false);
        }
        // `ratio` left the finger's matrix in `block`.
        if let Some(floor) = self.min_feature {
            if block_feature(&self.block, self.model.n1(), self.model.n2()) < floor {
                return Ok(false);
            }
        }
        let Some(min) = self.min_distance else {
            return Ok(true);
        };
        let s = self.state(q, 0.0);
        self.model.clearance_into(&s, &mut self.distances)?;
        let n1 = self.model.n1();
        Ok(self
            .distances
            .get(self.finger.index() * n1..(self.finger.index() + 1) * n1)
            .unwrap_or(&[])
            .iter()
            .all(|d| *d >= min))
    }

    fn edge_free(&mut self, a: &[f64], b: &[f64]) -> Result<bool, TopologyError> {
        let d = dist(a, b);
        let n = (d / self.resolution).ceil().max(1.0) as usize;
        for i in 1..=n {
            let s = i as f64 / n as f64;
            let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + s * (y - x)).collect();
            if !self.free(&q)? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn edge_ratio(&mut self, a: &[f64], b: &[f64]) -> Result<f64, TopologyError> {
        let d = dist(a, b);
        let n = (d / self.resolution).ceil().max(1.0) as usize;
        let mut worst: f64 = 0.0;
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + s * (y - x)).collect();
            worst = worst.max(self.ratio(&q)?);
        }
        Ok(worst)
    }
}

/// Max-norm distance.
fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

struct Tree {
    nodes: Vec<Vec<f64>>,
    parent: Vec<Option<usize>>,
}

impl Tree {
    fn nearest(&self, q: &[f64]) -> usize {
        let mut best = 0;
        let mut best_d = f64::INFINITY;
        for (i, n) in self.nodes.iter().enumerate() {
            let d = dist(n, q);
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        best
    }
    fn path_to_root(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        loop {
            if let Some(n) = self.nodes.get(i) {
                out.push(n.clone());
            }
            match self.parent.get(i).copied().flatten() {
                Some(p) => i = p,
                None => break,
            }
        }
        out
    }
}

/// Largest `|cell| / sigma` of all fingers along the straight move between `a` and `b`,
/// checked every `resolution` radians.
pub fn straight_ratio(
    model: &TopologyModel<'_>,
    a: &HandState,
    b: &HandState,
    sigma: &[f64],
    resolution: f64,
) -> Result<f64, TopologyError> {
    let d = dist(&a.angles, &b.angles);
    let n = (d / resolution).ceil().max(1.0) as usize;
    let mut t = vec![0.0; model.dimension()];
    let mut worst: f64 = 0.0;
    for i in 0..=n {
        let s = i as f64 / n as f64;
        let angles: Vec<f64> = a
            .angles
            .iter()
            .zip(&b.angles)
            .map(|(x, y)| x + s * (y - x))
            .collect();
        model.writhe_into(&HandState { angles, pen: a.pen }, &mut t)?;
        worst = worst.max(crate::ik::solve::collision_ratio(&t, sigma));
    }
    Ok(worst)
}

/// What a join must keep, besides eq. 18's bound.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JoinLimits {
    /// The finger's clearance guard distance: its segments keep at least this far from the
    /// pen's axis.
    pub min_distance: Option<f64>,
    /// The finger's contact feature (`sigma_f / n1 / |w|`) stays at least this: the finger is
    /// in a span-wm on both ends and must not be read as touching the pen on the way
    /// (recognition reads a contact below its low threshold). Found on rs303's Span-Ends: a
    /// straight join within the bound grazed the pen (feature 0.72 against 0.76).
    pub min_feature: Option<f64>,
}

/// Plans the move of `finger` from `from` to `to` (see the module docs); `sigma` is the
/// collision bound per finger. [`JoinPath::NotFound`] when no clear path was found within the
/// budget.
pub fn plan_join(
    model: &TopologyModel<'_>,
    finger: Finger,
    from: &HandState,
    to: &HandState,
    sigma: &[f64; 3],
    limits: JoinLimits,
    planner: &JoinPlanner,
) -> Result<PlannedJoin, TopologyError> {
    let JoinLimits {
        min_distance,
        min_feature,
    } = limits;
    let hand = model.hand();
    let joints = hand.finger(finger).joints.clone();
    let qa: Vec<f64> = joints
        .iter()
        .map(|&j| from.angles.get(j).copied().unwrap_or(0.0))
        .collect();
    let qb: Vec<f64> = joints
        .iter()
        .map(|&j| to.angles.get(j).copied().unwrap_or(0.0))
        .collect();
    let bounds: Vec<(f64, f64)> = joints
        .iter()
        .map(|&j| {
            hand.joints()
                .get(j)
                .map(|s| (s.lower, s.upper))
                .unwrap_or((0.0, 0.0))
        })
        .collect();
    let full_sigma = crate::ik::solve::bound_vector(model, sigma);
    let mut checker = Checker {
        model,
        finger,
        joints: joints.clone(),
        from,
        to,
        sigma: sigma[finger.index()],
        min_distance,
        min_feature,
        block: vec![0.0; model.cells_per_finger()],
        distances: vec![0.0; 3 * model.n1()],
        resolution: planner.edge_resolution,
    };
    let straight = checker.edge_ratio(&qa, &qb)?;
    if straight <= 1.0 && checker.edge_free(&qa, &qb)? {
        let path_ratio = straight_ratio(model, from, to, &full_sigma, planner.edge_resolution)?;
        return Ok(PlannedJoin {
            path: JoinPath::Straight,
            straight_ratio: straight,
            path_ratio,
            nodes: 0,
        });
    }
    let mut rng = Rng(planner.seed);
    let mut trees = [
        Tree {
            nodes: vec![qa.clone()],
            parent: vec![None],
        },
        Tree {
            nodes: vec![qb.clone()],
            parent: vec![None],
        },
    ];
    let mut found: Option<Vec<Vec<f64>>> = None;
    let mut grown = 2;
    let mut active = 0usize;
    while grown < planner.max_nodes && found.is_none() {
        let sample: Vec<f64> = bounds
            .iter()
            .map(|(lo, hi)| lo + (hi - lo) * rng.next())
            .collect();
        // Extend the active tree one step toward the sample.
        let (a, b) = if active == 0 {
            let (x, y) = trees.split_at_mut(1);
            (&mut x[0], &mut y[0])
        } else {
            let (x, y) = trees.split_at_mut(1);
            (&mut y[0], &mut x[0])
        };
        let near = a.nearest(&sample);
        let base = a.nodes[near].clone();
        let d = dist(&base, &sample);
        let new: Vec<f64> = if d <= planner.step {
            sample
        } else {
            base.iter()
                .zip(&sample)
                .map(|(x, y)| x + (y - x) * planner.step / d)
                .collect()
        };
        if checker.edge_free(&base, &new)? {
            a.nodes.push(new.clone());
            a.parent.push(Some(near));
            grown += 1;
            let new_index = a.nodes.len() - 1;
            // Connect the other tree toward the new node, greedily.
            let mut other_near = b.nearest(&new);
            loop {
                let base = b.nodes[other_near].clone();
                let d = dist(&base, &new);
                let next: Vec<f64> = if d <= planner.step {
                    new.clone()
                } else {
                    base.iter()
                        .zip(&new)
                        .map(|(x, y)| x + (y - x) * planner.step / d)
                        .collect()
                };
                if !checker.edge_free(&base, &next)? {
                    break;
                }
                b.nodes.push(next.clone());
                b.parent.push(Some(other_near));
                grown += 1;
                other_near = b.nodes.len() - 1;
                if d <= planner.step {
                    // Joined: path = root(a) .. new, then new .. root(b).
                    let mut first = a.path_to_root(new_index);
                    first.reverse();
                    let second = b.path_to_root(other_near);
                    let mut path = first;
                    path.extend(second.into_iter().skip(1));
                    if active == 1 {
                        path.reverse();
                    }
                    found = Some(path);
                    break;
                }
                if grown >= planner.max_nodes {
                    break;
                }
            }
        }
        active = 1 - active;
    }
    let Some(mut path) = found else {
        return Ok(PlannedJoin {
            path: JoinPath::NotFound,
            straight_ratio: straight,
            path_ratio: straight,
            nodes: grown,
        });
    };
    // Shortcuts.
    for _ in 0..planner.shortcuts {
        if path.len() <= 2 {
            break;
        }
        let i = (rng.next() * path.len() as f64) as usize;
        let j = (rng.next() * path.len() as f64) as usize;
        let (i, j) = (i.min(j), i.max(j));
        if j <= i + 1 || j >= path.len() {
            continue;
        }
        if checker.edge_free(&path[i], &path[j])? {
            path.drain(i + 1..j);
        }
    }
    // Progress of the other fingers: cumulative joint-space length along the path.
    let mut lengths = vec![0.0];
    for w in path.windows(2) {
        if let [a, b] = w {
            let l = lengths.last().copied().unwrap_or(0.0) + dist(a, b);
            lengths.push(l);
        }
    }
    let total = lengths
        .last()
        .copied()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    let states: Vec<HandState> = path
        .iter()
        .zip(&lengths)
        .map(|(q, l)| checker.state(q, l / total))
        .collect();
    let mut path_ratio: f64 = 0.0;
    for w in states.windows(2) {
        if let [a, b] = w {
            path_ratio = path_ratio.max(straight_ratio(
                model,
                a,
                b,
                &full_sigma,
                planner.edge_resolution,
            )?);
        }
    }
    let inner: Vec<HandState> = states
        .get(1..states.len().saturating_sub(1))
        .map(|s| s.to_vec())
        .unwrap_or_default();
    Ok(PlannedJoin {
        path: JoinPath::Planned(inner),
        straight_ratio: straight,
        path_ratio,
        nodes: grown,
    })
}
