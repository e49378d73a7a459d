//! The modified interval (3.29): its knot spans with their constraint-sample grids and
//! Gauss–Legendre nodes, and the moved basis functions on a span.

use super::{Decision, MAX_RELOCATED};
use crate::bspline::{BSpline, MAX_DEGREE, Point, SpanCurve, SplineError, Trajectory};
use crate::replanner::conflict;

/// One knot span of the modified interval, with its constraint-sample grid: `count` samples
/// `h` apart from `a` (normalised time).
#[derive(Debug, Clone)]
pub(super) struct ModifiedSpan {
    /// The knot span's index k.
    pub(super) span: usize,
    pub(super) a: f64,
    pub(super) h: f64,
    pub(super) count: usize,
}

impl ModifiedSpan {
    /// The span's constraint samples (normalised time); the last span of the interval adds its
    /// end.
    pub(super) fn samples(&self, last: bool) -> impl Iterator<Item = f64> + '_ {
        let ends = if last { self.count + 1 } else { self.count };
        (0..ends).map(move |i| self.a + self.h * i as f64)
    }

    /// The span's Gauss–Legendre nodes of `rule` (on [−1, 1]): (u, weight in seconds) for a
    /// plan lasting `duration`.
    pub(super) fn quadrature<'r>(
        &'r self,
        rule: &'r [(f64, f64)],
        duration: f64,
    ) -> impl Iterator<Item = (f64, f64)> + 'r {
        rule.iter().map(move |&(x, w)| self.node(x, w, duration))
    }

    /// One Gauss–Legendre node x ∈ [−1, 1] with weight w on the span: (u, weight in seconds).
    pub(super) fn node(&self, x: f64, w: f64, duration: f64) -> (f64, f64) {
        let half = 0.5 * self.h * self.count as f64;
        (self.a + half * (1.0 + x), w * half * duration)
    }

    /// Position, velocity, acceleration and jerk in real time (`scale` from
    /// [`real_time_scale`]) at u of `curve`, a curve on this span.
    pub(super) fn state(curve: &SpanCurve, u: f64, scale: &[f64; 4]) -> [Point; 4] {
        let mut d = curve.derivatives(u);
        for (dk, s) in d.iter_mut().zip(scale) {
            *dk *= *s;
        }
        d
    }
}

/// The non-empty knot spans of the modified interval [u_first, u_{last+p+1}) of `plan` with
/// their sample grids ([`conflict::span_samples`] each, the interval's end added by the
/// scorers).
pub(super) fn modified_spans(
    plan: &Trajectory,
    moved: &[usize],
    per_span: usize,
) -> Vec<ModifiedSpan> {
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
            let count = conflict::span_samples(plan, a, b, per_span);
            ModifiedSpan {
                span: k,
                a,
                h: (b - a) / count as f64,
                count,
            }
        })
        .collect()
}

/// Gauss–Legendre nodes on [−1, 1] and weights, 4 points: exact for polynomials of degree ≤ 7,
/// so for the product of two jerks of a degree-6 spline (cubic on each span).
pub(super) const GAUSS_LEGENDRE_4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

/// Gauss–Legendre nodes on [−1, 1] and weights, 5 points: exact for polynomials of degree ≤ 9,
/// so for ‖a‖² (degree 8 on a span of a degree-6 spline) and ‖j‖² (degree 6).
pub(super) const GAUSS_LEGENDRE_5: [(f64, f64); 5] = [
    (-0.906_179_845_938_664, 0.236_926_885_056_189_1),
    (-0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.0, 0.568_888_888_888_888_9),
    (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
    (0.906_179_845_938_664, 0.236_926_885_056_189_1),
];

/// The moved basis functions' values at once, one lane each (see [`Decision::evaluate`]).
pub(super) type MovedBasis = nalgebra::SVector<f64, MAX_RELOCATED>;

impl Decision {
    /// The moved basis functions on knot span `k` of `spline` (this decision's knots), one lane
    /// each: B_{k−p+r} weighs lane j when it is the j-th moved point.
    pub(super) fn moved_basis(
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
}

/// 1/Tᵏ, k = 0..3: normalised-time derivatives to real time.
pub(super) fn real_time_scale(t: f64) -> [f64; 4] {
    [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)]
}
