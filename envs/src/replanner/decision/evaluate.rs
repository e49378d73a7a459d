//! Scoring relocations against the constraints (3.40)–(3.45) and the agility cost (3.39): the
//! fast [`Decision::evaluate`] by (3.29) on precomputed samples, and [`Decision::score_plan`],
//! the check of a new spline itself.

use super::spans::{GAUSS_LEGENDRE_5, ModifiedSpan, MovedBasis, real_time_scale};
use super::{Decision, DecisionError, Evaluation};
use crate::bspline::{
    BSpline, MAX_DEGREE, Point, SpanCurve, Trajectory, bounding_box, taylor_derivatives,
};
use crate::forest::Obstacle;
use crate::replanner::score::{Scorer, obstacles_near};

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
pub(super) struct SampleSet {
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

impl Decision {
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
        let candidates = self.obstacles_for(spline);
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        let mut near = Vec::new();
        let last = self.spans.len() - 1;
        for (n, span) in self.spans.iter().enumerate() {
            // Only what the bounds cannot prove is sampled. Both in one pass, so that the first
            // constraint broken is the first in sample order, as `evaluate` finds it.
            // The same as `newton::prove_span`, written out: as a call, even inlined, the check
            // cost about 2 k more instructions per replan.
            let curve = spline.span_curve(span.span)?;
            let bounds = scorer.span_bounds(&curve, t);
            obstacles_near(
                candidates,
                self.limits.clearance,
                (bounds.lo, bounds.hi),
                &mut near,
            );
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

    /// The sensed obstacles a relocation of the inserted plan to `spline` can come near. Every
    /// span lies in the box of the modified interval's control points: when that box is inside
    /// the one `nearby` was taken for (any relocation within the action bound), `nearby` holds
    /// every obstacle a span can come near; otherwise every sensed one.
    pub(super) fn obstacles_for(&self, spline: &BSpline) -> &[Obstacle] {
        let p = spline.degree();
        let hull = &spline.control_points()
            [self.spans[0].span - p..=self.spans[self.spans.len() - 1].span];
        let (lo, hi) = bounding_box(hull);
        let (near_lo, near_hi) = self.nearby_box;
        let inside = (0..2).all(|c| lo[c] >= near_lo[c] && hi[c] <= near_hi[c]);
        if inside { &self.nearby } else { &self.sensed }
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
}
