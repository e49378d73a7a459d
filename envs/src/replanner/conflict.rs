//! Conflict detection (Alg. 4, line 1): which sensed obstacles' inflated discs the remaining plan
//! p(u), u ≥ u0, enters. A span is sampled densely only when the bounding box of its p+1
//! control points (which contains the span by the strong convex hull property) comes within an
//! obstacle's inflated radius, so the check is cheap on a long plan.

use crate::bspline::{Point, SplineError, SplineEvaluator, Trajectory};
use crate::forest::Obstacle;

/// Longest time between constraint samples, seconds: at up to v_max ≈ 11 m/s consecutive
/// samples are ≤ 5.5 cm apart, so a point of closest approach is missed by at most
/// (2.75 cm)² / (2 · 0.4 m) ≈ 1 mm of clearance, the flight's final tolerance.
pub const MAX_SAMPLE_INTERVAL_S: f64 = 0.005;

/// How many samples the knot span [a, b) of `plan` gets: at least `per_span`, and enough that
/// consecutive samples are at most [`MAX_SAMPLE_INTERVAL_S`] apart. Depends on the knots only,
/// so a plan and its relocated versions are sampled at the same parameters.
pub fn span_samples(plan: &Trajectory, a: f64, b: f64, per_span: usize) -> usize {
    per_span.max(((b - a) * plan.duration() / MAX_SAMPLE_INTERVAL_S).ceil() as usize)
}

/// Indices into `obstacles` of those whose disc inflated by `clearance` the plan enters at some
/// u ≥ u0, ordered by where along the plan the first contact happens, with that u. An obstacle
/// with a non-finite centre or radius is an error (every comparison with NaN is false, so it
/// would silently never conflict).
pub fn conflicts(
    plan: &Trajectory,
    u0: f64,
    obstacles: &[Obstacle],
    clearance: f64,
    samples_per_span: usize,
) -> Result<Vec<(usize, f64)>, SplineError> {
    if obstacles
        .iter()
        .any(|o| !(o.center.iter().all(|c| c.is_finite()) && o.radius.is_finite()))
    {
        return Err(SplineError::NonFinite {
            what: "an obstacle",
        });
    }
    let spline = &plan.spline;
    let p = spline.degree();
    let cps = spline.control_points();
    let mut found: Vec<(usize, f64)> = Vec::new();
    let mut curve = SplineEvaluator::new(spline);
    for (k, a, b) in spline.spans() {
        if b < u0 {
            continue;
        }
        let hull = &cps[k - p..=k];
        let (lo, hi) = hull.iter().fold(
            (
                Point::repeat(f64::INFINITY),
                Point::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), q| (lo.inf(q), hi.sup(q)),
        );
        // Obstacles whose inflated disc reaches this span's hull, not yet found on earlier spans.
        let candidates: Vec<usize> = (0..obstacles.len())
            .filter(|&i| {
                let o = &obstacles[i];
                let nearest = o.center.sup(&lo).inf(&hi);
                !found.iter().any(|&(j, _)| j == i)
                    && (nearest - o.center).norm() < o.radius + clearance
            })
            .collect();
        if candidates.is_empty() {
            continue;
        }
        // One dense pass over the span, each sample tested against every candidate.
        let a = a.max(u0);
        let count = span_samples(plan, a, b, samples_per_span);
        let h = (b - a) / count as f64;
        let mut pending = candidates;
        for s in 0..=count {
            let u = (a + h * s as f64).min(1.0);
            let p = curve.point(u)?;
            pending.retain(|&i| {
                let o = &obstacles[i];
                let inside = (p - o.center).norm() < o.radius + clearance;
                if inside {
                    found.push((i, u));
                }
                !inside
            });
            if pending.is_empty() {
                break;
            }
        }
    }
    found.sort_by(|x, y| x.1.total_cmp(&y.1));
    Ok(found)
}

/// The conflict a decision handles: the first obstacle met along the plan together with the
/// other conflicting obstacles whose centres lie within `group_radius` of it (their mean centre
/// is p_so, SPEC §5). Returns indices into `obstacles`; empty when there is no conflict.
pub fn first_conflict_group(
    found: &[(usize, f64)],
    obstacles: &[Obstacle],
    group_radius: f64,
) -> Vec<usize> {
    let Some(&(first, _)) = found.first() else {
        return Vec::new();
    };
    let c = obstacles[first].center;
    found
        .iter()
        .map(|&(i, _)| i)
        .filter(|&i| (obstacles[i].center - c).norm() <= group_radius)
        .collect()
}
