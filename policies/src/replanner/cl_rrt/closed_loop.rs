//! The closed-loop prediction CL-RRT* grows its tree with (Kuwata et al., 2009, for the RRT* of
//! Karaman and Frazzoli, 2011, the thesis's [58]): the vehicle's flat-output model, a triple
//! integrator in the plane driven by jerk, under a tracking law toward a reference, integrated
//! exactly at [`STEP_S`] with the jerk held over each step.
//!
//! **The law** ([`TrackingLaw`], a saturated cascade with a speed-band guard): with e = r − p,
//!
//! * a_cmd = a_r + k_v (v_r − v) + k_p e, its component along the velocity clipped so that the
//!   speed, extrapolated [`SPEED_LOOKAHEAD_S`] ahead, stays inside the speed band, and its norm
//!   clipped to ā = min(a_max, g tan tilt_max) (the tilt holds through the acceleration, as the
//!   roll and the pitch are each at most atan(‖a‖/g));
//! * j = k_a (a_cmd − a), its norm clipped to j_max.
//!
//! Unsaturated, the error obeys e''' + k_a e'' + k_a k_v e' + k_a k_p e = j_r, and the gains
//! put its three poles at −ω (k_a = 3ω, k_v = ω, k_p = ω²/3). The law uses the limits tightened
//! by a margin, so that a spline fitted to the path has room to stay inside the real ones. Since
//! ‖a_cmd‖ ≤ ā and each step moves a toward a_cmd by at most the whole way (k_a · step ≤ 1), the
//! acceleration never leaves the ā ball.
//!
//! **The check** ([`EdgeCheck`]): every state of a propagated path, at every step, is tested
//! against the real limits with what the step may hide added: between two states the speed
//! moves by at most ā · step / 2 from the nearer one and the position by v_max · step / 2, the
//! acceleration is linear (its norm is largest at an end) and the jerk constant. A path the check
//! passes therefore meets the limits everywhere between its states, not only at them.

use knotfly_envs::bspline::{Point, SplineError, SplineEvaluator, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::Limits;

/// The integration step, seconds: the plan-level check's sample interval.
pub const STEP_S: f64 = 0.005;
/// How far ahead the speed-band guard extrapolates the speed, seconds.
pub const SPEED_LOOKAHEAD_S: f64 = 0.1;
/// The fraction of the speed band's half-width the law keeps off each end: a turning vehicle's
/// lagging acceleration has a component along the velocity that the guard only corrects with
/// that much error.
pub const SPEED_BAND_MARGIN: f64 = 0.3;

/// The vehicle's state at time `t` (seconds of the plan), and the jerk it holds over the next
/// step: the path from here is p + vτ + aτ²/2 + jτ³/6 for τ in [0, [`STEP_S`]].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub t: f64,
    pub p: Point,
    pub v: Point,
    pub a: Point,
    pub j: Point,
}

impl State {
    /// The state `tau` seconds on under its held jerk.
    pub fn advanced(&self, tau: f64) -> State {
        let (p, v, a, j) = (self.p, self.v, self.a, self.j);
        State {
            t: self.t + tau,
            p: p + v * tau + a * (tau * tau / 2.0) + j * (tau * tau * tau / 6.0),
            v: v + a * tau + j * (tau * tau / 2.0),
            a: a + j * tau,
            j,
        }
    }
}

/// What the law tracks: a reference point moving at constant velocity along a segment, or the
/// current plan itself (position, velocity and acceleration at the same time).
#[derive(Debug, Clone)]
pub enum Reference<'a> {
    Segment {
        from: Point,
        /// The reference's velocity.
        velocity: Point,
        /// When the reference is at `from`, seconds.
        start_s: f64,
    },
    Plan(SplineEvaluator<'a>, &'a Trajectory),
}

impl Reference<'_> {
    /// (r, v_r, a_r) at time `t`.
    pub fn at(&mut self, t: f64) -> Result<[Point; 3], SplineError> {
        match self {
            Reference::Segment {
                from,
                velocity,
                start_s,
            } => Ok([
                *from + *velocity * (t - *start_s),
                *velocity,
                Point::zeros(),
            ]),
            Reference::Plan(curve, plan) => {
                let duration = plan.duration();
                let u = (t / duration).clamp(0.0, 1.0);
                let d = curve.derivatives(u)?;
                Ok([d[0], d[1] / duration, d[2] / (duration * duration)])
            }
        }
    }
}

/// The tracking law of the module's doc, its limits tightened by a margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLaw {
    k_p: f64,
    k_v: f64,
    k_a: f64,
    v_low: f64,
    v_high: f64,
    a_bar: f64,
    j_bar: f64,
}

impl TrackingLaw {
    /// The law with its three poles at −`bandwidth` (rad/s), the acceleration and jerk bounds
    /// tightened by the fraction `margin`, the speed band by [`SPEED_BAND_MARGIN`].
    pub fn new(limits: &Limits, bandwidth: f64, margin: f64) -> Self {
        let half_band = 0.5 * (limits.v_max - limits.v_min);
        let keep = 1.0 - margin;
        Self {
            k_p: bandwidth * bandwidth / 3.0,
            k_v: bandwidth,
            k_a: (3.0 * bandwidth).min(1.0 / STEP_S),
            v_low: limits.v_min + SPEED_BAND_MARGIN * half_band,
            v_high: limits.v_max - SPEED_BAND_MARGIN * half_band,
            a_bar: limits.acceleration_bound() * keep,
            j_bar: limits.j_max * keep,
        }
    }

    /// The slowest and fastest speeds the law keeps to (the speed band tightened).
    pub fn speeds(&self) -> (f64, f64) {
        (self.v_low, self.v_high)
    }

    /// The jerk the law commands at `state` for the reference (r, v_r, a_r).
    pub fn jerk(&self, state: &State, [r, v_r, a_r]: [Point; 3]) -> Point {
        let mut a_cmd = a_r + (v_r - state.v) * self.k_v + (r - state.p) * self.k_p;
        let speed = state.v.norm();
        if speed > 1e-9 {
            let along = state.v / speed;
            let tangential = a_cmd.dot(&along);
            let low = (self.v_low - speed) / SPEED_LOOKAHEAD_S;
            let high = (self.v_high - speed) / SPEED_LOOKAHEAD_S;
            let guarded = tangential.min(high).max(low);
            a_cmd += along * (guarded - tangential);
        }
        clip(&mut a_cmd, self.a_bar);
        let mut jerk = (a_cmd - state.a) * self.k_a;
        clip(&mut jerk, self.j_bar);
        jerk
    }
}

fn clip(x: &mut Point, bound: f64) {
    let norm = x.norm();
    if norm > bound {
        *x *= bound / norm;
    }
}

/// Why a propagated path was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Breach {
    Collision,
    Speed,
    Acceleration,
    Jerk,
    /// It did not reach its end (or converge) before the deadline.
    Deadline,
}

/// The limits and obstacles a propagated path must keep (module doc, "The check").
#[derive(Debug, Clone)]
pub struct EdgeCheck {
    v_low: f64,
    v_high: f64,
    a_max2: f64,
    j_max2: f64,
    /// The obstacles near the search region, each with its reach: radius + clearance + the
    /// planner's inflation + what a step may hide, squared.
    obstacles: Vec<(Point, f64)>,
}

impl EdgeCheck {
    /// The check of `limits` against `obstacles`, each grown by the clearance and `inflation_m`.
    pub fn new(limits: &Limits, obstacles: &[Obstacle], inflation_m: f64) -> Self {
        let a_bar = limits.acceleration_bound();
        let hidden_speed = a_bar * STEP_S / 2.0;
        let hidden_distance = limits.v_max * STEP_S / 2.0;
        Self {
            v_low: limits.v_min + hidden_speed,
            v_high: limits.v_max - hidden_speed,
            a_max2: a_bar * a_bar,
            j_max2: limits.j_max * limits.j_max,
            obstacles: obstacles
                .iter()
                .map(|o| {
                    let reach = o.radius + limits.clearance + inflation_m + hidden_distance;
                    (o.center, reach * reach)
                })
                .collect(),
        }
    }

    /// The first limit `state` breaks (its jerk included), if any.
    pub fn breach(&self, state: &State) -> Option<Breach> {
        let speed2 = state.v.norm_squared();
        if speed2 < self.v_low * self.v_low || speed2 > self.v_high * self.v_high {
            return Some(Breach::Speed);
        }
        if state.a.norm_squared() > self.a_max2 {
            return Some(Breach::Acceleration);
        }
        if state.j.norm_squared() > self.j_max2 {
            return Some(Breach::Jerk);
        }
        let inside = self
            .obstacles
            .iter()
            .any(|(c, reach2)| (state.p - c).norm_squared() < *reach2);
        inside.then_some(Breach::Collision)
    }
}

/// When a propagation ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Until {
    /// At this time (a segment's end), which must come before the deadline.
    Time(f64),
    /// When the vehicle is within these tolerances of the reference (position m, velocity m/s,
    /// acceleration m/s²).
    Converged([f64; 3]),
}

/// A propagated path: its states, one per step (the first the start, the last the end, whose
/// jerk is the one the law commands there), and its length.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pub states: Vec<State>,
    pub length_m: f64,
}

impl Path {
    pub fn end(&self) -> &State {
        &self.states[self.states.len() - 1]
    }
}

/// Propagates the law from `start` toward `reference` until `until`, checking every state; a
/// path that does not end by `deadline_s` is refused.
pub fn propagate(
    law: &TrackingLaw,
    check: &EdgeCheck,
    start: &State,
    reference: &mut Reference<'_>,
    until: Until,
    deadline_s: f64,
) -> Result<Result<Path, Breach>, SplineError> {
    let mut state = *start;
    let mut states = Vec::new();
    let mut length_m = 0.0;
    loop {
        let r = reference.at(state.t)?;
        state.j = law.jerk(&state, r);
        if let Some(breach) = check.breach(&state) {
            return Ok(Err(breach));
        }
        let done = match until {
            Until::Time(end) => state.t >= end - 1e-9,
            Until::Converged([dp, dv, da]) => {
                (r[0] - state.p).norm() <= dp
                    && (r[1] - state.v).norm() <= dv
                    && (r[2] - state.a).norm() <= da
            }
        };
        states.push(state);
        if done && states.len() > 1 {
            return Ok(Ok(Path { states, length_m }));
        }
        if state.t > deadline_s {
            return Ok(Err(Breach::Deadline));
        }
        let next = state.advanced(STEP_S);
        length_m += (next.p - state.p).norm();
        state = next;
    }
}

#[cfg(test)]
mod tests {
    use super::super::tree::{Growth, Tree};
    use super::*;
    use knotfly_envs::replanner::ReplannerPreset;

    /// Positions of a path between its states, written out here from the held jerk (not with
    /// [`State::advanced`]), every `dt`.
    fn resampled(states: &[State], dt: f64) -> Vec<(f64, Point)> {
        let mut out = Vec::new();
        for w in states.windows(2) {
            let s = &w[0];
            let mut tau = 0.0;
            while tau < w[1].t - s.t - 1e-12 {
                let p = s.p + s.v * tau + s.a * (0.5 * tau * tau) + s.j * (tau.powi(3) / 6.0);
                out.push((s.t + tau, p));
                tau += dt;
            }
        }
        out
    }

    #[test]
    fn every_edge_meets_the_limits_between_its_states_as_an_independent_sampling_finds() {
        let cfg = ReplannerPreset::Default.config();
        let limits = cfg.limits();
        let obstacles = [Obstacle::new(6.0, 0.3, 0.3), Obstacle::new(9.0, -2.0, 0.4)];
        let law = TrackingLaw::new(&limits, 5.0, 0.1);
        let check = EdgeCheck::new(&limits, &obstacles, 0.0);
        let growth = Growth {
            law: &law,
            check: &check,
            pace: (Point::zeros(), Point::new(cfg.v_cruise, 0.0), 0.0),
            speeds: law.speeds(),
            deadline_s: 10.0,
        };
        let root = State {
            t: 0.0,
            p: Point::zeros(),
            v: Point::new(cfg.v_cruise, 0.0),
            a: Point::zeros(),
            j: Point::zeros(),
        };
        let mut tree = Tree::new(root);
        // Sharp turns as well as gentle ones: some edges are refused, the rest must hold.
        let mut refused = 0;
        for k in 0..60 {
            let point = Point::new(1.5 + 0.4 * k as f64, 3.0 * (0.7 * k as f64).sin());
            let Some(nearest) = tree.nearest(point) else {
                continue;
            };
            if tree.add_best(&growth, point, &[nearest]).unwrap().is_none() {
                refused += 1;
            }
        }
        assert!(refused > 0 && tree.nodes.len() > 10, "{refused} refused");
        let dt = 1e-4;
        for node in &tree.nodes[1..] {
            let path = resampled(&node.edge.states, dt);
            for w in path.windows(4) {
                let [(_, p0), (_, p1), (_, p2), (_, p3)] = [w[0], w[1], w[2], w[3]];
                let v = (p2 - p0) / (2.0 * dt);
                let a = (p2 - p1 * 2.0 + p0) / (dt * dt);
                let speed = v.norm();
                assert!(speed >= limits.v_min - 1e-3 && speed <= limits.v_max + 1e-3);
                assert!(a.norm() <= limits.acceleration_bound() * 1.001 + 1e-2);
                // Within one step the jerk is constant: the third difference is it.
                let j = (p3 - p2 * 3.0 + p1 * 3.0 - p0) / dt.powi(3);
                let same_step = ((w[0].0 / STEP_S).floor() - (w[3].0 / STEP_S).floor()).abs() < 0.5;
                if same_step {
                    assert!(j.norm() <= limits.j_max * 1.001 + 1.0, "‖j‖ = {}", j.norm());
                }
                for o in &obstacles {
                    assert!((p1 - o.center).norm() >= o.radius + limits.clearance);
                }
            }
        }
    }

    #[test]
    fn the_law_converges_onto_a_reference_and_holds_the_speed_band() {
        let cfg = ReplannerPreset::Default.config();
        let limits = cfg.limits();
        let law = TrackingLaw::new(&limits, 5.0, 0.1);
        let check = EdgeCheck::new(&limits, &[], 0.0);
        // 1 m to the side of a reference flying straight at cruise.
        let start = State {
            t: 0.0,
            p: Point::new(0.0, 1.0),
            v: Point::new(cfg.v_cruise, 0.0),
            a: Point::zeros(),
            j: Point::zeros(),
        };
        let mut reference = Reference::Segment {
            from: Point::zeros(),
            velocity: Point::new(cfg.v_cruise, 0.0),
            start_s: 0.0,
        };
        let path = propagate(
            &law,
            &check,
            &start,
            &mut reference,
            Until::Converged([0.01, 0.05, 0.2]),
            4.0,
        )
        .unwrap()
        .unwrap();
        let end = path.end();
        assert!(end.t > 0.3 && end.t < 3.0, "converged at {} s", end.t);
        assert!((end.p.y).abs() <= 0.01);
    }
}
