//! One replanning decision (thesis Alg. 4, §3.3.2–3.3.3): detect a conflict on the remaining
//! plan, insert the knot ū nearest the obstacle, choose the control point(s) to relocate under
//! the safety rule (3.33), and score any relocation against the constraints (3.40)–(3.45) and the
//! agility cost (3.39).
//!
//! Two scorers share one accumulator ([`super::score`]):
//!
//! * [`Decision::evaluate`], for searches that score many candidates: the knots do not change
//!   after the insertion, so by (3.29) the relocated curve is p̄(u) = p(u) + Σⱼ Vⱼ B_{iⱼ,p}(u);
//!   the base curve's and the moved basis functions' derivatives are computed once per decision
//!   at the constraint samples and quadrature nodes, and a candidate costs a few multiply-adds
//!   per sample.
//! * [`Decision::score_plan`], the check [`super::replan`] returns a plan on: the new spline's
//!   own polynomial on each knot span, proved from its Bézier hulls or sampled.
//!
//! [`Decision::apply`] builds the actual new spline, and tests check that both agree.

mod action;
mod evaluate;
mod newton;
mod sensitivities;
mod setup;
mod spans;

pub use action::PUSH_AWAY_MARGIN;
pub use newton::NEWTON_OVERSHOOT;
pub use setup::{choose_moved, closest_parameter};

use super::Limits;
use crate::bspline::{Point, SplineError, Trajectory};
use crate::forest::Obstacle;
use evaluate::SampleSet;
use serde::{Deserialize, Serialize};
use spans::ModifiedSpan;
use std::sync::OnceLock;

/// Most control points one action may relocate.
pub const MAX_RELOCATED: usize = 8;

/// Why a decision could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecisionError {
    #[error(transparent)]
    Spline(#[from] SplineError),
    #[error(
        "no control point can move: every candidate's support starts before u0 + δ (safety rule 3.33)"
    )]
    NoSafeControlPoint,
    #[error(
        "relocating control point {index} breaks the safety rule (3.33): its support starts at u = {support_start}, before u0 + δ = {earliest}"
    )]
    SafetyRule {
        index: usize,
        support_start: f64,
        earliest: f64,
    },
    #[error("control point {index} may not move: it is the start, the goal, or out of range")]
    NotMovable { index: usize },
    #[error("{0} relocated control points requested; 1..={MAX_RELOCATED} are supported")]
    RelocatedCount(usize),
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error("the plan's velocity at u0 is zero: no vehicle frame")]
    NoHeading,
    #[error("the conflict set is empty")]
    NoConflict,
    #[error("the plan to score does not have the decision's knots and duration")]
    OtherKnots,
    #[error("the relocator proposed no candidate action")]
    NoCandidates,
}

/// The outcome of checking a relocated plan: accepted, or the first constraint it breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Accepted,
    /// ‖p − c‖ < r_obs + r_vehicle + d_safe (3.40).
    Collision,
    /// Speed below v_min (3.41).
    TooSlow,
    /// Speed above v_max (3.41).
    TooFast,
    /// ‖a‖ > a_max (3.42).
    Acceleration,
    /// ‖j‖ > j_max (3.43).
    Jerk,
    /// |roll| or |pitch| > tilt_max (3.44)–(3.45).
    Tilt,
}

impl Verdict {
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Accepted => "accepted",
            Verdict::Collision => "collision",
            Verdict::TooSlow => "too_slow",
            Verdict::TooFast => "too_fast",
            Verdict::Acceleration => "acceleration",
            Verdict::Jerk => "jerk",
            Verdict::Tilt => "tilt",
        }
    }
}

/// A scored relocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    pub verdict: Verdict,
    /// Agility cost (3.39) over the modified interval (≥ 0).
    pub agility_cost: f64,
    /// Smallest distance to any sensed obstacle's inflated disc (negative inside), metres,
    /// capped at [`super::score::CLEARANCE_HORIZON_M`].
    pub clearance_margin: f64,
    /// Smallest normalised slack of the dynamic limits (speed, a, j, tilt); negative when broken.
    pub limits_margin: f64,
    /// Sum of normalised constraint excesses (0 when accepted): a search can climb it.
    pub violation: f64,
}

/// A relocation's constraint scores and their gradients ([`Decision::sensitivities`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Sensitivities {
    /// The first constraint broken on the samples scored, as in [`Evaluation::verdict`].
    pub verdict: Verdict,
    /// [`Evaluation::clearance_margin`], [`Evaluation::limits_margin`] and
    /// [`Evaluation::violation`] on the samples scored.
    pub scores: [f64; 3],
    /// Per moved point j, the gradients of the three scores by its world displacement Vⱼ, per
    /// metre (zero where a score does not move with it: a clearance margin at its horizon, an
    /// accepted relocation's violation).
    pub gradients: Vec<[Point; 3]>,
}

/// Clearance margin that counts as fully safe in [`Evaluation::safety_margin`], metres.
pub const SAFE_CLEARANCE_M: f64 = 0.1;
/// Normalised slack of the dynamic limits that counts as fully safe in
/// [`Evaluation::safety_margin`].
pub const SAFE_LIMITS_SLACK: f64 = 0.1;

impl Evaluation {
    pub fn is_feasible(&self) -> bool {
        self.verdict == Verdict::Accepted
    }

    /// How deep inside the feasible set a relocation is: min(clearance margin /
    /// [`SAFE_CLEARANCE_M`], limits margin / [`SAFE_LIMITS_SLACK`], 1). 1 means at least 10 cm
    /// from every inflated obstacle and 10 % from every limit; negative when a constraint breaks.
    pub fn safety_margin(&self) -> f64 {
        (self.clearance_margin / SAFE_CLEARANCE_M)
            .min(self.limits_margin / SAFE_LIMITS_SLACK)
            .min(1.0)
    }

    /// The reward (3.39): −agility cost when feasible, the infeasible constant otherwise.
    pub fn reward(&self, infeasible_reward: f64) -> f64 {
        if self.is_feasible() {
            -self.agility_cost
        } else {
            infeasible_reward
        }
    }
}

/// The vehicle frame: origin at p(u0), x along the velocity, y to its left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleFrame {
    pub origin: Point,
    pub forward: Point,
}

impl VehicleFrame {
    pub fn left(&self) -> Point {
        Point::new(-self.forward.y, self.forward.x)
    }
    /// A world point in the frame.
    pub fn to_local(&self, p: Point) -> Point {
        self.vector_to_local(p - self.origin)
    }
    /// A world vector in the frame (rotation only).
    pub fn vector_to_local(&self, v: Point) -> Point {
        Point::new(v.dot(&self.forward), v.dot(&self.left()))
    }
    /// A frame vector in the world (rotation only).
    pub fn vector_to_world(&self, v: Point) -> Point {
        self.forward * v.x + self.left() * v.y
    }
}

/// A replanning decision, ready to score and apply relocations.
#[derive(Debug, Clone)]
pub struct Decision {
    /// The plan before the knot insertion.
    pub before: Trajectory,
    /// The plan after inserting ū (same curve, one more control point).
    pub inserted: Trajectory,
    /// Current normalised time u0.
    pub u0: f64,
    /// The inserted knot ū = argmin_{u ≥ u0} ‖p(u) − p_so‖.
    pub u_bar: f64,
    /// p_so: the conflicting obstacle's centre, or the mean of the conflicting centres.
    pub target: Point,
    /// Radius of the (first) conflicting obstacle, metres.
    pub target_radius: f64,
    /// Indices (in `inserted`) of the relocated control points; P_new is `moved[0]`'s window.
    pub moved: Vec<usize>,
    /// Every sensed obstacle (the clearance constraint's set).
    pub sensed: Vec<Obstacle>,
    /// The vehicle frame at u0.
    pub frame: VehicleFrame,
    /// Constant yaw used for roll/pitch: the heading of the plan's start.
    pub yaw: f64,
    pub limits: Limits,
    /// Base state at u0: position, velocity, acceleration (real time).
    pub state: [Point; 3],
    /// The knot spans of the modified interval (they depend on the knots only, which no
    /// relocation changes).
    spans: Vec<ModifiedSpan>,
    /// The constraint samples and quadrature nodes of [`Decision::evaluate`], computed on its
    /// first call.
    samples: OnceLock<[SampleSet; 2]>,
    /// Obstacles that any allowed relocation could bring within [`super::score::CLEARANCE_HORIZON_M`] of the
    /// modified interval (prefiltered from `sensed`).
    nearby: Vec<Obstacle>,
    /// The box `nearby` was taken for: the modified interval's control points' box, padded by
    /// the farthest any allowed relocation moves them.
    nearby_box: (Point, Point),
    weights: super::AgilityWeights,
    action_bound: f64,
    /// World-frame displacement a zero action means, per moved point (zero, or
    /// [`Decision::smooth_push`]).
    action_origin: Vec<Point>,
}

impl Decision {
    /// The new plan: the inserted spline with the moved control points displaced (3.27).
    pub fn apply(&self, displacements: &[Point]) -> Result<Trajectory, DecisionError> {
        let mut spline = self.inserted.spline.clone();
        for (&i, &v) in self.moved.iter().zip(displacements) {
            spline.relocate(i, v)?;
        }
        Ok(Trajectory::new(spline, self.inserted.duration())?)
    }

    /// The modified interval [u_first, u_{last+p+1}) in normalised time.
    pub fn modified_interval(&self) -> (f64, f64) {
        let k = self.inserted.spline.knots();
        let p = self.inserted.spline.degree();
        let first = self.moved[0];
        let last = *self.moved.last().unwrap_or(&first);
        (k[first], k[last + p + 1])
    }
}
