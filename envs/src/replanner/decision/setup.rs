//! Setting a decision up (thesis Alg. 4, §3.3.2): the state and vehicle frame at u0, the knot
//! ū nearest the obstacle (the closest parameter), its insertion (3.30)–(3.31), and the control
//! points the safety rule (3.33) lets move.

use super::action::{basis_at, push_away, smooth_push};
use super::spans::{modified_spans, real_time_scale};
use super::{Decision, DecisionError, MAX_RELOCATED, VehicleFrame};
use crate::bspline::{
    BSpline, MAX_DEGREE, Point, SplineError, SplineEvaluator, Trajectory, bounding_box,
    box_distance_squared,
};
use crate::forest::Obstacle;
use crate::replanner::score::obstacles_near;
use crate::replanner::{ActionOrigin, ReplannerConfig, constraints};
use std::sync::OnceLock;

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
        let yaw = constraints::plan_yaw(plan)?;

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
            ActionOrigin::Zero => vec![Point::zeros(); moved.len()],
            ActionOrigin::SmoothPush => smooth_push(push, &inserted, &spans, &moved, &basis_u_bar)?,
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
/// among those the safety rule lets move (docs/replanner.md). When fewer than `count` points obey the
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
