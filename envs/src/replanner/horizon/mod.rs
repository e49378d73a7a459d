//! What every plan-level decision over the sensed horizon shares (SPEC §13, docs/replanner.md
//! "Planning past the knot decision's cap"): where the horizon ends, the plan refined to short
//! knot spans there, the control points a replan may move, the bumps that carry a plan past one
//! side of an obstacle cluster ([`sides`]), and the penalty problem ([`problem`]) with its L-BFGS
//! solver ([`lbfgs`]) that smooths a plan past its obstacles. The learned horizon
//! decision ([`decision`]) and its training environment ([`env`]) build on them, as the horizon
//! optimizer and the whole-forest ceiling of `knotfly-policies` do.

pub mod decision;
pub mod env;
pub mod lbfgs;
pub mod problem;
pub mod sides;

pub use decision::{HorizonDecision, HorizonDecisionError};
pub use env::HorizonEnv;
pub use sides::{Bump, add_bumps, bumps_around, cluster_of};

use crate::bspline::{BSpline, SplineError, SplineEvaluator, Trajectory};

/// The normalised time at which the plan has flown `range` metres past u0 (1 when it ends
/// sooner), from a polyline of 200 steps to the plan's end.
pub fn horizon_end(plan: &Trajectory, u0: f64, range: f64) -> f64 {
    let mut curve = SplineEvaluator::new(&plan.spline);
    let steps = 200;
    let h = (1.0 - u0) / steps as f64;
    let Ok(mut previous) = curve.point(u0) else {
        return 1.0;
    };
    let mut flown = 0.0;
    for s in 1..=steps {
        let u = (u0 + h * s as f64).min(1.0);
        let Ok(point) = curve.point(u) else {
            return 1.0;
        };
        flown += (point - previous).norm();
        if flown >= range {
            return u;
        }
        previous = point;
    }
    1.0
}

/// `plan` with every knot span that overlaps [from, to] and is longer than `max_span_m` halved,
/// repeatedly: the same curve, with more control points there. Halving goes depth first, the
/// left half first, and each new knot is inserted in that order; a span's length is the
/// straight-line distance between its ends, measured on `plan` (the refined curve is the same
/// curve), so the lengths are found without re-evaluating the growing spline.
pub fn refine(
    plan: &Trajectory,
    (from, to): (f64, f64),
    max_span_m: f64,
) -> Result<Trajectory, SplineError> {
    let original = &plan.spline;
    let mut knots = Vec::new();
    let spans: Vec<(f64, f64)> = original.spans().map(|(_, a, b)| (a, b)).collect();
    for (a, b) in spans {
        halve(original, (a, b), (from, to), max_span_m, 0, &mut knots);
    }
    let mut spline = original.clone();
    for u in knots {
        spline = spline.insert_knot(u)?;
    }
    Trajectory::new(spline, plan.duration())
}

/// Halvings deeper than this stop (a span of 2⁻⁴⁰ of the plan is far below any metre).
const MAX_HALVINGS: usize = 40;

/// Pushes the midpoints that halve [a, b] of `spline` (depth first, left first) until every
/// piece overlapping [from, to] is at most `max_span_m` long.
fn halve(
    spline: &BSpline,
    (a, b): (f64, f64),
    (from, to): (f64, f64),
    max_span_m: f64,
    depth: usize,
    knots: &mut Vec<f64>,
) {
    let long = b > from
        && a < to
        && matches!((spline.point(a), spline.point(b)), (Ok(pa), Ok(pb)) if (pb - pa).norm() > max_span_m);
    if !long || depth >= MAX_HALVINGS {
        return;
    }
    let m = 0.5 * (a + b);
    knots.push(m);
    halve(spline, (a, m), (from, to), max_span_m, depth + 1, knots);
    halve(spline, (m, b), (from, to), max_span_m, depth + 1, knots);
}

/// The control points a plan-level replan may move: support starting in [`earliest`,
/// `horizon`], and never the last (the goal). A point whose support starts inside the horizon
/// reaches p + 1 knot spans past it, which gives a plan room to come back after passing an
/// obstacle sensed at the horizon's edge.
pub fn free_points(spline: &BSpline, earliest: f64, horizon: f64) -> Vec<usize> {
    let knots = spline.knots();
    (1..spline.len() - 1)
        .filter(|&i| knots[i] >= earliest && knots[i] <= horizon)
        .collect()
}
