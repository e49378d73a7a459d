//! Direct check of a plan against the constraints (3.40)–(3.45) by evaluating the spline itself
//! at every sample (its own per-span polynomials, [`SplineEvaluator`]), independent of
//! [`super::Decision`]'s fast path, which adds each moved basis function to the old curve. The flight
//! uses it on the whole flown path; tests use it to confirm every accepted relocation.

use super::conflict::span_samples;
use super::{Limits, Verdict};
use crate::bspline::{SplineError, SplineEvaluator, Trajectory};
use crate::flatness::PlanarAttitude;
use crate::forest::Obstacle;

/// Slack allowed by a check: metres on clearance, a relative fraction on the dynamic limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub clearance: f64,
    pub limits: f64,
}

impl Tolerance {
    pub const EXACT: Tolerance = Tolerance {
        clearance: 0.0,
        limits: 0.0,
    };
}

/// Checks `plan` on [from, to] at `per_span` samples per knot span (plus the end) against the
/// obstacles and limits, at constant yaw `yaw`. Returns the first broken constraint found.
pub fn check_plan(
    plan: &Trajectory,
    interval: (f64, f64),
    obstacles: &[Obstacle],
    limits: &Limits,
    yaw: f64,
    per_span: usize,
    tol: Tolerance,
) -> Result<Verdict, SplineError> {
    let first = first_violation(plan, interval, obstacles, limits, yaw, per_span, tol)?;
    Ok(first.map_or(Verdict::Accepted, |(verdict, _)| verdict))
}

/// [`check_plan`]'s first broken constraint with the parameter u of the sample where it breaks
/// (samples are checked in increasing u); `None` when every sample passes.
pub fn first_violation(
    plan: &Trajectory,
    (from, to): (f64, f64),
    obstacles: &[Obstacle],
    limits: &Limits,
    yaw: f64,
    per_span: usize,
    tol: Tolerance,
) -> Result<Option<(Verdict, f64)>, SplineError> {
    let grow = 1.0 + tol.limits;
    let spans = plan.spline.spans().filter(|&(_, a, b)| b > from && a < to);
    let mut us: Vec<f64> = spans
        .flat_map(|(_, a, b)| {
            let count = span_samples(plan, a, b, per_span);
            let h = (b - a) / count as f64;
            (0..count).map(move |s| a + h * s as f64)
        })
        .filter(|&u| u >= from && u <= to)
        .collect();
    us.push(to);
    let t = plan.duration();
    let scale = [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)];
    let attitude = PlanarAttitude::new(yaw);
    // |φ|, |θ| ≤ tilt ⇔ their sines ≤ sin(tilt) (asin is monotonic; tilt beyond 90° never binds).
    let tilt_sine_limit = (limits.tilt_max * grow)
        .min(std::f64::consts::FRAC_PI_2)
        .sin();
    let mut curve = SplineEvaluator::new(&plan.spline);
    for u in us {
        let mut d = curve.derivatives(u)?;
        for (dk, s) in d.iter_mut().zip(scale) {
            *dk *= s;
        }
        let [pos, vel, acc, jerk] = d;
        if obstacles
            .iter()
            .any(|o| (pos - o.center).norm() < o.radius + limits.clearance - tol.clearance)
        {
            return Ok(Some((Verdict::Collision, u)));
        }
        let speed = vel.norm();
        let tilt_sine = attitude.at(acc, jerk).tilt_sine;
        let verdict = if speed * grow < limits.v_min {
            Verdict::TooSlow
        } else if speed > limits.v_max * grow {
            Verdict::TooFast
        } else if acc.norm() > limits.a_max * grow {
            Verdict::Acceleration
        } else if jerk.norm() > limits.j_max * grow {
            Verdict::Jerk
        } else if tilt_sine > tilt_sine_limit {
            Verdict::Tilt
        } else {
            continue;
        };
        return Ok(Some((verdict, u)));
    }
    Ok(None)
}

/// The constant yaw of a plan: the heading of its initial velocity, which on a clamped spline
/// points along P₁ − P₀ (p′(0) = p (P₁ − P₀)/u_{p+1}); 0 when the plan starts at rest.
pub fn plan_yaw(plan: &Trajectory) -> Result<f64, SplineError> {
    let spline = &plan.spline;
    Ok(match spline.control_points() {
        [p0, p1, ..] if spline.degree() > 0 => {
            let v = p1 - p0;
            v.y.atan2(v.x)
        }
        _ => 0.0,
    })
}
