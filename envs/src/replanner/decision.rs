//! One replanning decision (thesis Alg. 4, §3.3.2–3.3.3): detect a conflict on the remaining
//! plan, insert the knot ū nearest the obstacle, choose the control point(s) to relocate under
//! the safety rule (3.33), and score any relocation against the constraints (3.40)–(3.45) and the
//! agility cost (3.39).
//!
//! Scoring is fast because the knots do not change after the insertion: by (3.29) the relocated
//! curve is p̄(u) = p(u) + Σⱼ Vⱼ B_{iⱼ,p}(u), so the base curve's derivatives and the moved basis
//! functions' derivatives are computed once per decision at the constraint samples, and each
//! candidate relocation costs a few multiply-adds per sample. [`Decision::apply`] builds the
//! actual new spline, and tests check that both agree.

use super::{Limits, ReplannerConfig};
use crate::bspline::{
    BSpline, MAX_DEGREE, Point, SpanPolynomials, SplineError, SplineEvaluator, Trajectory,
};
use crate::flatness::PlanarAttitude;
use crate::forest::Obstacle;
use serde::{Deserialize, Serialize};

/// Most control points one action may relocate.
pub const MAX_RELOCATED: usize = 4;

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
    /// Smallest distance to any sensed obstacle's inflated disc (negative inside), metres.
    pub clearance_margin: f64,
    /// Smallest normalised slack of the dynamic limits (speed, a, j, tilt); negative when broken.
    pub limits_margin: f64,
    /// Sum of normalised constraint excesses (0 when accepted): a search can climb it.
    pub violation: f64,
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

/// Precomputed values at one constraint sample.
#[derive(Debug, Clone)]
struct Sample {
    /// Quadrature weight, seconds.
    dt: f64,
    /// Base curve's position, velocity, acceleration, jerk (real time).
    base: [Point; 4],
    /// basis[j][k]: k-th real-time derivative of the j-th moved basis function.
    basis: [[f64; 4]; MAX_RELOCATED],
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
    samples: Vec<Sample>,
    /// Obstacles that any allowed relocation could reach (prefiltered from `sensed`).
    nearby: Vec<Obstacle>,
    weights: super::AgilityWeights,
    action_bound: f64,
    /// World-frame displacement a zero action means, per moved point (zero,
    /// [`Decision::push_away`] or [`Decision::smooth_push`]).
    action_origin: Vec<Point>,
}

impl Decision {
    /// Sets up the decision for the conflict `conflict` (indices into `sensed`), relocating
    /// `cfg.relocated_points` adjacent control points chosen by [`choose_moved`].
    pub fn new(
        plan: &Trajectory,
        u0: f64,
        sensed: &[Obstacle],
        conflict: &[usize],
        cfg: &ReplannerConfig,
    ) -> Result<Self, DecisionError> {
        Self::build(plan, u0, sensed, conflict, cfg, None)
    }

    /// As [`Decision::new`] but with the relocated indices (in the spline after insertion)
    /// given by the caller; they are checked against the safety rule (3.33).
    pub fn with_moved(
        plan: &Trajectory,
        u0: f64,
        sensed: &[Obstacle],
        conflict: &[usize],
        cfg: &ReplannerConfig,
        moved: Vec<usize>,
    ) -> Result<Self, DecisionError> {
        Self::build(plan, u0, sensed, conflict, cfg, Some(moved))
    }

    fn build(
        plan: &Trajectory,
        u0: f64,
        sensed: &[Obstacle],
        conflict: &[usize],
        cfg: &ReplannerConfig,
        moved: Option<Vec<usize>>,
    ) -> Result<Self, DecisionError> {
        if !u0.is_finite() {
            return Err(DecisionError::NonFinite { what: "u0" });
        }
        if sensed.iter().any(|o| !o.is_valid()) {
            return Err(DecisionError::NonFinite {
                what: "a sensed obstacle",
            });
        }
        let conflicting: Vec<&Obstacle> = conflict.iter().filter_map(|&i| sensed.get(i)).collect();
        if conflicting.is_empty() {
            return Err(DecisionError::NoConflict);
        }
        let target = conflicting.iter().map(|o| o.center).sum::<Point>() / conflicting.len() as f64;
        let target_radius = conflicting[0].radius;
        let mut state = [Point::zeros(); 3];
        plan.state_at(u0, &mut state)?;
        let speed = state[1].norm();
        if speed <= 0.0 {
            return Err(DecisionError::NoHeading);
        }
        let frame = VehicleFrame {
            origin: state[0],
            forward: state[1] / speed,
        };
        let yaw = super::constraints::plan_yaw(plan)?;

        let u_bar = closest_parameter(&plan.spline, target, u0)?;
        let spline = if u_bar > 0.0 && u_bar < 1.0 {
            plan.spline.insert_knot(u_bar).or_else(|e| match e {
                // ū already at full multiplicity: the curve has the flexibility already.
                SplineError::KnotMultiplicityTooHigh { .. } => Ok(plan.spline.clone()),
                other => Err(other),
            })?
        } else {
            plan.spline.clone()
        };
        let inserted = Trajectory::new(spline, plan.duration())?;
        let earliest = u0 + cfg.latency_budget_s / plan.duration();
        let moved = match moved {
            Some(m) => {
                check_moved(&inserted.spline, &m, earliest)?;
                m
            }
            None => choose_moved(&inserted.spline, u_bar, earliest, cfg.relocated_points)?,
        };
        let samples = sample_interval(&inserted, &moved, cfg.samples_per_span)?;
        // Prefilter: an obstacle is relevant if a relocation within the action bound could
        // bring any sample of the modified interval within its inflated radius.
        let push = push_away(
            frame.left(),
            &inserted,
            u_bar,
            target,
            target_radius,
            cfg.clearance(),
            &moved,
        );
        let action_origin = match cfg.action_origin {
            super::ActionOrigin::Zero => vec![Point::zeros(); moved.len()],
            super::ActionOrigin::PushAway => vec![push; moved.len()],
            super::ActionOrigin::SmoothPush => {
                smooth_push(push, &samples, &basis_at(&inserted.spline, &moved, u_bar))
            }
        };
        let farthest = action_origin.iter().map(|o| o.norm()).fold(0.0, f64::max);
        let reach = (cfg.action_bound * std::f64::consts::SQRT_2 + farthest) * moved.len() as f64;
        let (lo, hi) = bounding_box(samples.iter().map(|s| s.base[0]));
        let nearby = sensed
            .iter()
            .filter(|o| {
                let pad = o.radius + cfg.clearance() + reach;
                o.center.x >= lo.x - pad
                    && o.center.x <= hi.x + pad
                    && o.center.y >= lo.y - pad
                    && o.center.y <= hi.y + pad
            })
            .copied()
            .collect();
        Ok(Self {
            before: plan.clone(),
            inserted,
            u0,
            u_bar,
            target,
            target_radius,
            moved,
            sensed: sensed.to_vec(),
            frame,
            yaw,
            limits: cfg.limits(),
            state,
            samples,
            nearby,
            weights: cfg.agility.clone(),
            action_bound: cfg.action_bound,
            action_origin,
        })
    }

    /// World-frame displacements of the moved control points for an action in the vehicle frame:
    /// the action origin plus each component clipped to [−1, 1] and scaled by the action bound.
    /// Non-finite components count as zero.
    pub fn displacements(&self, action: &[f32]) -> Vec<Point> {
        let c = |k: usize| {
            let a = action.get(k).copied().unwrap_or(0.0) as f64;
            if a.is_finite() {
                a.clamp(-1.0, 1.0) * self.action_bound
            } else {
                0.0
            }
        };
        (0..self.moved.len())
            .map(|j| {
                self.action_origin[j]
                    + self
                        .frame
                        .vector_to_world(Point::new(c(2 * j), c(2 * j + 1)))
            })
            .collect()
    }

    /// The world-frame displacement a zero action means, per moved point.
    pub fn action_origin(&self) -> &[Point] {
        &self.action_origin
    }

    /// The push-away displacement (the same for every moved point): straight away from the
    /// obstacle by the missing clearance at ū, divided by Σⱼ B_{iⱼ}(ū) because the curve at ū
    /// follows a displacement V by V·Σⱼ B_{iⱼ}(ū) (3.29), plus a 2 cm margin. Zero when the
    /// clearance at ū already holds.
    pub fn push_away(&self) -> Point {
        push_away(
            self.frame.left(),
            &self.inserted,
            self.u_bar,
            self.target,
            self.target_radius,
            self.limits.clearance,
            &self.moved,
        )
    }

    /// The action (vehicle frame, in [−1, 1] before clipping) that produces world displacements.
    pub fn action_for(&self, displacements: &[Point]) -> Vec<f32> {
        displacements
            .iter()
            .zip(&self.action_origin)
            .flat_map(|(d, origin)| {
                let l = self.frame.vector_to_local(*d - origin) / self.action_bound;
                [l.x as f32, l.y as f32]
            })
            .collect()
    }

    /// Value of the j-th moved basis function at ū (how far the curve follows Vⱼ there).
    pub fn basis_at_u_bar(&self, j: usize) -> f64 {
        basis_value(&self.inserted.spline, self.moved[j], self.u_bar)
    }

    /// The smooth push ([`super::ActionOrigin::SmoothPush`]): displacements αⱼ n of the moved
    /// points along the push-away direction n, with the push-away's displacement of the curve at
    /// ū (Σⱼ αⱼ Bⱼ(ū) = ‖push-away‖ Σⱼ Bⱼ(ū), by (3.29)), that minimise the squared jerk of the
    /// new curve integrated over the modified interval, ∫ ‖j(t) + Σⱼ αⱼ Bⱼ‴(t) n‖² dt (the
    /// constraint samples as quadrature). Zero when the clearance at ū already holds.
    pub fn smooth_push(&self) -> Vec<Point> {
        smooth_push(
            self.push_away(),
            &self.samples,
            &basis_at(&self.inserted.spline, &self.moved, self.u_bar),
        )
    }

    /// Scores the plan with the moved control points displaced by `displacements` (world frame,
    /// one per moved point) against every constraint on the modified interval.
    pub fn evaluate(&self, displacements: &[Point]) -> Evaluation {
        let l = &self.limits;
        let w = &self.weights;
        let mut clearance_margin = f64::INFINITY;
        let mut limits_margin = f64::INFINITY;
        let mut violation = 0.0;
        let mut verdict = Verdict::Accepted;
        let mut cost = 0.0;
        let attitude = PlanarAttitude::new(self.yaw);
        let tilt_sine_limit = l.tilt_max.min(std::f64::consts::FRAC_PI_2).sin();
        let mut max_tilt_sine: f64 = 0.0;
        for s in &self.samples {
            let mut d = s.base;
            for (j, v) in displacements.iter().enumerate().take(self.moved.len()) {
                for (k, dk) in d.iter_mut().enumerate() {
                    *dk += v * s.basis[j][k];
                }
            }
            let [pos, vel, acc, jerk] = d;
            for o in &self.nearby {
                let m = (pos - o.center).norm() - o.radius - l.clearance;
                clearance_margin = clearance_margin.min(m);
                flag(
                    Verdict::Collision,
                    m / l.clearance,
                    &mut verdict,
                    &mut violation,
                );
            }
            let speed = vel.norm();
            let a = acc.norm();
            let j = jerk.norm();
            let flat = attitude.at(acc, jerk);
            let slacks = [
                (Verdict::TooSlow, speed / l.v_min - 1.0),
                (Verdict::TooFast, 1.0 - speed / l.v_max),
                (Verdict::Acceleration, 1.0 - a / l.a_max),
                (Verdict::Jerk, 1.0 - j / l.j_max),
            ];
            for (v, slack) in slacks {
                limits_margin = limits_margin.min(slack);
                flag(v, slack, &mut verdict, &mut violation);
            }
            // The tilt's slack needs the angle (asin) only where the limit breaks; elsewhere the
            // largest sine over the samples gives the margin at the end.
            max_tilt_sine = max_tilt_sine.max(flat.tilt_sine);
            if flat.tilt_sine > tilt_sine_limit {
                flag(
                    Verdict::Tilt,
                    1.0 - flat.tilt() / l.tilt_max,
                    &mut verdict,
                    &mut violation,
                );
            }
            let rate = flat.body_rate;
            cost += s.dt
                * (w.acceleration * (a / w.acceleration_ref).powi(2)
                    + w.jerk * (j / w.jerk_ref).powi(2)
                    + w.body_rate * (rate / w.body_rate_ref).powi(2));
        }
        limits_margin = limits_margin.min(1.0 - max_tilt_sine.asin() / l.tilt_max);
        Evaluation {
            verdict,
            agility_cost: cost,
            clearance_margin,
            limits_margin,
            violation,
        }
    }

    /// The new plan: the inserted spline with the moved control points displaced (3.27).
    pub fn apply(&self, displacements: &[Point]) -> Result<Trajectory, DecisionError> {
        let mut spline = self.inserted.spline.clone();
        for (&i, &v) in self.moved.iter().zip(displacements) {
            spline = spline.relocated(i, v)?;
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

/// B_i(u) of `spline` (0 outside its support or on error).
fn basis_value(spline: &BSpline, i: usize, u: f64) -> f64 {
    let mut out = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
    match spline.basis_derivatives(u, 0, &mut out) {
        Ok(span) => {
            let p = spline.degree();
            if i + p >= span && i <= span {
                out[0][i + p - span]
            } else {
                0.0
            }
        }
        Err(_) => 0.0,
    }
}

/// B_i(ū) for each moved index i.
fn basis_at(spline: &BSpline, moved: &[usize], u_bar: f64) -> Vec<f64> {
    moved
        .iter()
        .map(|&i| basis_value(spline, i, u_bar))
        .collect()
}

/// See [`Decision::smooth_push`]: the equality-constrained least squares
/// min αᵀGα + 2cᵀα s.t. bᵀα = d, solved through its KKT system [G b; bᵀ 0] [α; λ] = [−c; d],
/// with G = Σ dt B‴B‴ᵀ and c = Σ dt (j·n) B‴ over the samples. Falls back to the uniform push
/// when the system is singular (no jerk on the interval).
fn smooth_push(push: Point, samples: &[Sample], basis_at_u_bar: &[f64]) -> Vec<Point> {
    let m = basis_at_u_bar.len();
    let norm = push.norm();
    if norm <= 0.0 {
        return vec![Point::zeros(); m];
    }
    let n = push / norm;
    let mut gram = [[0.0; MAX_RELOCATED]; MAX_RELOCATED];
    let mut linear = [0.0; MAX_RELOCATED];
    for s in samples {
        let jerk_along = s.dt * s.base[3].dot(&n);
        for (j, (row, c)) in gram.iter_mut().zip(&mut linear).enumerate().take(m) {
            let bj = s.dt * s.basis[j][3];
            for (g, basis) in row.iter_mut().zip(&s.basis).take(m) {
                *g += bj * basis[3];
            }
            *c -= jerk_along * s.basis[j][3];
        }
    }
    let mut kkt = nalgebra::DMatrix::<f64>::zeros(m + 1, m + 1);
    let mut rhs = nalgebra::DVector::<f64>::zeros(m + 1);
    for j in 0..m {
        for k in 0..m {
            kkt[(j, k)] = gram[j][k];
        }
        rhs[j] = linear[j];
    }
    for (j, &b) in basis_at_u_bar.iter().enumerate() {
        kkt[(j, m)] = b;
        kkt[(m, j)] = b;
    }
    rhs[m] = norm * basis_at_u_bar.iter().sum::<f64>();
    match kkt.lu().solve(&rhs) {
        Some(x) if x.iter().all(|v| v.is_finite()) => (0..m).map(|j| n * x[j]).collect(),
        _ => vec![push; m],
    }
}

/// Margin added to the push-away displacement, metres.
pub const PUSH_AWAY_MARGIN: f64 = 0.02;

/// See [`Decision::push_away`].
fn push_away(
    left: Point,
    inserted: &Trajectory,
    u_bar: f64,
    target: Point,
    target_radius: f64,
    clearance: f64,
    moved: &[usize],
) -> Point {
    let spline = &inserted.spline;
    let Ok(at) = spline.point(u_bar) else {
        return Point::zeros();
    };
    let away = at - target;
    let dist = away.norm();
    let dir = if dist > 1e-9 {
        away / dist
    } else {
        // Dead centre: dodge to the vehicle's left.
        left
    };
    let needed = target_radius + clearance + PUSH_AWAY_MARGIN - dist;
    let basis: f64 = moved.iter().map(|&i| basis_value(spline, i, u_bar)).sum();
    if needed <= 0.0 || basis <= 1e-9 {
        return Point::zeros();
    }
    dir * (needed / basis)
}

/// ū = argmin_{u ∈ [u0, 1]} ‖p(u) − target‖: a coarse scan of the remaining plan, then a
/// golden-section refinement around the best sample.
pub fn closest_parameter(spline: &BSpline, target: Point, u0: f64) -> Result<f64, SplineError> {
    let u0 = u0.clamp(0.0, 1.0);
    let mut curve = SplineEvaluator::new(spline);
    let mut dist = |u: f64| curve.point(u).map(|p| (p - target).norm_squared());
    let steps = 8 * spline.len();
    let h = (1.0 - u0) / steps as f64;
    if h <= 0.0 {
        return Ok(u0);
    }
    let mut best = (u0, dist(u0)?);
    for i in 1..=steps {
        let u = (u0 + h * i as f64).min(1.0);
        let d = dist(u)?;
        if d < best.1 {
            best = (u, d);
        }
    }
    let (mut a, mut b) = ((best.0 - h).max(u0), (best.0 + h).min(1.0));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (dist(c)?, dist(d)?);
    for _ in 0..60 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = dist(c)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = dist(d)?;
        }
    }
    let u = 0.5 * (a + b);
    Ok(if dist(u)? <= best.1 { u } else { best.0 })
}

/// Records a broken constraint: adds its excess to the violation and keeps the first verdict.
fn flag(v: Verdict, slack: f64, verdict: &mut Verdict, violation: &mut f64) {
    if slack < 0.0 {
        *violation += -slack;
        if *verdict == Verdict::Accepted {
            *verdict = v;
        }
    }
}

/// Chooses `count` adjacent control points to relocate: among the windows whose every index
/// obeys the safety rule (support start u_i ≥ u0 + δ, (3.33)) and leaves the goal fixed
/// (i ≤ n − 1; the arrival velocity may change), the one whose basis functions sum highest at ū.
/// For one point this is P_new, the control point whose basis is largest at ū after insertion
/// among those the safety rule lets move (SPEC §5).
pub fn choose_moved(
    spline: &BSpline,
    u_bar: f64,
    earliest: f64,
    count: usize,
) -> Result<Vec<usize>, DecisionError> {
    if count == 0 || count > MAX_RELOCATED {
        return Err(DecisionError::RelocatedCount(count));
    }
    let p = spline.degree();
    let n = spline.len() - 1;
    let knots = spline.knots();
    let first_safe = (1..=n).find(|&i| knots[i] >= earliest);
    let last_movable = n - 1;
    let first_safe = match first_safe {
        Some(i) if i + count - 1 <= last_movable => i,
        _ => return Err(DecisionError::NoSafeControlPoint),
    };
    let mut basis = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
    let span = spline.basis_derivatives(u_bar, 0, &mut basis)?;
    let value = |i: usize| {
        if i + p >= span && i <= span {
            basis[0][i + p - span]
        } else {
            0.0
        }
    };
    let best = (first_safe..=last_movable + 1 - count)
        .map(|start| (start, (start..start + count).map(value).sum::<f64>()))
        .fold((first_safe, f64::NEG_INFINITY), |acc, x| {
            if x.1 > acc.1 { x } else { acc }
        });
    Ok((best.0..best.0 + count).collect())
}

fn check_moved(spline: &BSpline, moved: &[usize], earliest: f64) -> Result<(), DecisionError> {
    if moved.is_empty() || moved.len() > MAX_RELOCATED {
        return Err(DecisionError::RelocatedCount(moved.len()));
    }
    let n = spline.len() - 1;
    for &index in moved {
        if index == 0 || index >= n {
            return Err(DecisionError::NotMovable { index });
        }
        let support_start = spline.knots()[index];
        if support_start < earliest {
            return Err(DecisionError::SafetyRule {
                index,
                support_start,
                earliest,
            });
        }
    }
    Ok(())
}

/// Samples of the modified interval: `per_span` per non-empty knot span plus the interval's end,
/// each with the base derivatives and the moved basis derivatives in real time.
fn sample_interval(
    plan: &Trajectory,
    moved: &[usize],
    per_span: usize,
) -> Result<Vec<Sample>, SplineError> {
    let spline = &plan.spline;
    let p = spline.degree();
    let knots = spline.knots();
    let first = moved[0];
    let last = *moved.last().unwrap_or(&first);
    let (start, end) = (knots[first], knots[last + p + 1]);
    let t = plan.duration();
    let scale = [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)];
    let mut samples = Vec::new();
    let mut last = None;
    for (k, a, b) in spline.spans().filter(|&(_, a, b)| a >= start && b <= end) {
        let poly = spline.span_polynomials(k)?;
        let curve = poly.curve(spline.control_points());
        let count = super::conflict::span_samples(plan, a, b, per_span);
        let h = (b - a) / count as f64;
        for s in 0..count {
            samples.push(sample(
                &poly,
                &curve,
                moved,
                a + h * s as f64,
                h * t,
                &scale,
            ));
        }
        last = Some((poly, curve));
    }
    if let Some((poly, curve)) = last {
        samples.push(sample(&poly, &curve, moved, end, 0.0, &scale));
    }
    Ok(samples)
}

/// One constraint sample at u on the span of `poly` (whose curve polynomial is `curve`), in real
/// time (`scale`[k] = 1/Tᵏ), with quadrature weight `dt`.
fn sample(
    poly: &SpanPolynomials,
    curve: &[Point; MAX_DEGREE + 1],
    moved: &[usize],
    u: f64,
    dt: f64,
    scale: &[f64; 4],
) -> Sample {
    let mut base = poly.curve_derivatives(curve, u);
    for (b, s) in base.iter_mut().zip(scale) {
        *b *= *s;
    }
    let first = poly.first();
    let mut basis = [[0.0; 4]; MAX_RELOCATED];
    for (slot, &i) in basis.iter_mut().zip(moved) {
        if i >= first && i <= poly.span {
            let d = poly.basis(i - first, u);
            for k in 0..4 {
                slot[k] = d[k] * scale[k];
            }
        }
    }
    Sample { dt, base, basis }
}

fn bounding_box(points: impl Iterator<Item = Point>) -> (Point, Point) {
    points.fold(
        (
            Point::repeat(f64::INFINITY),
            Point::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p), hi.sup(&p)),
    )
}
