//! Conflict detection (Alg. 4, line 1): which sensed obstacles' inflated discs the remaining plan
//! p(u), u ≥ u0, enters. A span is sampled densely only when the bounding box of its p+1
//! control points (which contains the span by the strong convex hull property) comes within an
//! obstacle's inflated radius, and within it the samples the curve's speed bound shows cannot
//! be inside a disc are skipped, so the check is cheap on a long plan.

use crate::bspline::{
    Point, SplineError, SplineEvaluator, Trajectory, bounding_box, box_distance_squared,
};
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
    let mut curve = SplineEvaluator::new(&plan.spline);
    scan(
        &mut curve,
        plan,
        u0,
        obstacles,
        clearance,
        samples_per_span,
        None,
    )
}

/// Obstacles whose centres lie within this distance of the first conflicting one are handled
/// by the same decision (their mean centre is p_so).
pub const CONFLICT_GROUP_RADIUS: f64 = 1.0;

/// The conflict a replan handles, [`first_conflict_group`] of [`conflicts`], found with less
/// work: once the knot span holding the first contact is scanned, the rest of the plan is only
/// scanned for the obstacles that could join the group (centres within `group_radius` of the
/// first one's), and not at all when there are none.
pub fn conflict_group(
    plan: &Trajectory,
    u0: f64,
    obstacles: &[Obstacle],
    clearance: f64,
    samples_per_span: usize,
    group_radius: f64,
) -> Result<Vec<usize>, SplineError> {
    let mut curve = SplineEvaluator::new(&plan.spline);
    conflict_group_on(
        &mut curve,
        plan,
        u0,
        obstacles,
        clearance,
        samples_per_span,
        group_radius,
    )
}

/// [`conflict_group`] evaluating the plan through `curve` (an evaluator of `plan.spline`), whose
/// span polynomials the caller may use again.
pub(crate) fn conflict_group_on(
    curve: &mut SplineEvaluator,
    plan: &Trajectory,
    u0: f64,
    obstacles: &[Obstacle],
    clearance: f64,
    samples_per_span: usize,
    group_radius: f64,
) -> Result<Vec<usize>, SplineError> {
    let found = scan(
        curve,
        plan,
        u0,
        obstacles,
        clearance,
        samples_per_span,
        Some(group_radius),
    )?;
    Ok(first_conflict_group(&found, obstacles, group_radius))
}

/// [`conflicts`]; with a group radius, the scan narrows to the first conflict's group (see
/// [`conflict_group`]). An obstacle's contact u is the first sample inside its disc either way.
fn scan(
    curve: &mut SplineEvaluator,
    plan: &Trajectory,
    u0: f64,
    obstacles: &[Obstacle],
    clearance: f64,
    samples_per_span: usize,
    group_radius: Option<f64>,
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
    let mut pending: Vec<usize> = Vec::new();
    // Only obstacles whose inflated disc reaches the box of the remaining plan's control points
    // can be entered (most of what the sensor has seen is behind the vehicle).
    let Some((first_span, _, _)) = spline.spans().find(|&(_, _, b)| b >= u0) else {
        return Ok(found);
    };
    let reaches = |o: &Obstacle, (lo, hi): (Point, Point)| {
        box_distance_squared(o.center, (lo, hi)) < (o.radius + clearance).powi(2)
    };
    let remaining = bounding_box(&cps[first_span - p..]);
    let mut relevant: Vec<usize> = (0..obstacles.len())
        .filter(|&i| reaches(&obstacles[i], remaining))
        .collect();
    let mut narrowed = false;
    for (k, a, b) in spline.spans() {
        if b < u0 {
            continue;
        }
        if let (Some(radius), false, Some(first)) = (group_radius, narrowed, earliest(&found)) {
            // Every contact on later spans comes after the first one, found on an earlier span:
            // only obstacles that could join its group are still of interest.
            let c = obstacles[first].center;
            relevant.retain(|&i| {
                (obstacles[i].center - c).norm() <= radius && !found.iter().any(|&(j, _)| j == i)
            });
            narrowed = true;
        }
        if narrowed && relevant.is_empty() {
            break;
        }
        let hull = bounding_box(&cps[k - p..=k]);
        // Obstacles whose inflated disc reaches this span's hull, not yet found on earlier spans.
        pending.clear();
        pending.extend(
            relevant
                .iter()
                .copied()
                .filter(|&i| !found.iter().any(|&(j, _)| j == i) && reaches(&obstacles[i], hull)),
        );
        if pending.is_empty() {
            continue;
        }
        // One pass over the span's samples, each tested against every candidate, skipping the
        // samples the curve cannot reach an inflated disc by: |dp/du| ≤ `speed` on the span
        // (the hull of its derivative control points), so a sample with a gap g to the nearest
        // disc is followed by none inside it before g / speed.
        let speed = hull_speed(spline, k);
        let a = a.max(u0);
        // The whole span is out of reach when its start is farther from every candidate's disc
        // than the span can travel: no sample needs testing.
        let start = curve.point(a)?;
        let reach = speed * (b - a) * 1.001;
        if pending.iter().all(|&i| {
            let o = &obstacles[i];
            (start - o.center).norm() - (o.radius + clearance) > reach
        }) {
            continue;
        }
        let count = span_samples(plan, a, b, samples_per_span);
        let h = (b - a) / count as f64;
        let mut s = 0;
        while s <= count && !pending.is_empty() {
            let u = (a + h * s as f64).min(1.0);
            let p = curve.point(u)?;
            let mut gap = f64::INFINITY;
            pending.retain(|&i| {
                let o = &obstacles[i];
                let g = (p - o.center).norm() - (o.radius + clearance);
                if g < 0.0 {
                    found.push((i, u));
                }
                gap = gap.min(g);
                g >= 0.0
            });
            // 0.999: the skipped samples stay strictly short of the bound despite rounding.
            let skip = (0.999 * gap / (speed * h)).ceil();
            s += if skip.is_finite() && skip > 1.0 {
                skip.min(count as f64) as usize
            } else {
                1
            };
        }
    }
    found.sort_by(|x, y| x.1.total_cmp(&y.1));
    Ok(found)
}

/// The obstacle of the earliest contact in `found` (the first pushed among equal ones).
fn earliest(found: &[(usize, f64)]) -> Option<usize> {
    found
        .iter()
        .fold(None, |best: Option<(usize, f64)>, &(i, u)| match best {
            Some((_, v)) if v <= u => best,
            _ => Some((i, u)),
        })
        .map(|(i, _)| i)
}

/// An upper bound on |dp/du| over knot span `k`: the largest derivative control point
/// p (P_{i+1} − P_i)/(u_{i+p+1} − u_{i+1}), i = k−p … k−1 (A3.3), by the convex hull property.
pub fn hull_speed(spline: &crate::bspline::BSpline, k: usize) -> f64 {
    let p = spline.degree();
    let (cps, knots) = (spline.control_points(), spline.knots());
    let largest_squared = (k - p..k)
        .map(|i| {
            let du = knots[i + p + 1] - knots[i + 1];
            ((cps[i + 1] - cps[i]) * (p as f64 / du)).norm_squared()
        })
        .fold(0.0, f64::max);
    largest_squared.sqrt()
}

/// The conflict a decision handles: the first obstacle met along the plan together with the
/// other conflicting obstacles whose centres lie within `group_radius` of it (their mean centre
/// is p_so, docs/replanner.md). Returns indices into `obstacles`; empty when there is no conflict.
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
