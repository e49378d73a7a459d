//! The B-spline a CL-RRT* trajectory flies as: the free control points of the refined plan fitted
//! to the closed-loop path by weighted linear least squares.
//!
//! The knots do not move, so the curve and its real-time derivatives are linear in the free
//! points (3.29). At every state of the path, and beyond its end along the current plan up to the
//! end of the free points' supports, the fit matches position, velocity and acceleration,
//! weighted 1, τ² and τ⁴ with τ = [`FIT_TIME_SCALE_S`], and penalises the jerk by
//! `jerk_weight` · τ⁶ · ‖j‖², which keeps the spline from ringing where the path's jerk switches.
//! The normal equations (one matrix for both coordinates) are solved by Cholesky.

use super::closed_loop::State;
use knotfly_envs::bspline::{MAX_DEGREE, Point, SplineError, Trajectory};
use nalgebra::{DMatrix, DVector};

/// τ: the time scale that makes the fit's velocity, acceleration and jerk terms comparable with
/// its position term, seconds.
pub const FIT_TIME_SCALE_S: f64 = 0.1;

const ORDER: usize = MAX_DEGREE + 1;

/// `base` with control points `free` (sorted) fitted to `path` and, after it, to `base` itself
/// (the current plan, unchanged there). `None` when the normal equations are singular.
pub fn fit(
    base: &Trajectory,
    free: &[usize],
    path: &[State],
    jerk_weight: f64,
) -> Result<Option<Trajectory>, SplineError> {
    let spline = &base.spline;
    let (p, t) = (spline.degree(), base.duration());
    let (Some(&first), Some(&last)) = (free.first(), free.last()) else {
        return Ok(None);
    };
    let end_s = spline.knots()[last + p + 1] * t;
    let mut slot = vec![usize::MAX; spline.len()];
    for (s, &i) in free.iter().enumerate() {
        slot[i] = s;
    }
    let n = free.len();
    let tau = FIT_TIME_SCALE_S;
    let weights = [1.0, tau * tau, tau.powi(4), jerk_weight * tau.powi(6)];
    let scale = [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)];
    let mut normal = DMatrix::<f64>::zeros(n, n);
    let mut rhs = [DVector::<f64>::zeros(n), DVector::<f64>::zeros(n)];
    let mut ders = [[0.0; ORDER]; ORDER];
    let mut add = |time: f64, target: [Point; 3]| -> Result<(), SplineError> {
        let u = (time / t).clamp(0.0, 1.0);
        let k = spline.basis_derivatives(u, 3, &mut ders)?;
        // The fixed points' part of (p, v, a, j) and each free point's basis derivatives.
        let mut fixed = [Point::zeros(); 4];
        let mut basis: [(usize, [f64; 4]); ORDER] = [(usize::MAX, [0.0; 4]); ORDER];
        for (j, entry) in basis.iter_mut().enumerate().take(p + 1) {
            let i = k - p + j;
            let b = [0, 1, 2, 3].map(|d| ders[d][j] * scale[d]);
            if slot[i] == usize::MAX {
                for (f, bd) in fixed.iter_mut().zip(b) {
                    *f += spline.control_points()[i] * bd;
                }
            }
            *entry = (slot[i], b);
        }
        for d in 0..4 {
            let goal = if d < 3 { target[d] } else { Point::zeros() };
            let residual = goal - fixed[d];
            for &(si, bi) in basis.iter().take(p + 1) {
                if si == usize::MAX {
                    continue;
                }
                let w = weights[d] * bi[d];
                rhs[0][si] += w * residual.x;
                rhs[1][si] += w * residual.y;
                for &(sj, bj) in basis.iter().take(p + 1) {
                    if sj != usize::MAX {
                        normal[(si, sj)] += w * bj[d];
                    }
                }
            }
        }
        Ok(())
    };
    let start_s = spline.knots()[first] * t;
    let mut until = start_s;
    for state in path.iter().filter(|s| s.t >= start_s && s.t <= end_s) {
        add(state.t, [state.p, state.v, state.a])?;
        until = state.t;
    }
    // Past the path: the current plan, one sample per step.
    let mut plan = [Point::zeros(); 3];
    let steps = ((end_s - until) / super::closed_loop::STEP_S).ceil() as usize;
    for s in 1..=steps {
        let time = (until + super::closed_loop::STEP_S * s as f64).min(end_s);
        base.state_at((time / t).clamp(0.0, 1.0), &mut plan)?;
        add(time, plan)?;
    }
    let Some(cholesky) = normal.cholesky() else {
        return Ok(None);
    };
    let [x, y] = rhs.map(|b| cholesky.solve(&b));
    let mut fitted = spline.clone();
    for (s, &i) in free.iter().enumerate() {
        let target = Point::new(x[s], y[s]);
        fitted.relocate(i, target - fitted.control_points()[i])?;
    }
    Ok(Some(Trajectory::new(fitted, t)?))
}
