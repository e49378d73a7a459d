//! The tracker's classical baselines: the flatness-based LQR and LQI of thesis §4.5.1–4.5.2.
//!
//! **Model (4.25)–(4.27), (4.29)–(4.30).** For constant yaw the translational dynamics seen
//! through the inverse map are three decoupled double integrators: X = (x, y, z, ẋ, ẏ, ż) with
//! input u = (uₓ, u_y, u_z) the commanded acceleration (gravity removed). The thesis's 7th state ψ
//! and its input ψ̇ are dropped: the tracker's action has no yaw channel (yaw-rate command 0). LQI
//! appends ∫(x − xʳ), ∫(y − yʳ), ∫(z − zʳ) (4.29). The design model is discretised by zero-order
//! hold at the agent's 100 Hz and K comes from the DARE ([`crate::riccati::dlqr`]), because the
//! controller runs at 100 Hz with the command held (the thesis used Matlab's continuous `lqr`).
//!
//! **Control law.** With X̃ = X − Xʳ (and ξ the integral of the position error, LQI)
//! u = P̈ʳ(t + τ) + (0, 0, g) + d(Ṗʳ(t + τ)) − K X̃ [− K_I ξ]: the acceleration feed-forward of
//! (4.26)/(3.49) (the thesis's "acceleration values are feed forwarded"), optionally
//!
//! * previewed by τ = `lead` seconds (the legacy attitude loop lags its command by ≈ 1/K_P ≈ 0.3 s,
//!   see `knotfly_envs::tracker::firmware`), and
//! * with the drag the vehicle will meet, d(v) = (ρ C_D A_eff / 2m) ‖v‖ v (the drag model of
//!   `knotfly_envs::tracker::dynamics`, which the feasibility limits (4.15) also assume).
//!
//! Both are off in the Bryson's-rule configurations ([`FlatnessConfig::lqr_bryson`],
//! [`FlatnessConfig::lqi_bryson`]) — the thesis's controllers — and tuned in the shipped ones
//! ([`FlatnessConfig::lqr_tuned`], [`FlatnessConfig::lqi_tuned`]; docs/tracker.md, "Classical controllers", says how).
//!
//! **Inverse map (3.49)–(3.53).** T_d = m‖u‖ (3.50); z = R(ψ) u m/T_d (3.51) with R(ψ) the yaw
//! rotation; φ_d = asin(−z₂) (3.52), θ_d = atan(z₁/z₃) (3.53). Only φ_d, θ_d are commanded (the
//! firmware's altitude PID sets the thrust, §4.1), clipped to the action bounds.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use super::{ControllerError, ControllerInput, TrackerController};
use crate::riccati::{dlqr, zoh};
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::tracker::TrackerConfig;

/// Weights and options of the flatness-based LQR/LQI (module docs). Q and R are diagonal, the
/// same for the three axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlatnessConfig {
    /// Q weight of each position error, 1/m².
    pub q_position: f64,
    /// Q weight of each velocity error, 1/(m/s)².
    pub q_velocity: f64,
    /// Q weight of each position-error integral, 1/(m·s)²; `None` is the LQR, `Some` the LQI.
    pub q_integral: Option<f64>,
    /// R weight of each acceleration input, 1/(m/s²)².
    pub r_acceleration: f64,
    /// Feed-forward preview τ, s.
    pub lead: f64,
    /// Add the drag of the reference velocity to the feed-forward.
    pub drag_feedforward: bool,
    /// Bound on each integrator state, m·s (anti-windup).
    pub integral_limit: f64,
}

/// Bryson's rule weights: 1/(acceptable value)² with the acceptable values 4 cm and 0.5 m/s
/// (Table 4.2's thresholds), 4 cm·s for the integral, and 7 m/s² (a_max near hover, (4.15)).
const BRYSON_POSITION: f64 = 0.04;
const BRYSON_VELOCITY: f64 = 0.5;
const BRYSON_INTEGRAL: f64 = 0.04;
const BRYSON_ACCELERATION: f64 = 7.0;

/// The acceptable errors behind [`FlatnessConfig::lqr_thesis`] and [`FlatnessConfig::lqi_thesis`]
/// (m, m/s, m·s; R stays Bryson's 1/7²), from the search of docs/recorded/tracker-thesis-controllers-search.md.
/// The search's best, rounded: no weighting keeps every flight in the box (6 of the 100
/// validation flights are lost at best), and the LQI's best drifts towards no weight on position
/// and velocity at all, its integral alone doing the work.
const THESIS_LQR_POSITION: f64 = 8.16;
const THESIS_LQR_VELOCITY: f64 = 7.5294;
const THESIS_LQI_POSITION: f64 = 331.17;
const THESIS_LQI_VELOCITY: f64 = 73.351;
const THESIS_LQI_INTEGRAL: f64 = 32.363;

impl FlatnessConfig {
    /// The thesis's LQR: Bryson's rule, acceleration feed-forward only.
    pub fn lqr_bryson() -> Self {
        Self {
            q_position: BRYSON_POSITION.powi(-2),
            q_velocity: BRYSON_VELOCITY.powi(-2),
            q_integral: None,
            r_acceleration: BRYSON_ACCELERATION.powi(-2),
            lead: 0.0,
            drag_feedforward: false,
            integral_limit: 0.5,
        }
    }

    /// The thesis's LQI: [`Self::lqr_bryson`] plus Bryson's weight on the integral.
    pub fn lqi_bryson() -> Self {
        Self {
            q_integral: Some(BRYSON_INTEGRAL.powi(-2)),
            ..Self::lqr_bryson()
        }
    }

    /// The thesis's LQR as the thesis built it — acceleration feed-forward only, no preview, no
    /// drag — with Bryson's acceptable errors chosen for the lowest RMS position error without
    /// terminations on validation trajectories disjoint from the evaluation's (docs/tracker.md,
    /// `tune_tracker -- 100 1000003 thesis`).
    pub fn lqr_thesis() -> Self {
        Self {
            q_position: THESIS_LQR_POSITION.powi(-2),
            q_velocity: THESIS_LQR_VELOCITY.powi(-2),
            ..Self::lqr_bryson()
        }
    }

    /// The thesis's LQI (4.28)–(4.30) as the thesis built it, its weights found as for
    /// [`Self::lqr_thesis`].
    pub fn lqi_thesis() -> Self {
        Self {
            q_position: THESIS_LQI_POSITION.powi(-2),
            q_velocity: THESIS_LQI_VELOCITY.powi(-2),
            q_integral: Some(THESIS_LQI_INTEGRAL.powi(-2)),
            ..Self::lqr_bryson()
        }
    }

    /// The shipped LQR: weights and feed-forward tuned on seeds disjoint from the evaluation's
    /// (docs/tracker.md).
    pub fn lqr_tuned() -> Self {
        Self {
            q_position: 3.2f64.powi(-2),
            q_velocity: 2.0f64.powi(-2),
            lead: 0.3,
            drag_feedforward: false,
            ..Self::lqr_bryson()
        }
    }

    /// The shipped LQI (docs/tracker.md).
    pub fn lqi_tuned() -> Self {
        Self {
            q_position: 3.0118f64.powi(-2),
            q_velocity: 3.0f64.powi(-2),
            q_integral: Some(6.4f64.powi(-2)),
            lead: 0.3,
            drag_feedforward: false,
            ..Self::lqi_bryson()
        }
    }

    fn validate(&self) -> Result<(), ControllerError> {
        let fields = [
            ("q_position", self.q_position, self.q_position >= 0.0),
            ("q_velocity", self.q_velocity, self.q_velocity >= 0.0),
            (
                "q_integral",
                self.q_integral.unwrap_or(1.0),
                self.q_integral.unwrap_or(1.0) >= 0.0,
            ),
            (
                "r_acceleration",
                self.r_acceleration,
                self.r_acceleration > 0.0,
            ),
            ("lead", self.lead, self.lead >= 0.0),
            (
                "integral_limit",
                self.integral_limit,
                self.integral_limit >= 0.0,
            ),
        ];
        super::check_fields(&fields)
    }
}

/// The flatness-based LQR or LQI controller (module docs).
#[derive(Debug, Clone)]
pub struct FlatnessController {
    name: String,
    cfg: FlatnessConfig,
    /// 3 × 6 (LQR) or 3 × 9 (LQI) gain on (position error, velocity error[, integral]).
    gain: DMatrix<f64>,
    integral: Vector3<f64>,
    dt: f64,
    action_limit: f64,
    /// ρ C_D A_eff / 2m, 1/m.
    drag_per_mass: f64,
}

impl FlatnessController {
    /// Designs the gains for the task `task` (its agent rate, vehicle and action bounds).
    pub fn new(
        name: &str,
        cfg: FlatnessConfig,
        task: &TrackerConfig,
    ) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let dt = task.step_dt();
        let gain = design_gain(&cfg, dt)?;
        Ok(Self {
            name: name.to_string(),
            gain,
            integral: Vector3::zeros(),
            dt,
            action_limit: task.action_limit,
            drag_per_mass: task.vehicle.drag_constant() / task.vehicle.mass,
            cfg,
        })
    }

    /// The shipped LQR of [`FlatnessConfig::lqr_tuned`].
    pub fn lqr(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new("lqr", FlatnessConfig::lqr_tuned(), task)
    }

    /// The shipped LQI of [`FlatnessConfig::lqi_tuned`].
    pub fn lqi(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new("lqi", FlatnessConfig::lqi_tuned(), task)
    }

    /// The designed gain K (3 × 6 or 3 × 9).
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    pub fn config(&self) -> &FlatnessConfig {
        &self.cfg
    }
}

/// The error-state model (4.27)/(4.30) for three axes, ZOH-discretised at `dt`, and its DARE
/// gain for diagonal Q, R (module docs).
pub fn design_gain(cfg: &FlatnessConfig, dt: f64) -> Result<DMatrix<f64>, ControllerError> {
    let n = if cfg.q_integral.is_some() { 9 } else { 6 };
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, 3);
    let mut q = DMatrix::zeros(n, n);
    for axis in 0..3 {
        a[(axis, 3 + axis)] = 1.0;
        b[(3 + axis, axis)] = 1.0;
        q[(axis, axis)] = cfg.q_position;
        q[(3 + axis, 3 + axis)] = cfg.q_velocity;
        if let Some(qi) = cfg.q_integral {
            a[(6 + axis, axis)] = 1.0;
            q[(6 + axis, 6 + axis)] = qi;
        }
    }
    let r = DMatrix::identity(3, 3) * cfg.r_acceleration;
    let (ad, bd) = zoh(&a, &b, dt)?;
    let (k, _) = dlqr(&ad, &bd, &q, &r)?;
    Ok(k)
}

/// The inverse map (3.50)–(3.53): roll and pitch that point the thrust along the world-frame
/// acceleration command `u` (gravity included) at yaw `yaw`.
pub fn inverse_map(u: &Vector3<f64>, yaw: f64) -> [f64; 2] {
    let norm = u.norm();
    if norm <= f64::EPSILON {
        return [0.0, 0.0];
    }
    let (s, c) = yaw.sin_cos();
    // (3.51): z = R(ψ) u m / T with T = m‖u‖ (3.50).
    let z = Vector3::new(c * u.x + s * u.y, -s * u.x + c * u.y, u.z) / norm;
    [(-z.y).clamp(-1.0, 1.0).asin(), z.x.atan2(z.z)]
}

impl TrackerController for FlatnessController {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.integral = Vector3::zeros();
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let s = input.state;
        let p = s.body.position;
        let v = s.velocity;
        let r = &s.reference;
        let e_pos = p - r.position;
        let e_vel = v - r.velocity;
        let mut x = DVector::zeros(self.gain.ncols());
        for axis in 0..3 {
            x[axis] = e_pos[axis];
            x[3 + axis] = e_vel[axis];
        }
        if self.cfg.q_integral.is_some() {
            for axis in 0..3 {
                x[6 + axis] = self.integral[axis];
            }
            let lim = self.cfg.integral_limit;
            self.integral = (self.integral + e_pos * self.dt).map(|i| i.clamp(-lim, lim));
        }
        let feedback = -(&self.gain * x);
        let ahead = if self.cfg.lead > 0.0 {
            input.trajectory.reference(s.time + self.cfg.lead)?
        } else {
            *r
        };
        let mut u = ahead.acceleration + Vector3::new(0.0, 0.0, GRAVITY);
        if self.cfg.drag_feedforward {
            u += ahead.velocity * (self.drag_per_mass * ahead.velocity.norm());
        }
        u += Vector3::new(feedback[0], feedback[1], feedback[2]);
        let [roll, pitch] = inverse_map(&u, s.body.euler.z);
        let lim = self.action_limit;
        Ok([roll.clamp(-lim, lim), pitch.clamp(-lim, lim)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use knotfly_envs::flatness::flat_state;

    #[test]
    fn inverse_map_agrees_with_flatness() {
        for (ax, ay, yaw) in [
            (3.0, 0.0, 0.0),
            (0.0, -2.0, 0.0),
            (1.5, 2.5, 0.4),
            (-4.0, 1.0, -1.0),
        ] {
            let acc = Vector3::new(ax, ay, 0.0);
            let f = flat_state(0.034, acc, Vector3::zeros(), yaw);
            let [roll, pitch] = inverse_map(&(acc + Vector3::new(0.0, 0.0, GRAVITY)), yaw);
            assert!((roll - f.roll).abs() < 1e-12, "{ax} {ay} {yaw}");
            assert!((pitch - f.pitch).abs() < 1e-12, "{ax} {ay} {yaw}");
        }
    }

    #[test]
    fn gains_are_stabilising_and_decoupled() {
        for cfg in [FlatnessConfig::lqr_bryson(), FlatnessConfig::lqi_bryson()] {
            let k = design_gain(&cfg, 0.01).unwrap();
            let n = k.ncols();
            // Axis x's input depends only on axis x's states.
            for (row, col) in [(0, 1), (0, 4), (1, 0), (2, 3)] {
                assert!(k[(row, col)].abs() < 1e-9, "{n}: K[{row},{col}]");
            }
            assert!(k[(0, 0)] > 0.0 && k[(0, 3)] > 0.0);
            // Closed loop A_d − B_d K has spectral radius < 1.
            let mut a = DMatrix::zeros(n, n);
            let mut b = DMatrix::zeros(n, 3);
            for axis in 0..3 {
                a[(axis, 3 + axis)] = 1.0;
                b[(3 + axis, axis)] = 1.0;
                if n == 9 {
                    a[(6 + axis, axis)] = 1.0;
                }
            }
            let (ad, bd) = zoh(&a, &b, 0.01).unwrap();
            let closed = ad - bd * &k;
            let radius = closed
                .complex_eigenvalues()
                .iter()
                .map(|e| e.norm())
                .fold(0.0, f64::max);
            assert!(radius < 1.0, "{radius}");
        }
    }

    #[test]
    fn bad_config_is_a_typed_error() {
        let cfg = FlatnessConfig {
            r_acceleration: 0.0,
            ..FlatnessConfig::lqr_bryson()
        };
        assert!(matches!(
            FlatnessController::new("x", cfg, &TrackerConfig::thesis()),
            Err(ControllerError::Config {
                field: "r_acceleration",
                ..
            })
        ));
    }
}
