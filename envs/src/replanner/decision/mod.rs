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

use super::score::{Scorer, StateGradient, obstacles_near};
use super::{Limits, ReplannerConfig};
use crate::bspline::{
    BSpline, MAX_DEGREE, Point, SpanCurve, SplineError, SplineEvaluator, Trajectory, bounding_box,
    box_distance_squared, taylor_derivatives,
};
use crate::forest::Obstacle;
use serde::{Deserialize, Serialize};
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

/// Precomputed values at one constraint sample or quadrature node.
#[derive(Debug, Clone)]
struct Sample {
    /// Quadrature weight, seconds (0 at a constraint sample).
    weight: f64,
    /// Base curve's position, velocity, acceleration, jerk (real time).
    base: [Point; 4],
}

/// Samples with the moved basis functions' real-time derivatives, stored flat: `basis[i·m + j][k]`
/// is the k-th derivative of the j-th of the m moved basis functions at sample i.
#[derive(Debug, Clone, Default)]
struct SampleSet {
    samples: Vec<Sample>,
    basis: Vec<[f64; 4]>,
    /// m, the moved points.
    moved: usize,
}

impl SampleSet {
    fn len(&self) -> usize {
        self.samples.len()
    }

    fn weight(&self, i: usize) -> f64 {
        self.samples[i].weight
    }

    /// The relocated curve's position, velocity, acceleration and jerk at sample `i`, by (3.29):
    /// the base curve's plus each displacement times its basis function's (the j-th for the
    /// j-th moved point; missing ones count as zero, extra ones are ignored).
    #[inline(always)]
    fn state(&self, i: usize, displacements: &[Point]) -> [Point; 4] {
        let m = self.moved;
        let mut d = self.samples[i].base;
        for (v, basis) in displacements.iter().zip(&self.basis[i * m..(i + 1) * m]) {
            for (dk, b) in d.iter_mut().zip(basis) {
                *dk += v * *b;
            }
        }
        d
    }
}

/// One knot span of the modified interval, with its constraint-sample grid: `count` samples
/// `h` apart from `a` (normalised time).
#[derive(Debug, Clone)]
struct ModifiedSpan {
    /// The knot span's index k.
    span: usize,
    a: f64,
    h: f64,
    count: usize,
}

impl ModifiedSpan {
    /// The span's constraint samples (normalised time); the last span of the interval adds its
    /// end.
    fn samples(&self, last: bool) -> impl Iterator<Item = f64> + '_ {
        let ends = if last { self.count + 1 } else { self.count };
        (0..ends).map(move |i| self.a + self.h * i as f64)
    }

    /// The span's Gauss–Legendre nodes of `rule` (on [−1, 1]): (u, weight in seconds) for a
    /// plan lasting `duration`.
    fn quadrature<'r>(
        &'r self,
        rule: &'r [(f64, f64)],
        duration: f64,
    ) -> impl Iterator<Item = (f64, f64)> + 'r {
        let half = 0.5 * self.h * self.count as f64;
        rule.iter()
            .map(move |&(x, w)| (self.a + half * (1.0 + x), w * half * duration))
    }

    /// Position, velocity, acceleration and jerk in real time (`scale` from
    /// [`real_time_scale`]) at u of `curve`, a curve on this span.
    fn state(curve: &SpanCurve, u: f64, scale: &[f64; 4]) -> [Point; 4] {
        let mut d = curve.derivatives(u);
        for (dk, s) in d.iter_mut().zip(scale) {
            *dk *= *s;
        }
        d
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
        Self::build(
            &mut SplineEvaluator::new(&plan.spline),
            plan,
            u0,
            sensed,
            conflict,
            cfg,
            None,
        )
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
        Self::build(
            &mut SplineEvaluator::new(&plan.spline),
            plan,
            u0,
            sensed,
            conflict,
            cfg,
            Some(moved),
        )
    }

    /// [`Decision::new`] or [`Decision::with_moved`], evaluating the plan through `curve` (an
    /// evaluator of `plan.spline`, whose span polynomials detection may have built already).
    pub(crate) fn build(
        curve: &mut SplineEvaluator,
        plan: &Trajectory,
        u0: f64,
        sensed: &[Obstacle],
        conflict: &[usize],
        cfg: &ReplannerConfig,
        moved: Option<Vec<usize>>,
    ) -> Result<Self, DecisionError> {
        debug_assert!(std::ptr::eq(curve.spline(), &plan.spline));
        if !u0.is_finite() {
            return Err(DecisionError::NonFinite { what: "u0" });
        }
        if sensed.iter().any(|o| !o.is_valid()) {
            return Err(DecisionError::NonFinite {
                what: "a sensed obstacle",
            });
        }
        let conflicting = || conflict.iter().filter_map(|&i| sensed.get(i));
        let Some(first) = conflicting().next() else {
            return Err(DecisionError::NoConflict);
        };
        let target = conflicting().map(|o| o.center).sum::<Point>() / conflicting().count() as f64;
        let target_radius = first.radius;
        let scale = real_time_scale(plan.duration());
        let [position, velocity, acceleration, _] = curve.derivatives(u0)?;
        let state = [position, velocity * scale[1], acceleration * scale[2]];
        let speed = state[1].norm();
        if speed <= 0.0 {
            return Err(DecisionError::NoHeading);
        }
        let frame = VehicleFrame {
            origin: state[0],
            forward: state[1] / speed,
        };
        let yaw = super::constraints::plan_yaw(plan)?;

        let u_bar = closest_parameter_on(curve, target, u0)?;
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
        let spans = modified_spans(&inserted, &moved, cfg.samples_per_span);
        let basis_u_bar = basis_at(&inserted.spline, &moved, u_bar);
        let push = push_away(
            frame.left(),
            &inserted,
            u_bar,
            target,
            target_radius,
            cfg.clearance(),
            &basis_u_bar,
        );
        let action_origin = match cfg.action_origin {
            super::ActionOrigin::Zero => vec![Point::zeros(); moved.len()],
            super::ActionOrigin::PushAway => vec![push; moved.len()],
            super::ActionOrigin::SmoothPush => {
                smooth_push(push, &inserted, &spans, &moved, &basis_u_bar)?
            }
        };
        // Prefilter: an obstacle is relevant if a relocation within the action bound could
        // bring the modified interval (inside its control points' box) within the horizon.
        let farthest = action_origin.iter().map(|o| o.norm()).fold(0.0, f64::max);
        let reach = (cfg.action_bound * std::f64::consts::SQRT_2 + farthest) * moved.len() as f64;
        let hull = &inserted.spline.control_points()
            [spans[0].span - inserted.spline.degree()..=spans[spans.len() - 1].span];
        let (lo, hi) = bounding_box(hull);
        let pad = Point::repeat(reach);
        let nearby_box = (lo - pad, hi + pad);
        let mut nearby = Vec::new();
        obstacles_near(sensed, cfg.clearance(), nearby_box, &mut nearby);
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
            spans,
            samples: OnceLock::new(),
            nearby,
            nearby_box,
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

    /// The action's bound, metres: a component of ±1 moves a point this far from the origin.
    pub fn action_bound(&self) -> f64 {
        self.action_bound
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
            &basis_at(&self.inserted.spline, &self.moved, self.u_bar),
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
        basis_at(&self.inserted.spline, &self.moved[j..=j], self.u_bar)[0]
    }

    /// The smooth push ([`super::ActionOrigin::SmoothPush`]): displacements αⱼ n of the moved
    /// points along the push-away direction n, with the push-away's displacement of the curve at
    /// ū (Σⱼ αⱼ Bⱼ(ū) = ‖push-away‖ Σⱼ Bⱼ(ū), by (3.29)), that minimise the squared jerk of the
    /// new curve integrated over the modified interval, ∫ ‖j(t) + Σⱼ αⱼ Bⱼ‴(t) n‖² dt (exact:
    /// Gauss–Legendre on each knot span). Zero when the clearance at ū already holds.
    pub fn smooth_push(&self) -> Result<Vec<Point>, DecisionError> {
        Ok(smooth_push(
            self.push_away(),
            &self.inserted,
            &self.spans,
            &self.moved,
            &basis_at(&self.inserted.spline, &self.moved, self.u_bar),
        )?)
    }

    /// Scores the plan with the moved control points displaced by `displacements` (world frame,
    /// one per moved point) against every constraint on the modified interval, by (3.29): the
    /// base curve's samples plus each displacement times its basis function's. Fast for
    /// searches that score many candidates of one decision.
    pub fn evaluate(&self, displacements: &[Point]) -> Evaluation {
        let [samples, nodes] = self.samples.get_or_init(|| self.constraint_samples());
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        for i in 0..samples.len() {
            scorer.constrain(&samples.state(i, displacements), &self.nearby);
        }
        for i in 0..nodes.len() {
            let [_, _, acc, jerk] = nodes.state(i, displacements);
            scorer.integrate(nodes.weight(i), acc, jerk);
        }
        scorer.finish()
    }

    /// The plan the action origin (a zero action) makes, and its check ([`Decision::score_plan`]):
    /// what a replan flies without asking a repair relocator when the check accepts it.
    pub fn origin_check(&self) -> Result<(Trajectory, Evaluation), DecisionError> {
        let plan = self.apply(&self.action_origin)?;
        let evaluation = self.score_plan(&plan)?;
        Ok((plan, evaluation))
    }

    /// The constraint scores of the plan with the moved points displaced by `displacements`
    /// (verdict, margins and violation, as [`Decision::evaluate`] computes them) on every
    /// `stride`-th of its constraint samples per knot span (all of them for 1), with their
    /// gradients by each displacement, in one pass over the relocated spline's own span
    /// polynomials (with `evaluate`'s obstacles). By (3.29) a sample's state moves with
    /// Vⱼ by the j-th moved basis function's derivatives, so a score's gradient by Vⱼ is
    /// Σₖ Bⱼ⁽ᵏ⁾ times its gradient by the state's k-th derivative, taken where the score is
    /// decided: each margin at the sample that binds it (the nearest obstacle's normal; the
    /// binding limit's), the violation summed over the samples that break a constraint. The
    /// basis functions are evaluated only there, so a relocation that breaks little costs about
    /// one scoring.
    pub fn sensitivities(
        &self,
        displacements: &[Point],
        stride: usize,
    ) -> Result<Sensitivities, DecisionError> {
        let plan = self.apply(displacements)?;
        let (spline, t) = (&plan.spline, plan.duration());
        let scale = real_time_scale(t);
        let m = self.moved.len();
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        let mut violation = vec![Point::zeros(); m];
        // Where each margin is decided: (span, u).
        let mut clearance_at = None;
        let mut extreme_at = [(0, 0.0); 5];
        let last = self.spans.len() - 1;
        // Each span's polynomial, and its moved basis functions once a score needs them there.
        let curves = self
            .spans
            .iter()
            .map(|span| spline.span_curve(span.span))
            .collect::<Result<Vec<_>, _>>()?;
        let mut bases = vec![None; self.spans.len()];
        for (n, (span, curve)) in self.spans.iter().zip(&curves).enumerate() {
            for u in span.samples(n == last).step_by(stride.max(1)) {
                let state = ModifiedSpan::state(curve, u, &scale);
                let (clearance, extremes, excess) = (
                    scorer.clearance_margin(),
                    scorer.extremes(),
                    scorer.violation(),
                );
                scorer.constrain(&state, &self.nearby);
                if scorer.clearance_margin() < clearance {
                    clearance_at = Some((n, u));
                }
                for (at, (now, before)) in extreme_at
                    .iter_mut()
                    .zip(scorer.extremes().into_iter().zip(extremes))
                {
                    if now != before {
                        *at = (n, u);
                    }
                }
                if scorer.violation() > excess {
                    let gradient = scorer.excess_gradient(&state, &self.nearby);
                    let basis = match bases[n] {
                        Some(b) => b,
                        None => *bases[n].insert(self.moved_basis(spline, span.span)?),
                    };
                    pull_back(&basis, curve, u, &scale, &gradient, &mut violation);
                }
            }
        }
        // A margin's gradient at the sample that decides it.
        let at_sample = |(n, u): (usize, f64), gradient: &dyn Fn(&[Point; 4]) -> StateGradient| {
            let curve = &curves[n];
            let basis = match bases[n] {
                Some(b) => b,
                None => self.moved_basis(spline, self.spans[n].span)?,
            };
            let mut out = vec![Point::zeros(); m];
            let state = ModifiedSpan::state(curve, u, &scale);
            pull_back(&basis, curve, u, &scale, &gradient(&state), &mut out);
            Ok::<_, SplineError>(out)
        };
        let clearance = match clearance_at {
            Some(at) => at_sample(at, &|state| {
                let normal = scorer.clearance_gradient(state[0], &self.nearby);
                [normal, Point::zeros(), Point::zeros(), Point::zeros()]
            })?,
            None => vec![Point::zeros(); m],
        };
        let limits = match scorer.binding_limit() {
            Some(limit) => at_sample(extreme_at[limit], &|state| {
                scorer.limit_gradient(limit, state)
            })?,
            None => vec![Point::zeros(); m],
        };
        let e = scorer.finish();
        Ok(Sensitivities {
            verdict: e.verdict,
            scores: [e.clearance_margin, e.limits_margin, e.violation],
            gradients: (0..m)
                .map(|j| [clearance[j], limits[j], violation[j]])
                .collect(),
        })
    }

    /// The moved basis functions on knot span `k` of `spline` (this decision's knots), one lane
    /// each: B_{k−p+r} weighs lane j when it is the j-th moved point.
    fn moved_basis(
        &self,
        spline: &BSpline,
        k: usize,
    ) -> Result<[MovedBasis; MAX_DEGREE + 1], SplineError> {
        let p = spline.degree();
        let mut unit = [MovedBasis::zeros(); MAX_DEGREE + 1];
        for (r, lanes) in unit.iter_mut().enumerate().take(p + 1) {
            if let Some(j) = self.moved.iter().position(|&i| i + p == k + r) {
                lanes[j] = 1.0;
            }
        }
        spline.span_polynomial(p, k, unit)
    }

    /// Checks `plan`, a relocation of this decision's inserted plan (same knots and duration,
    /// any control points), from the plan itself: on each knot span of the modified interval
    /// its own polynomial and every sensed obstacle near the span's box; a proof of the span
    /// from its Bézier hulls ([`Scorer::certify_clearance`], [`Scorer::certify_dynamics`]) or
    /// else every constraint sample of [`Decision::evaluate`]'s grid; and the same quadrature of
    /// the agility cost. This is the check a plan is returned on.
    ///
    /// An accepted plan gets `evaluate`'s verdict, cost and violation (0), and margins never
    /// above its (a proved span contributes its bounds). A plan that breaks a constraint is
    /// rejected at the first broken sample, in sample order, as `evaluate` would find it: the
    /// verdict is that constraint, the violation that sample's excess, and the cost and margins
    /// cover only what was checked before it.
    pub fn score_plan(&self, plan: &Trajectory) -> Result<Evaluation, DecisionError> {
        let (inserted, spline) = (&self.inserted.spline, &plan.spline);
        if spline.degree() != inserted.degree()
            || spline.knots() != inserted.knots()
            || plan.duration() != self.inserted.duration()
        {
            return Err(DecisionError::OtherKnots);
        }
        let t = plan.duration();
        let scale = real_time_scale(t);
        // Every span lies in the box of the modified interval's control points: when that box
        // is inside the one `nearby` was taken for (any relocation within the action bound),
        // `nearby` holds every obstacle a span can come near.
        let p = spline.degree();
        let hull = &spline.control_points()
            [self.spans[0].span - p..=self.spans[self.spans.len() - 1].span];
        let (lo, hi) = bounding_box(hull);
        let (near_lo, near_hi) = self.nearby_box;
        let inside = (0..2).all(|c| lo[c] >= near_lo[c] && hi[c] <= near_hi[c]);
        let candidates = if inside { &self.nearby } else { &self.sensed };
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        let mut near = Vec::new();
        let last = self.spans.len() - 1;
        for (n, span) in self.spans.iter().enumerate() {
            let curve = spline.span_curve(span.span)?;
            let bounds = scorer.span_bounds(&curve, t);
            obstacles_near(
                candidates,
                self.limits.clearance,
                (bounds.lo, bounds.hi),
                &mut near,
            );
            // Only what the bounds cannot prove is sampled. Both in one pass, so that the first
            // constraint broken is the first in sample order, as `evaluate` finds it.
            let clear = scorer.certify_clearance(&bounds, &near);
            let dynamic = scorer.certify_dynamics(&bounds);
            // Each sampled kind in its own loop, which stops at the first broken sample: a
            // rejected plan is rejected there, and the rest cannot change that.
            let mut samples = span.samples(n == last);
            let state = |u: f64| ModifiedSpan::state(&curve, u, &scale);
            let broken = match (clear, dynamic) {
                (true, true) => false,
                (false, true) => samples.any(|u| {
                    scorer.clearance(curve.point(u), &near);
                    !scorer.is_feasible()
                }),
                (true, false) => samples.any(|u| {
                    let [_, vel, acc, jerk] = state(u);
                    scorer.dynamics(vel, acc, jerk);
                    !scorer.is_feasible()
                }),
                (false, false) => samples.any(|u| {
                    scorer.constrain(&state(u), &near);
                    !scorer.is_feasible()
                }),
            };
            if broken {
                return Ok(scorer.finish());
            }
            for (u, weight) in span.quadrature(&GAUSS_LEGENDRE_5, t) {
                let [_, _, acc, jerk] = ModifiedSpan::state(&curve, u, &scale);
                scorer.integrate(weight, acc, jerk);
            }
        }
        Ok(scorer.finish())
    }

    /// The samples [`Decision::evaluate`] scores: per knot span of the modified interval its
    /// constraint grid (plus the interval's end), and its quadrature nodes, each with the base
    /// curve's and the moved basis functions' real-time derivatives.
    fn constraint_samples(&self) -> [SampleSet; 2] {
        let t = self.inserted.duration();
        let scale = real_time_scale(t);
        let m = self.moved.len();
        let at = |set: &mut SampleSet,
                  curve: &SpanCurve,
                  moved: &[MovedBasis; MAX_DEGREE + 1],
                  u: f64,
                  weight: f64| {
            let base = ModifiedSpan::state(curve, u, &scale);
            let d = taylor_derivatives(moved, u - curve.start);
            set.samples.push(Sample { weight, base });
            set.basis
                .extend((0..m).map(|j| std::array::from_fn(|order| d[order][j] * scale[order])));
        };
        let last = self.spans.len() - 1;
        let empty = || SampleSet {
            moved: m,
            ..SampleSet::default()
        };
        let (mut samples, mut nodes) = (empty(), empty());
        let spline = &self.inserted.spline;
        for (n, span) in self.spans.iter().enumerate() {
            let k = span.span;
            // The spans were validated when the decision was built.
            let (Ok(curve), Ok(moved)) = (spline.span_curve(k), self.moved_basis(spline, k)) else {
                continue;
            };
            for u in span.samples(n == last) {
                at(&mut samples, &curve, &moved, u, 0.0);
            }
            for (u, w) in span.quadrature(&GAUSS_LEGENDRE_5, t) {
                at(&mut nodes, &curve, &moved, u, w);
            }
        }
        [samples, nodes]
    }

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

/// B_i(u) of `spline` for each index i (0 outside its support or on error).
fn basis_at(spline: &BSpline, indices: &[usize], u: f64) -> Vec<f64> {
    let mut out = [0.0; MAX_DEGREE + 1];
    let Ok(span) = spline.basis_functions(u, &mut out) else {
        return vec![0.0; indices.len()];
    };
    let p = spline.degree();
    indices
        .iter()
        .map(|&i| {
            if i + p >= span && i <= span {
                out[i + p - span]
            } else {
                0.0
            }
        })
        .collect()
}

/// Gauss–Legendre nodes on [−1, 1] and weights, 4 points: exact for polynomials of degree ≤ 7,
/// so for the product of two jerks of a degree-6 spline (cubic on each span).
const GAUSS_LEGENDRE_4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

/// Gauss–Legendre nodes on [−1, 1] and weights, 5 points: exact for polynomials of degree ≤ 9,
/// so for ‖a‖² (degree 8 on a span of a degree-6 spline) and ‖j‖² (degree 6).
const GAUSS_LEGENDRE_5: [(f64, f64); 5] = [
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.0, 0.568_888_888_888_888_9),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

/// See [`Decision::smooth_push`]: the equality-constrained least squares
/// min αᵀGα + 2cᵀα s.t. bᵀα = d, solved through its KKT system [G b; bᵀ 0] [α; λ] = [−c; d],
/// with G = ∫ B‴B‴ᵀ dt and c = ∫ (j·n) B‴ dt over the modified interval. Falls back to the
/// uniform push when the system is singular (no jerk on the interval).
fn smooth_push(
    push: Point,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
    basis_at_u_bar: &[f64],
) -> Result<Vec<Point>, SplineError> {
    let m = moved.len();
    let norm = push.norm();
    if norm <= 0.0 {
        return Ok(vec![Point::zeros(); m]);
    }
    let n = push / norm;
    let spline = &inserted.spline;
    if spline.degree() < 3 {
        // No jerk on the interval: every share is as good, and the uniform push is the answer.
        return Ok(vec![push; m]);
    }
    // One lane per moved point and one for the curve (L = m + 1), and the KKT system of the same
    // size, on the stack.
    match m {
        1 => smooth_shares::<2>(n, norm, inserted, spans, moved, basis_at_u_bar),
        2 => smooth_shares::<3>(n, norm, inserted, spans, moved, basis_at_u_bar),
        3 => smooth_shares::<4>(n, norm, inserted, spans, moved, basis_at_u_bar),
        4 => smooth_shares::<5>(n, norm, inserted, spans, moved, basis_at_u_bar),
        5 => smooth_shares::<6>(n, norm, inserted, spans, moved, basis_at_u_bar),
        6 => smooth_shares::<7>(n, norm, inserted, spans, moved, basis_at_u_bar),
        7 => smooth_shares::<8>(n, norm, inserted, spans, moved, basis_at_u_bar),
        _ => {
            smooth_shares::<{ MAX_RELOCATED + 1 }>(n, norm, inserted, spans, moved, basis_at_u_bar)
        }
    }
}

/// The shares of [`smooth_push`] for `L − 1` moved points along the unit direction `n`, the
/// push's length `norm`: the KKT system [G b; bᵀ 0] [α; λ] = [−c; d] of size `L`, the
/// multiplier last.
fn smooth_shares<const L: usize>(
    n: Point,
    norm: f64,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
    basis_at_u_bar: &[f64],
) -> Result<Vec<Point>, SplineError>
where
    nalgebra::Const<L>: nalgebra::DimMin<nalgebra::Const<L>, Output = nalgebra::Const<L>>,
{
    let m = L - 1;
    let (mut kkt, mut rhs) = jerk_integrals::<L>(n, inserted, spans, moved)?;
    for (j, &b) in basis_at_u_bar.iter().enumerate().take(m) {
        kkt[(j, m)] = b;
        kkt[(m, j)] = b;
    }
    kkt[(m, m)] = 0.0;
    rhs[m] = norm * basis_at_u_bar.iter().sum::<f64>();
    Ok(match kkt.lu().solve(&rhs) {
        Some(x) if x.iter().all(|v| v.is_finite()) => (0..m).map(|j| n * x[j]).collect(),
        _ => vec![n * norm; m],
    })
}

/// The integrals [`smooth_push`] solves with, over the modified interval: G_jl = ∫ Bⱼ‴ B_l‴ dt
/// for the moved basis functions and c_j = −∫ (j·n) Bⱼ‴ dt for the curve's jerk j along `n`
/// (exact: Gauss–Legendre on each knot span). `L` is the number of moved points + 1, the lanes
/// of [`Jerks`]; G and c fill the first L − 1 rows (and columns) of the returned matrix and
/// vector, the rest is zero.
fn jerk_integrals<const L: usize>(
    n: Point,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
) -> Result<(nalgebra::SMatrix<f64, L, L>, Jerks<L>), SplineError> {
    let spline = &inserted.spline;
    let m = L - 1;
    let t = inserted.duration();
    let scale = real_time_scale(t);
    let (p, cps) = (spline.degree(), spline.control_points());
    // The jerks of the moved basis functions and of the curve along n (Σᵢ (Pᵢ·n) B_i‴) are
    // combinations of the degree-(p−3) B-splines, carried together: the moved ones in the first
    // m lanes, the curve's in the last. Their coefficients come from differentiating the
    // window of basis functions the modified spans use three times; on each span they make one
    // polynomial.
    let (first, last) = (spans[0].span - p, spans[spans.len() - 1].span);
    let carried: Vec<Jerks<L>> = (first..=last)
        .map(|i| {
            let mut c = Jerks::<L>::zeros();
            c[m] = cps[i].dot(&n);
            if let Some(j) = moved.iter().position(|&moved| moved == i) {
                c[j] = 1.0;
            }
            c
        })
        .collect();
    let third = spline.derivative_coefficients(3, first, &carried)?;
    let q = p - 3;
    let mut gram = nalgebra::SMatrix::<f64, L, L>::zeros();
    let mut linear = Jerks::<L>::zeros();
    for span in spans {
        let k = span.span;
        // third[j] weighs B_{first+3+j, q}; the span needs B_{k−q}, …, B_k.
        let mut combination = [Jerks::<L>::zeros(); MAX_DEGREE + 1];
        for (slot, c) in combination
            .iter_mut()
            .zip(&third[k - q - first - 3..=k - first - 3])
        {
            *slot = *c;
        }
        let poly = spline.span_polynomial(q, k, combination)?;
        for (u, dt) in span.quadrature(&GAUSS_LEGENDRE_4, t) {
            let x = u - span.a;
            let jerks = poly[..=q]
                .iter()
                .rev()
                .fold(Jerks::<L>::zeros(), |acc, c| acc * x + c)
                * scale[3];
            let along = jerks[m];
            for j in 0..m {
                for l in 0..m {
                    gram[(j, l)] += dt * jerks[j] * jerks[l];
                }
                linear[j] -= dt * along * jerks[j];
            }
        }
    }
    Ok((gram, linear))
}

/// The jerks [`smooth_push`] carries through one polynomial: the moved basis functions' and,
/// last, the curve's along the push direction (`L` = moved points + 1).
type Jerks<const L: usize> = nalgebra::SVector<f64, L>;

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
    basis_at_u_bar: &[f64],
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
    let basis: f64 = basis_at_u_bar.iter().sum();
    if needed <= 0.0 || basis <= 1e-9 {
        return Point::zeros();
    }
    dir * (needed / basis)
}

/// ū = argmin_{u ∈ [u0, 1]} ‖p(u) − target‖: a coarse scan of the remaining plan, then
/// Newton's method on d/du ‖p(u) − target‖² = 0 inside the scan's bracket around the best
/// sample (bisection whenever a Newton step would leave it).
///
/// The scan visits the knot spans nearest first and stops at the first span that provably holds
/// no point nearer than the best sample so far: its control points' box (which holds it, by the
/// strong convex hull property) is no nearer. The best sample is the one a scan of every span
/// finds, at a fraction of the evaluations.
pub fn closest_parameter(spline: &BSpline, target: Point, u0: f64) -> Result<f64, SplineError> {
    closest_parameter_on(&mut SplineEvaluator::new(spline), target, u0)
}

/// [`closest_parameter`] evaluating the spline through `curve`, whose span polynomials the
/// caller may have built already (detection builds those near the conflict).
fn closest_parameter_on(
    curve: &mut SplineEvaluator,
    target: Point,
    u0: f64,
) -> Result<f64, SplineError> {
    let spline = curve.spline();
    let u0 = u0.clamp(0.0, 1.0);
    let steps = 8 * spline.len();
    let h = (1.0 - u0) / steps as f64;
    if h <= 0.0 {
        return Ok(u0);
    }
    let grid = |i: usize| (u0 + h * i as f64).min(1.0);
    let p = spline.degree();
    let cps = spline.control_points();
    let mut spans: Vec<(f64, usize, f64, f64)> = spline
        .spans()
        .filter(|&(_, _, b)| b > u0)
        .map(|(k, a, b)| {
            let bound = box_distance_squared(target, bounding_box(&cps[k - p..=k]));
            (bound, k, a, b)
        })
        .collect();
    spans.sort_by(|x, y| x.0.total_cmp(&y.0));
    // (u, squared distance) of the best grid sample (u0 is the grid's first, on the first span);
    // ties go to the smaller u, as in order.
    let mut best = (u0, f64::INFINITY);
    for &(bound, k, a, b) in &spans {
        if bound >= best.1 {
            break;
        }
        let on_span = curve.span(k)?;
        let first = ((a - u0) / h).floor().max(1.0) as usize;
        for i in first.saturating_sub(1)..=steps {
            let u = grid(i);
            if u >= b && b < 1.0 {
                break;
            }
            if u < a {
                continue;
            }
            let d = (on_span.point(u) - target).norm_squared();
            if d < best.1 || (d == best.1 && u < best.0) {
                best = (u, d);
            }
        }
    }
    // Newton on g(u) = (p − c)·p′ (half the derivative of the squared distance), safeguarded
    // by the bracket [lo, hi] with g(lo) ≤ 0 ≤ g(hi) whenever the minimum is interior.
    let (mut lo, mut hi) = ((best.0 - h).max(u0), (best.0 + h).min(1.0));
    let mut u = best.0;
    for _ in 0..50 {
        let [q, dq, ddq, _] = curve.derivatives(u)?;
        let g = (q - target).dot(&dq);
        let slope = dq.norm_squared() + (q - target).dot(&ddq);
        if g > 0.0 {
            hi = u;
        } else {
            lo = u;
        }
        let newton = u - g / slope;
        let next = if slope > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        let done = (next - u).abs() <= 1e-14 || hi - lo <= 1e-14;
        u = next;
        if done {
            break;
        }
    }
    let d = (curve.point(u)? - target).norm_squared();
    Ok(if d <= best.1 { u } else { best.0 })
}

/// Chooses `count` adjacent control points to relocate: among the windows whose every index
/// obeys the safety rule (support start u_i ≥ u0 + δ, (3.33)) and leaves the goal fixed
/// (i ≤ n − 1; the arrival velocity may change), the one whose basis functions sum highest at ū.
/// For one point this is P_new, the control point whose basis is largest at ū after insertion
/// among those the safety rule lets move (SPEC §5). When fewer than `count` points obey the
/// rule (near the goal), every one that does moves; an action's components beyond them are
/// ignored ([`Decision::displacements`]).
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
        Some(i) if i <= last_movable => i,
        _ => return Err(DecisionError::NoSafeControlPoint),
    };
    // Near the goal fewer than `count` points may obey the rule: then all of those move.
    let count = count.min(last_movable + 1 - first_safe);
    let mut basis = [0.0; MAX_DEGREE + 1];
    let span = spline.basis_functions(u_bar, &mut basis)?;
    let value = |i: usize| {
        if i + p >= span && i <= span {
            basis[i + p - span]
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

/// The non-empty knot spans of the modified interval [u_first, u_{last+p+1}) of `plan` with
/// their sample grids ([`super::conflict::span_samples`] each, the interval's end added by the
/// scorers).
fn modified_spans(plan: &Trajectory, moved: &[usize], per_span: usize) -> Vec<ModifiedSpan> {
    let spline = &plan.spline;
    let p = spline.degree();
    let knots = spline.knots();
    let first = moved[0];
    let last = *moved.last().unwrap_or(&first);
    let (start, end) = (knots[first], knots[last + p + 1]);
    spline
        .spans()
        .filter(|&(_, a, b)| a >= start && b <= end)
        .map(|(k, a, b)| {
            let count = super::conflict::span_samples(plan, a, b, per_span);
            ModifiedSpan {
                span: k,
                a,
                h: (b - a) / count as f64,
                count,
            }
        })
        .collect()
}

/// The moved basis functions' values at once, one lane each (see [`Decision::evaluate`]).
type MovedBasis = nalgebra::SVector<f64, MAX_RELOCATED>;

/// Adds to `out[j]` the gradient by the j-th displacement Vⱼ of a score whose gradient by the
/// state at u of `curve`'s span is `gradient`: Σₖ Bⱼ⁽ᵏ⁾(u) times the k-th derivative's part
/// (3.29), with `basis` the moved basis functions on the span ([`Decision::moved_basis`]) and
/// `scale` from [`real_time_scale`].
fn pull_back(
    basis: &[MovedBasis; MAX_DEGREE + 1],
    curve: &SpanCurve,
    u: f64,
    scale: &[f64; 4],
    gradient: &StateGradient,
    out: &mut [Point],
) {
    let d = taylor_derivatives(basis, u - curve.start);
    for (j, o) in out.iter_mut().enumerate() {
        for (order, g) in gradient.iter().enumerate() {
            *o += g * (d[order][j] * scale[order]);
        }
    }
}

/// 1/Tᵏ, k = 0..3: normalised-time derivatives to real time.
fn real_time_scale(t: f64) -> [f64; 4] {
    [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)]
}
