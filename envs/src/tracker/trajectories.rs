//! Random feasible trajectories for the tracker (thesis §4.3): degree-5 B-splines (4.7)–(4.12) in
//! the square [0, 3.5]² at a fixed altitude, time-scaled so the Crazyflie can fly them.
//!
//! **Limits (4.13)–(4.17).** In forward flight at full thrust T_max the horizontal force left
//! after carrying the weight is √(1 − (mg/T_max)²) T_max, and drag takes ½ρC_D A_eff v² of it, so
//! the acceleration the vehicle can reach at speed v is (4.15)
//! a_max(v) = √(1 − (mg/T_max)²) T_max/m − (ρ/2m) C_D A_eff v² = c₁ − c₂ v²,
//! which vanishes at v_forward,max = √(c₁/c₂) (4.17). Both are enforced with ‖a‖ and ‖v‖ the
//! norms of the horizontal acceleration and velocity (conservative: the vector condition
//! ‖m a + drag‖ ≤ horizontal thrust follows by the triangle inequality).
//!
//! **Time scaling.** On u = t/T the curve's velocity is p′(u)/T and its acceleration p″(u)/T², so
//! ‖a‖ ≤ f·a_max(‖v‖) for a fraction f ∈ (0, 1] of the limit is ‖p″‖/f + c₂‖p′‖² ≤ c₁T²: the
//! shortest feasible duration is T = √(max_u (‖p″‖/f + c₂‖p′‖²) / c₁), and it implies
//! ‖v‖ < v_forward,max. The maximum is taken over a dense grid (every knot and 4096 uniform
//! samples) and T is lengthened by 0.1 % so the limit holds between samples too (the proptest
//! checks it at random times).
//!
//! **Tilt cap (the `default` preset, docs/tracker.md "Presets").** The commands are bounded at
//! ±`bound` (30°), so the vehicle can produce at most g·tan(bound) of horizontal acceleration
//! (thrust tilted by `bound` carrying the weight), of which drag takes c₂v² (drag(v)/m with the
//! same c₂ as (4.15)). With [`TrajectoryConfig::tilt_limit`] = Some(bound) the reference obeys
//! ‖a‖ ≤ f · min(a_max(v), g·tan(bound) − c₂v²) = f · (min(c₁, g·tan(bound)) − c₂v²): the same time
//! scaling with c₁ replaced by min(c₁, g·tan(bound)) ([`FlightEnvelope::with_tilt_limit`]). With
//! Table 4.1's numbers c₁ ≈ 7.1 m/s² and g·tan 30° ≈ 5.66 m/s², so the cap binds; the tilt the
//! reference needs, atan(‖a + c₂‖v‖v‖/g), then never exceeds `bound`. `None` (the `thesis`
//! preset) leaves the envelope exactly as (4.15) gives it.
//!
//! **Shape.** `random_points` control points uniform in the square (the thesis is silent on the
//! count); the first and last are repeated twice more, so the trajectory starts and ends at rest
//! (zero velocity and acceleration): the vehicle starts hovering at its first point.

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::dynamics::VehicleParams;
use crate::bspline::{BSpline, Point, SplineError, Trajectory};
use crate::flatness::GRAVITY;

/// Uniform samples of u used to find the binding constraint.
const SAMPLES: usize = 4096;
/// Relative lengthening of the duration that covers the gaps between samples.
const DURATION_MARGIN: f64 = 1.001;
/// No trajectory is shorter than this (a degenerate spline would otherwise get T = 0).
pub const MIN_DURATION: f64 = 0.5;

/// The drag-limited flight envelope (4.15)–(4.17).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightEnvelope {
    /// c₁ = √(1 − (mg/T_max)²) T_max/m, m/s².
    pub c1: f64,
    /// c₂ = ρ C_D A_eff / 2m, 1/m.
    pub c2: f64,
    /// T_max/m − g, the climb acceleration at rest (4.14), m/s².
    pub climb_c1: f64,
}

impl FlightEnvelope {
    /// The envelope of `params` (Table 4.1's numbers for the Crazyflie).
    pub fn of(params: &VehicleParams) -> Self {
        let ratio = params.mass * GRAVITY / params.max_thrust;
        Self {
            c1: (1.0 - ratio * ratio).max(0.0).sqrt() * params.max_thrust / params.mass,
            c2: params.drag_constant() / params.mass,
            climb_c1: params.max_thrust / params.mass - GRAVITY,
        }
    }

    /// a_max(v) of (4.15), m/s² (negative above v_forward,max).
    pub fn max_acceleration(&self, speed: f64) -> f64 {
        self.c1 - self.c2 * speed * speed
    }

    /// v_forward,max of (4.17), m/s.
    pub fn max_forward_speed(&self) -> f64 {
        (self.c1 / self.c2).sqrt()
    }

    /// The envelope with c₁ replaced by min(c₁, g·tan(`tilt`)) (module docs, "Tilt cap"): the
    /// horizontal acceleration a tilt of at most `tilt` can give against drag. `None` returns
    /// the envelope unchanged.
    pub fn with_tilt_limit(&self, tilt: Option<f64>) -> Self {
        match tilt {
            Some(tilt) => Self {
                c1: self.c1.min(GRAVITY * tilt.tan()),
                ..*self
            },
            None => *self,
        }
    }

    /// v_climb,max of (4.16), m/s. With Table 4.1's numbers this is 4.19 m/s; the thesis's
    /// printed 2.96 m/s is what (4.16) gives with the drag term doubled (ρ C_D A_eff v²/m, no ½),
    /// while its 7.36 m/s for (4.17) uses the ½. The tracker flies at constant altitude, so only
    /// (4.17) matters; we keep the ½ in both.
    pub fn max_climb_rate(&self) -> f64 {
        (self.climb_c1.max(0.0) / self.c2).sqrt()
    }
}

/// How random trajectories are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryConfig {
    /// Spline degree (5 in the thesis, §4.3.1).
    pub degree: usize,
    /// Random control points (before the end points are repeated).
    pub random_points: usize,
    /// The square [area_min, area_max]² the control points are drawn in, m.
    pub area_min: f64,
    pub area_max: f64,
    /// Fixed flight altitude, m.
    pub altitude: f64,
    /// Fraction f ∈ (0, 1] of a_max(v) the trajectory may use.
    pub limit_fraction: f64,
    /// The tilt cap of the module docs, rad: the reference's acceleration also stays within
    /// f · (g·tan(tilt) − c₂v²). `None` (the thesis) applies no cap.
    #[serde(default)]
    pub tilt_limit: Option<f64>,
}

impl TrajectoryConfig {
    /// §4.3: degree 5, [0, 3.5]², 1 m, up to the full limit; 8 random control points.
    pub fn thesis() -> Self {
        Self {
            degree: 5,
            random_points: 8,
            area_min: 0.0,
            area_max: 3.5,
            altitude: 1.0,
            limit_fraction: 1.0,
            tilt_limit: None,
        }
    }
}

/// A reference sample: position, velocity and acceleration in the world frame (z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// A trajectory at a fixed altitude.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerTrajectory {
    pub path: Trajectory,
    /// Altitude, m.
    pub altitude: f64,
}

impl TrackerTrajectory {
    /// `plan` moved by `offset` (its control points shifted, its knots and duration kept) at
    /// `altitude`: a plan of one frame as the reference of a vehicle flying in another.
    pub fn shifted(plan: &Trajectory, offset: Point, altitude: f64) -> Result<Self, SplineError> {
        let s = &plan.spline;
        let points = s.control_points().iter().map(|p| p + offset).collect();
        let spline = BSpline::new(s.degree(), s.knots().to_vec(), points)?;
        Ok(Self {
            path: Trajectory::new(spline, plan.duration())?,
            altitude,
        })
    }

    /// Duration T, s.
    pub fn duration(&self) -> f64 {
        self.path.duration()
    }

    /// The reference at time `t` seconds, clamped to [0, T] (P(t), Ṗ(t), P̈(t) of (4.12)).
    pub fn reference(&self, t: f64) -> Result<Reference, SplineError> {
        let u = (t / self.duration()).clamp(0.0, 1.0);
        let mut d = [Point::zeros(); 3];
        self.path.state_at(u, &mut d)?;
        Ok(Reference {
            position: Vector3::new(d[0].x, d[0].y, self.altitude),
            velocity: Vector3::new(d[1].x, d[1].y, 0.0),
            acceleration: Vector3::new(d[2].x, d[2].y, 0.0),
        })
    }
}

/// The shortest duration T for which `spline` stays within `fraction` of the envelope (module
/// docs), at least [`MIN_DURATION`].
pub fn feasible_duration(
    spline: &BSpline,
    envelope: &FlightEnvelope,
    fraction: f64,
) -> Result<f64, SplineError> {
    let mut worst: f64 = 0.0;
    let mut d = [Point::zeros(); 3];
    let grid = (0..=SAMPLES).map(|k| k as f64 / SAMPLES as f64);
    for u in grid.chain(spline.knots().iter().copied()) {
        spline.derivatives(u, &mut d)?;
        worst = worst.max(d[2].norm() / fraction + envelope.c2 * d[1].norm_squared());
    }
    let t = (worst / envelope.c1).sqrt() * DURATION_MARGIN;
    if !t.is_finite() {
        return Err(SplineError::InvalidDuration { duration: t });
    }
    Ok(t.max(MIN_DURATION))
}

/// Draws one random trajectory (module docs), within `cfg`'s tilt cap when it has one.
pub fn random_trajectory(
    cfg: &TrajectoryConfig,
    envelope: &FlightEnvelope,
    rng: &mut impl Rng,
) -> Result<TrackerTrajectory, SplineError> {
    let mut points: Vec<Point> = (0..cfg.random_points)
        .map(|_| {
            Point::new(
                rng.random_range(cfg.area_min..=cfg.area_max),
                rng.random_range(cfg.area_min..=cfg.area_max),
            )
        })
        .collect();
    if let (Some(&first), Some(&last)) = (points.first(), points.last()) {
        points.splice(0..0, [first, first]);
        points.extend([last, last]);
    }
    let spline = BSpline::clamped_uniform(cfg.degree, points)?;
    let envelope = envelope.with_tilt_limit(cfg.tilt_limit);
    let duration = feasible_duration(&spline, &envelope, cfg.limit_fraction)?;
    Ok(TrackerTrajectory {
        path: Trajectory::new(spline, duration)?,
        altitude: cfg.altitude,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_matches_the_thesis() {
        let e = FlightEnvelope::of(&VehicleParams::crazyflie());
        // §4.3.2: v_forward,max = 7.36 m/s; Fig. 4.3 / §4.5.3: ≈ 7 m/s² at 0.7 m/s.
        assert!((e.max_forward_speed() - 7.36).abs() < 0.005, "{e:?}");
        // (4.16) with the ½ of (4.14): 4.19 m/s (the thesis prints 2.96, see max_climb_rate).
        assert!((e.max_climb_rate() - 4.19).abs() < 0.005, "{e:?}");
        let a = e.max_acceleration(0.7);
        assert!((a - 7.0).abs() < 0.1, "{a}");
        assert!(e.max_acceleration(e.max_forward_speed()).abs() < 1e-12);
    }
}
