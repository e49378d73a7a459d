//! The constraints (3.40)–(3.45) and the agility cost (3.39) at constraint samples, in one
//! accumulator that both scorers of a relocation feed: [`super::Decision::evaluate`] (the base
//! curve plus the moved basis functions, for searches that score many candidates) and
//! [`super::Decision::score_plan`] (the relocated spline itself, the check [`super::replan`]
//! returns a plan on).
//!
//! A sample costs no trigonometry, and a square root only where an obstacle distance lowers the
//! clearance margin or a constraint breaks: speed, acceleration, jerk and obstacle distance are
//! compared squared, the tilt on squared sines ([`PlanarAttitude`]), and the limits margin comes
//! from the extremes at the end.

use super::{AgilityWeights, Evaluation, Limits, Verdict};
use crate::bspline::Point;
use crate::flatness::PlanarAttitude;
use crate::forest::Obstacle;

/// The clearance margin an [`Evaluation`] reports is capped here, metres: obstacles farther than
/// this from the modified interval need not be visited at all.
pub const CLEARANCE_HORIZON_M: f64 = 1.0;

/// Accumulates the verdict, the margins, the violation and the agility cost over samples.
#[derive(Debug, Clone)]
pub struct Scorer<'a> {
    limits: &'a Limits,
    /// The agility cost's coefficients of ‖a‖², ‖j‖² and ‖ω‖²: wₐ/a_ref², w_j/j_ref², w_ω/ω_ref².
    cost_per_square: [f64; 3],
    attitude: PlanarAttitude,
    tilt_sine2_limit: f64,
    verdict: Verdict,
    violation: f64,
    cost: f64,
    clearance_margin: f64,
    min_speed2: f64,
    max_speed2: f64,
    max_acc2: f64,
    max_jerk2: f64,
    max_tilt_sine2: f64,
}

impl<'a> Scorer<'a> {
    pub fn new(limits: &'a Limits, weights: &AgilityWeights, yaw: f64) -> Self {
        let tilt_sine = limits.tilt_max.min(std::f64::consts::FRAC_PI_2).sin();
        let w = weights;
        Self {
            limits,
            cost_per_square: [
                w.acceleration / (w.acceleration_ref * w.acceleration_ref),
                w.jerk / (w.jerk_ref * w.jerk_ref),
                w.body_rate / (w.body_rate_ref * w.body_rate_ref),
            ],
            attitude: PlanarAttitude::new(yaw),
            tilt_sine2_limit: tilt_sine * tilt_sine,
            verdict: Verdict::Accepted,
            violation: 0.0,
            cost: 0.0,
            clearance_margin: CLEARANCE_HORIZON_M,
            min_speed2: f64::INFINITY,
            max_speed2: 0.0,
            max_acc2: 0.0,
            max_jerk2: 0.0,
            max_tilt_sine2: 0.0,
        }
    }

    /// Records a broken constraint: adds its excess to the violation and keeps the first verdict.
    fn flag(&mut self, v: Verdict, slack: f64) {
        self.violation += -slack;
        if self.verdict == Verdict::Accepted {
            self.verdict = v;
        }
    }

    /// One sample: position, velocity, acceleration and jerk in real time, the quadrature weight
    /// `dt` (seconds) of the agility cost, and the obstacles it may be near.
    #[inline(always)]
    pub fn add(&mut self, dt: f64, [pos, vel, acc, jerk]: &[Point; 4], obstacles: &[Obstacle]) {
        let l = self.limits;
        for o in obstacles {
            let reach = o.radius + l.clearance;
            let d2 = (pos - o.center).norm_squared();
            // Only a distance that breaks the constraint or lowers the margin needs the root.
            let lower = reach + self.clearance_margin;
            if d2 < reach * reach || (lower > 0.0 && d2 < lower * lower) {
                let m = d2.sqrt() - reach;
                self.clearance_margin = self.clearance_margin.min(m);
                if m < 0.0 {
                    self.flag(Verdict::Collision, m / l.clearance);
                }
            }
        }
        let speed2 = vel.norm_squared();
        let acc2 = acc.norm_squared();
        let jerk2 = jerk.norm_squared();
        self.min_speed2 = self.min_speed2.min(speed2);
        self.max_speed2 = self.max_speed2.max(speed2);
        self.max_acc2 = self.max_acc2.max(acc2);
        self.max_jerk2 = self.max_jerk2.max(jerk2);

        if speed2 < l.v_min * l.v_min {
            self.flag(Verdict::TooSlow, speed2.sqrt() / l.v_min - 1.0);
        }
        if speed2 > l.v_max * l.v_max {
            self.flag(Verdict::TooFast, 1.0 - speed2.sqrt() / l.v_max);
        }
        if acc2 > l.a_max * l.a_max {
            self.flag(Verdict::Acceleration, 1.0 - acc2.sqrt() / l.a_max);
        }
        if jerk2 > l.j_max * l.j_max {
            self.flag(Verdict::Jerk, 1.0 - jerk2.sqrt() / l.j_max);
        }
        // sin²φ = n/d and sin²θ: divide only where one raises the largest so far or breaks.
        let parts = self.attitude.sine_squared_parts(*acc);
        let mut broken = false;
        for (n, d) in parts {
            if n > self.max_tilt_sine2 * d {
                self.max_tilt_sine2 = n / d;
            }
            broken |= n > self.tilt_sine2_limit * d;
        }
        if broken {
            let [(rn, rd), (pn, pd)] = parts;
            let tilt = (rn / rd).max(pn / pd).sqrt().asin();
            self.flag(Verdict::Tilt, 1.0 - tilt / l.tilt_max);
        }
        let [ka, kj, kw] = self.cost_per_square;
        let rate2 = PlanarAttitude::body_rate_squared(*acc, *jerk);
        self.cost += dt * (ka * acc2 + kj * jerk2 + kw * rate2);
    }

    /// The evaluation of every sample added (a plan with none is accepted at zero cost).
    pub fn finish(self) -> Evaluation {
        let l = self.limits;
        let limits_margin = if self.min_speed2.is_finite() {
            [
                self.min_speed2.sqrt() / l.v_min - 1.0,
                1.0 - self.max_speed2.sqrt() / l.v_max,
                1.0 - self.max_acc2.sqrt() / l.a_max,
                1.0 - self.max_jerk2.sqrt() / l.j_max,
                1.0 - self.max_tilt_sine2.sqrt().asin() / l.tilt_max,
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min)
        } else {
            f64::INFINITY
        };
        Evaluation {
            verdict: self.verdict,
            agility_cost: self.cost,
            clearance_margin: self.clearance_margin,
            limits_margin,
            violation: self.violation,
        }
    }
}

/// The obstacles of `obstacles` whose inflated disc comes within [`CLEARANCE_HORIZON_M`] of the
/// box [lo, hi] (which holds a span by the strong convex hull property), into `out`.
pub fn obstacles_near(
    obstacles: &[Obstacle],
    clearance: f64,
    (lo, hi): (Point, Point),
    out: &mut Vec<Obstacle>,
) {
    out.clear();
    out.extend(obstacles.iter().filter(|o| {
        let nearest = o.center.sup(&lo).inf(&hi);
        (nearest - o.center).norm_squared() < (o.radius + clearance + CLEARANCE_HORIZON_M).powi(2)
    }));
}
