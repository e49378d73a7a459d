//! The constraints (3.40)–(3.45) and the agility cost (3.39) of a relocation, in one
//! accumulator that both scorers of a relocation feed: [`super::Decision::evaluate`] (the base
//! curve plus the moved basis functions, for searches that score many candidates) and
//! [`super::Decision::score_plan`] (the relocated spline itself, the check [`super::replan`]
//! returns a plan on).
//!
//! * Constraints hold at the constraint samples ([`Scorer::constrain`]). A sample costs no
//!   trigonometry, and a square root only where an obstacle distance lowers the clearance margin
//!   or a constraint breaks: speed, acceleration, jerk and obstacle distance are compared
//!   squared, the tilt on squared sines ([`PlanarAttitude`]), and the limits margin comes from
//!   the extremes at the end. `score_plan` first tries to prove a whole knot span feasible from
//!   the convex hulls of its Bézier control points and of its derivatives' ([`SpanBounds`],
//!   [`Scorer::certify_dynamics`], [`Scorer::certify_clearance`]): a proof covers every sample
//!   of the span (and every point between), so the verdict is the one sampling would give, and
//!   only spans it cannot prove are sampled.
//!   Where a proof stands for the samples, the margins it records are its bounds, which are never
//!   above the sampled values: the margins `score_plan` reports are conservative.
//! * The agility cost is an integral over the modified interval, taken by 5-point
//!   Gauss–Legendre quadrature on each knot span ([`Scorer::integrate`]; exact for the ‖a‖² and
//!   ‖j‖² terms of a degree-6 spline, polynomials of degree 8 and 6 on a span).

use super::{AgilityWeights, Evaluation, Limits, Verdict};
use crate::bspline::{MAX_DEGREE, Point, SpanCurve, bounding_box, box_distance_squared};
use crate::flatness::PlanarAttitude;
use crate::forest::Obstacle;

/// The clearance margin an [`Evaluation`] reports is capped here, metres: obstacles farther than
/// this from the modified interval need not be visited at all.
pub const CLEARANCE_HORIZON_M: f64 = 1.0;

/// How a score changes with one sample's position, velocity, acceleration and jerk (real time):
/// its gradient with respect to each.
pub type StateGradient = [Point; 4];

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

    /// One constraint sample: position, velocity, acceleration and jerk in real time, and the
    /// obstacles it may be near.
    #[inline(always)]
    pub fn constrain(&mut self, [pos, vel, acc, jerk]: &[Point; 4], obstacles: &[Obstacle]) {
        self.clearance(*pos, obstacles);
        self.dynamics(*vel, *acc, *jerk);
    }

    /// The clearance constraint (3.40) at one sample's position.
    #[inline(always)]
    pub fn clearance(&mut self, pos: Point, obstacles: &[Obstacle]) {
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
    }

    /// The dynamic limits (3.41)–(3.45) at one sample's velocity, acceleration and jerk.
    #[inline(always)]
    pub fn dynamics(&mut self, vel: Point, acc: Point, jerk: Point) {
        let l = self.limits;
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
        let parts = self.attitude.sine_squared_parts(acc);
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
    }

    /// One quadrature node of the agility cost (3.39): its weight (seconds), acceleration and
    /// jerk in real time.
    #[inline(always)]
    pub fn integrate(&mut self, weight: f64, acc: Point, jerk: Point) {
        let [ka, kj, kw] = self.cost_per_square;
        let rate2 = PlanarAttitude::body_rate_squared(acc, jerk);
        self.cost += weight * (ka * acc.norm_squared() + kj * jerk.norm_squared() + kw * rate2);
    }

    /// The bounds of `curve` (one knot span of a plan lasting `duration` seconds) that the
    /// proofs take.
    pub fn span_bounds(&self, curve: &SpanCurve, duration: f64) -> SpanBounds {
        SpanBounds::new(curve, duration, &self.attitude)
    }

    /// Proves the dynamic limits on a whole knot span from its bounds: then records the bounds
    /// as the span's extremes and returns true. Returns false, recording nothing, when the
    /// bounds prove nothing; the span's samples must then be checked.
    pub fn certify_dynamics(&mut self, bounds: &SpanBounds) -> bool {
        let l = self.limits;
        let proved = bounds.min_speed >= l.v_min
            && bounds.max_speed2 <= l.v_max * l.v_max
            && bounds.max_acc2 <= l.a_max * l.a_max
            && bounds.max_jerk2 <= l.j_max * l.j_max
            && bounds.max_tilt_sine2 <= self.tilt_sine2_limit;
        if proved {
            self.min_speed2 = self.min_speed2.min(bounds.min_speed * bounds.min_speed);
            self.max_speed2 = self.max_speed2.max(bounds.max_speed2);
            self.max_acc2 = self.max_acc2.max(bounds.max_acc2);
            self.max_jerk2 = self.max_jerk2.max(bounds.max_jerk2);
            self.max_tilt_sine2 = self.max_tilt_sine2.max(bounds.max_tilt_sine2);
        }
        proved
    }

    /// Proves the clearance on a whole knot span from its box, against `obstacles` (every
    /// sensed obstacle near it): then records each one's distance to the box as the span's
    /// clearance and returns true. Returns false, recording nothing, otherwise.
    pub fn certify_clearance(&mut self, bounds: &SpanBounds, obstacles: &[Obstacle]) -> bool {
        let mut clearance = self.clearance_margin;
        for o in obstacles {
            let to_box = box_distance_squared(o.center, (bounds.lo, bounds.hi)).sqrt();
            let m = to_box - (o.radius + self.limits.clearance);
            if m < 0.0 {
                return false;
            }
            clearance = clearance.min(m);
        }
        self.clearance_margin = clearance;
        true
    }

    /// Whether every constraint added so far holds.
    pub fn is_feasible(&self) -> bool {
        self.verdict == Verdict::Accepted
    }

    /// The clearance margin of the samples added so far.
    pub fn clearance_margin(&self) -> f64 {
        self.clearance_margin
    }

    /// The violation of the samples added so far.
    pub fn violation(&self) -> f64 {
        self.violation
    }

    /// The extremes the limits margin comes from, so far: min ‖v‖², max ‖v‖², max ‖a‖²,
    /// max ‖j‖², max sin² of the tilt (the order of [`Scorer::limits_terms`]).
    pub fn extremes(&self) -> [f64; 5] {
        [
            self.min_speed2,
            self.max_speed2,
            self.max_acc2,
            self.max_jerk2,
            self.max_tilt_sine2,
        ]
    }

    /// The normalised slack of each dynamic limit at its extreme so far (the limits margin is
    /// the smallest): v_min, v_max, a_max, j_max, tilt_max.
    fn limits_terms(&self) -> [f64; 5] {
        let l = self.limits;
        [
            self.min_speed2.sqrt() / l.v_min - 1.0,
            1.0 - self.max_speed2.sqrt() / l.v_max,
            1.0 - self.max_acc2.sqrt() / l.a_max,
            1.0 - self.max_jerk2.sqrt() / l.j_max,
            1.0 - self.max_tilt_sine2.sqrt().asin() / l.tilt_max,
        ]
    }

    /// Which limit the limits margin is (an index of [`Scorer::extremes`]); `None` before any
    /// sample.
    pub fn binding_limit(&self) -> Option<usize> {
        if !self.min_speed2.is_finite() {
            return None;
        }
        let terms = self.limits_terms();
        (0..terms.len()).reduce(|best, t| if terms[t] < terms[best] { t } else { best })
    }

    /// The gradient of the slack of limit `limit` (an index of [`Scorer::extremes`]) at one
    /// sample's state: ±v̂/v_min or v_max, −â/a_max, −ĵ/j_max, −∇tilt/tilt_max.
    pub fn limit_gradient(&self, limit: usize, [_, vel, acc, jerk]: &[Point; 4]) -> StateGradient {
        let l = self.limits;
        let unit = |v: &Point| v.try_normalize(0.0).unwrap_or_else(Point::zeros);
        let mut g = [Point::zeros(); 4];
        match limit {
            0 => g[1] = unit(vel) / l.v_min,
            1 => g[1] = -unit(vel) / l.v_max,
            2 => g[2] = -unit(acc) / l.a_max,
            3 => g[3] = -unit(jerk) / l.j_max,
            _ => g[2] = -self.attitude.tilt_gradient(*acc) / l.tilt_max,
        }
        g
    }

    /// The gradient of the clearance to the nearest inflated disc of `obstacles` at `pos` (the
    /// unit vector away from its centre; zero when there is none).
    pub fn clearance_gradient(&self, pos: Point, obstacles: &[Obstacle]) -> Point {
        let reach = |o: &Obstacle| o.radius + self.limits.clearance;
        obstacles
            .iter()
            .map(|o| ((pos - o.center).norm() - reach(o), pos - o.center))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .and_then(|(_, away)| away.try_normalize(0.0))
            .unwrap_or_else(Point::zeros)
    }

    /// The gradient of the excess one sample adds to the violation ([`Scorer::constrain`]): the
    /// sum over the constraints it breaks of each excess's gradient (zero when it breaks none).
    pub fn excess_gradient(
        &self,
        [pos, vel, acc, jerk]: &[Point; 4],
        obstacles: &[Obstacle],
    ) -> StateGradient {
        let l = self.limits;
        let mut g = [Point::zeros(); 4];
        for o in obstacles {
            let away = pos - o.center;
            let d = away.norm();
            if d < o.radius + l.clearance && d > 0.0 {
                // excess −(d − reach)/clearance
                g[0] -= away / (d * l.clearance);
            }
        }
        let speed = vel.norm();
        if speed < l.v_min && speed > 0.0 {
            g[1] -= vel / (speed * l.v_min);
        }
        if speed > l.v_max {
            g[1] += vel / (speed * l.v_max);
        }
        let a = acc.norm();
        if a > l.a_max {
            g[2] += acc / (a * l.a_max);
        }
        let j = jerk.norm();
        if j > l.j_max {
            g[3] += jerk / (j * l.j_max);
        }
        if self.attitude.tilt_sine_squared(*acc) > self.tilt_sine2_limit {
            g[2] += self.attitude.tilt_gradient(*acc) / l.tilt_max;
        }
        g
    }

    /// The evaluation of everything added (a plan with nothing is accepted at zero cost).
    pub fn finish(self) -> Evaluation {
        let limits_margin = if self.min_speed2.is_finite() {
            self.limits_terms()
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
        box_distance_squared(o.center, (lo, hi))
            < (o.radius + clearance + CLEARANCE_HORIZON_M).powi(2)
    }));
}

/// Bounds on one knot span of a plan in real time, from the Bézier control points of its curve
/// and of its velocity, acceleration and jerk, whose convex hulls hold them on the whole span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpanBounds {
    /// The box of the curve's Bézier points.
    pub lo: Point,
    pub hi: Point,
    /// A lower bound on the speed: the smallest projection of the velocity's Bézier points on
    /// their mean direction (0 when that proves nothing).
    pub min_speed: f64,
    /// Upper bounds on ‖v‖², ‖a‖², ‖j‖² (the largest over each hull's points) and on the
    /// squared sine of the tilt ([`PlanarAttitude::tilt_sine_squared_bound`]).
    pub max_speed2: f64,
    pub max_acc2: f64,
    pub max_jerk2: f64,
    pub max_tilt_sine2: f64,
}

impl SpanBounds {
    fn new(curve: &SpanCurve, duration: f64, attitude: &PlanarAttitude) -> Self {
        let p = curve.degree();
        let mut points = curve.bezier();
        let (lo, hi) = bounding_box(&points[..=p]);
        // The derivative of a degree-n Bézier curve on [start, end] has the points
        // n (bₖ₊₁ − bₖ)/(end − start); divided by the duration for real time.
        let step = 1.0 / ((curve.end - curve.start) * duration);
        let differentiate = |n: usize, points: &mut [Point; MAX_DEGREE + 1]| {
            for k in 0..n {
                points[k] = (points[k + 1] - points[k]) * (n as f64 * step);
            }
        };
        let largest =
            |points: &[Point]| points.iter().map(|b| b.norm_squared()).fold(0.0, f64::max);
        let mut bounds = Self {
            lo,
            hi,
            min_speed: 0.0,
            max_speed2: 0.0,
            max_acc2: 0.0,
            max_jerk2: 0.0,
            max_tilt_sine2: 0.0,
        };
        if p < 1 {
            return bounds;
        }
        differentiate(p, &mut points);
        let velocity = &points[..p];
        bounds.max_speed2 = largest(velocity);
        let mean = velocity.iter().sum::<Point>();
        if mean.norm() > 0.0 {
            let direction = mean.normalize();
            let slowest = velocity
                .iter()
                .map(|b| b.dot(&direction))
                .fold(f64::INFINITY, f64::min);
            bounds.min_speed = slowest.max(0.0);
        }
        if p < 2 {
            return bounds;
        }
        differentiate(p - 1, &mut points);
        bounds.max_acc2 = largest(&points[..p - 1]);
        bounds.max_tilt_sine2 = attitude.tilt_sine_squared_bound(&points[..p - 1]);
        if p < 3 {
            return bounds;
        }
        differentiate(p - 2, &mut points);
        bounds.max_jerk2 = largest(&points[..p - 2]);
        bounds
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::{BSpline, Trajectory};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Every sample of every span lies within the span's bounds: position in the box, speed
    /// between the bounds, ‖a‖², ‖j‖² and the tilt's sin² below theirs.
    #[test]
    fn span_bounds_hold_everywhere_on_the_span() {
        let mut rng = StdRng::seed_from_u64(5);
        for _ in 0..50 {
            let degree = rng.random_range(3..=7);
            let count = rng.random_range(degree + 1..degree + 12);
            // A wiggly path forward, so that the speed bound has something to prove.
            let points: Vec<Point> = (0..count)
                .map(|i| {
                    Point::new(
                        i as f64 + rng.random_range(-0.3..0.3),
                        rng.random_range(-1.0..1.0),
                    )
                })
                .collect();
            let Ok(spline) = BSpline::clamped_uniform(degree, points) else {
                continue;
            };
            let duration = rng.random_range(0.5..5.0);
            let plan = Trajectory::new(spline, duration).unwrap();
            let attitude = PlanarAttitude::new(rng.random_range(-3.0..3.0));
            for (k, a, b) in plan.spline.spans() {
                let curve = plan.spline.span_curve(k).unwrap();
                let bounds = SpanBounds::new(&curve, duration, &attitude);
                for s in 0..=100 {
                    let u = a + (b - a) * s as f64 / 100.0;
                    // The span's own polynomial: at u = b the spline itself already follows the
                    // next span (whose jerk may jump there, for degree 3).
                    let [pos, du, ddu, dddu] = curve.derivatives(u);
                    let (vel, acc, jerk) = (
                        du / duration,
                        ddu / duration.powi(2),
                        dddu / duration.powi(3),
                    );
                    let slack = |x: f64| 1e-9 * (1.0 + x.abs());
                    for c in 0..2 {
                        assert!(pos[c] >= bounds.lo[c] - slack(pos[c]));
                        assert!(pos[c] <= bounds.hi[c] + slack(pos[c]));
                    }
                    let speed = vel.norm();
                    assert!(
                        speed >= bounds.min_speed - slack(speed),
                        "{speed} < {}",
                        bounds.min_speed
                    );
                    assert!(vel.norm_squared() <= bounds.max_speed2 + slack(bounds.max_speed2));
                    assert!(acc.norm_squared() <= bounds.max_acc2 + slack(bounds.max_acc2));
                    assert!(jerk.norm_squared() <= bounds.max_jerk2 + slack(bounds.max_jerk2));
                    let tilt = attitude.tilt_sine_squared(acc);
                    assert!(tilt <= bounds.max_tilt_sine2 + slack(tilt));
                }
            }
        }
    }
}
