//! The penalty problem a horizon optimizer solves, in EGO-Planner's manner (Zhou et al., 2021):
//! the free control points of a plan, and a cost that sums, over samples of the interval those
//! points move, a smoothness term, a collision penalty against inflated obstacles and
//! feasibility penalties on the speed band, acceleration, jerk and tilt.
//!
//! The knots never change during a solve, so by (3.29) the curve and its derivatives are linear
//! in the control points: each sample stores the constant part from the fixed points and its
//! basis derivatives for the free ones, and one pass over the samples gives the cost and its
//! gradient. Per sample of duration w (seconds), with state (p, v, a, j):
//!
//! * smoothness: ‖j‖²/j_max² + ‖a‖²/a_max²;
//! * collision: Σₒ λ_c (max(0, Rₒ − ‖p − cₒ‖)/c)², Rₒ the obstacle's radius plus the clearance
//!   c = r_vehicle + d_safe plus an inflation;
//! * feasibility: λ_f (max(0, ‖v‖²/v̄² − 1)² + max(0, 1 − ‖v‖²/v̲²)² + max(0, ‖a‖²/ā² − 1)² +
//!   max(0, ‖j‖²/j̄² − 1)²), the limits tightened by a fraction. The tilt is held by the
//!   acceleration bound: ā = min(a_max, g tan tilt_max), because the roll and the pitch are each
//!   at most the total tilt atan(‖a‖/g) (docs/replanner.md, "Horizon optimizer").

use super::lbfgs::Objective;
use crate::bspline::{BSpline, MAX_DEGREE, Point, SplineError, Trajectory};
use crate::forest::Obstacle;
use crate::replanner::Limits;

/// The penalties' weights and margins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Penalties {
    /// λ_c: collision.
    pub collision: f64,
    /// λ_f: feasibility.
    pub feasibility: f64,
    /// Added to every obstacle's reach, metres.
    pub inflation_m: f64,
    /// The fraction each dynamic limit is tightened by.
    pub limit_margin: f64,
}

impl Default for Penalties {
    fn default() -> Self {
        Self {
            collision: 1000.0,
            feasibility: 1000.0,
            inflation_m: 0.08,
            limit_margin: 0.04,
        }
    }
}

const ORDER: usize = MAX_DEGREE + 1;

/// One sample: the fixed points' contribution to (p, v, a, j) in real time, and per nonzero
/// basis function its free slot (`usize::MAX`: fixed) and its four derivatives.
#[derive(Debug, Clone)]
struct Sample {
    fixed: [Point; 4],
    basis: [(usize, [f64; 4]); ORDER],
    weight: f64,
}

/// A plan with some control points free.
#[derive(Debug, Clone)]
pub struct SplineProblem {
    spline: BSpline,
    duration: f64,
    /// Indices of the free control points; variable 2s, 2s + 1 are point `free[s]`'s x, y.
    free: Vec<usize>,
    samples: Vec<Sample>,
    obstacles: Vec<Obstacle>,
    /// (squared) v_max, v_min, ā, j̄ after tightening; the clearance c.
    v_max2: f64,
    v_min2: f64,
    a_max2: f64,
    j_max2: f64,
    smooth_a2: f64,
    smooth_j2: f64,
    clearance: f64,
    penalties: Penalties,
}

impl SplineProblem {
    /// The problem of moving control points `free` (sorted) of `plan`, sampled `per_span` times
    /// per knot span over the interval they move, against `obstacles`.
    pub fn new(
        plan: &Trajectory,
        free: Vec<usize>,
        obstacles: Vec<Obstacle>,
        limits: &Limits,
        penalties: Penalties,
        per_span: usize,
    ) -> Result<Self, SplineError> {
        let spline = plan.spline.clone();
        let (p, t) = (spline.degree(), plan.duration());
        let knots = spline.knots();
        let (from, to) = match (free.first(), free.last()) {
            (Some(&a), Some(&b)) => (knots[a], knots[b + p + 1]),
            _ => (1.0, 0.0),
        };
        let mut slot = vec![usize::MAX; spline.len()];
        for (s, &i) in free.iter().enumerate() {
            slot[i] = s;
        }
        let scale = [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)];
        let mut samples = Vec::new();
        let mut ders = [[0.0; ORDER]; ORDER];
        let spans: Vec<(usize, f64, f64)> = spline
            .spans()
            .filter(|&(_, a, b)| b > from && a < to)
            .collect();
        for (_, a, b) in spans {
            let h = (b - a) / per_span as f64;
            for s in 0..per_span {
                let u = a + h * (s as f64 + 0.5);
                let k = spline.basis_derivatives(u, 3, &mut ders)?;
                let mut sample = Sample {
                    fixed: [Point::zeros(); 4],
                    basis: [(usize::MAX, [0.0; 4]); ORDER],
                    weight: h * t,
                };
                for (j, entry) in sample.basis.iter_mut().enumerate().take(p + 1) {
                    let i = k - p + j;
                    let n = [0, 1, 2, 3].map(|d| ders[d][j] * scale[d]);
                    if slot[i] == usize::MAX {
                        for (fixed, nd) in sample.fixed.iter_mut().zip(n) {
                            *fixed += spline.control_points()[i] * nd;
                        }
                    }
                    *entry = (slot[i], n);
                }
                samples.push(sample);
            }
        }
        let shrink = 1.0 - penalties.limit_margin;
        let a_bar = limits.acceleration_bound() * shrink;
        Ok(Self {
            spline,
            duration: t,
            free,
            samples,
            obstacles,
            v_max2: (limits.v_max * shrink).powi(2),
            v_min2: (limits.v_min * (2.0 - shrink)).powi(2),
            a_max2: a_bar * a_bar,
            j_max2: (limits.j_max * shrink).powi(2),
            smooth_a2: limits.a_max * limits.a_max,
            smooth_j2: limits.j_max * limits.j_max,
            clearance: limits.clearance,
            penalties,
        })
    }

    /// The variables of the plan's present control points.
    pub fn variables(&self) -> Vec<f64> {
        let cps = self.spline.control_points();
        self.free
            .iter()
            .flat_map(|&i| [cps[i].x, cps[i].y])
            .collect()
    }

    /// The plan with the free points at `x`.
    pub fn plan(&self, x: &[f64]) -> Result<Trajectory, SplineError> {
        let mut spline = self.spline.clone();
        for (s, &i) in self.free.iter().enumerate() {
            let target = Point::new(x[2 * s], x[2 * s + 1]);
            spline.relocate(i, target - spline.control_points()[i])?;
        }
        Trajectory::new(spline, self.duration)
    }

    /// The number of samples (the work of one evaluation).
    pub fn sample_count(&self) -> usize {
        self.samples.len()
    }

    /// Multiplies the collision and feasibility weights by `factor`: a penalty method's
    /// continuation, for a solution that still breaks a constraint by a little.
    pub fn stiffen(&mut self, factor: f64) {
        self.penalties.collision *= factor;
        self.penalties.feasibility *= factor;
    }
}

/// max(0, x)² and its derivative.
fn hinge2(x: f64) -> (f64, f64) {
    if x > 0.0 {
        (x * x, 2.0 * x)
    } else {
        (0.0, 0.0)
    }
}

impl Objective for SplineProblem {
    fn value_and_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> f64 {
        gradient.iter_mut().for_each(|g| *g = 0.0);
        let Penalties {
            collision,
            feasibility,
            inflation_m,
            ..
        } = self.penalties;
        let mut total = 0.0;
        for sample in &self.samples {
            let mut state = sample.fixed;
            for &(slot, n) in &sample.basis {
                if slot != usize::MAX {
                    let point = Point::new(x[2 * slot], x[2 * slot + 1]);
                    for d in 0..4 {
                        state[d] += point * n[d];
                    }
                }
            }
            let [pos, vel, acc, jerk] = state;
            let mut grad = [Point::zeros(); 4];
            let mut cost =
                acc.norm_squared() / self.smooth_a2 + jerk.norm_squared() / self.smooth_j2;
            grad[2] += acc * (2.0 / self.smooth_a2);
            grad[3] += jerk * (2.0 / self.smooth_j2);
            for o in &self.obstacles {
                let away = pos - o.center;
                let reach = o.radius + self.clearance + inflation_m;
                let d2 = away.norm_squared();
                if d2 < reach * reach {
                    let d = d2.sqrt().max(1e-9);
                    let (h, dh) = hinge2((reach - d) / self.clearance);
                    cost += collision * h;
                    grad[0] -= away * (collision * dh / (self.clearance * d));
                }
            }
            let speed2 = vel.norm_squared();
            let terms = [
                (1, speed2 / self.v_max2 - 1.0, 1.0 / self.v_max2),
                (1, 1.0 - speed2 / self.v_min2, -1.0 / self.v_min2),
                (2, acc.norm_squared() / self.a_max2 - 1.0, 1.0 / self.a_max2),
                (
                    3,
                    jerk.norm_squared() / self.j_max2 - 1.0,
                    1.0 / self.j_max2,
                ),
            ];
            for (d, excess, per_square) in terms {
                let (h, dh) = hinge2(excess);
                if h > 0.0 {
                    cost += feasibility * h;
                    // d‖s‖²/ds = 2s.
                    grad[d] += state[d] * (feasibility * dh * per_square * 2.0);
                }
            }
            total += sample.weight * cost;
            for &(slot, n) in &sample.basis {
                if slot != usize::MAX {
                    let mut g = Point::zeros();
                    for d in 0..4 {
                        g += grad[d] * n[d];
                    }
                    gradient[2 * slot] += sample.weight * g.x;
                    gradient[2 * slot + 1] += sample.weight * g.y;
                }
            }
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replanner::ReplannerConfig;

    /// The analytic gradient matches central differences of the value.
    #[test]
    fn gradient_matches_finite_differences() {
        let cfg = ReplannerConfig::default_preset();
        let spline =
            BSpline::straight_line(6, 20, Point::new(0.0, 0.0), Point::new(30.0, 0.0)).unwrap();
        let plan = Trajectory::new(spline, 3.0).unwrap();
        let obstacles = vec![
            Obstacle::new(15.0, 0.2, 0.3),
            Obstacle::new(18.0, -0.3, 0.2),
        ];
        let mut problem = SplineProblem::new(
            &plan,
            (6..14).collect(),
            obstacles,
            &cfg.limits(),
            Penalties::default(),
            8,
        )
        .unwrap();
        let mut x = problem.variables();
        // A bend, so that every penalty is active somewhere.
        for (s, v) in x.iter_mut().enumerate() {
            if s % 2 == 1 {
                *v += 0.8 * ((s / 2) as f64 - 3.5).cos();
            }
        }
        let mut g = vec![0.0; x.len()];
        let value = problem.value_and_gradient(&x, &mut g);
        assert!(value > 0.0);
        let mut scratch = vec![0.0; x.len()];
        for i in 0..x.len() {
            let h = 1e-6;
            let (mut up, mut down) = (x.clone(), x.clone());
            up[i] += h;
            down[i] -= h;
            let numeric = (problem.value_and_gradient(&up, &mut scratch)
                - problem.value_and_gradient(&down, &mut scratch))
                / (2.0 * h);
            let scale = 1.0 + numeric.abs();
            assert!(
                (numeric - g[i]).abs() < 1e-4 * scale,
                "{i}: {numeric} vs {}",
                g[i]
            );
        }
    }
}
