//! A classical baseline beyond the thesis: the LQR designed on a model that includes the
//! firmware's attitude loop, with a feed-forward that inverts it (docs/tracker.md).
//!
//! The thesis's LQR ([`super::lqr`]) treats the commanded tilt as the vehicle's acceleration, so
//! the legacy attitude PI (K_P = 3.5, K_I = 2, time constant ≈ 0.3 s) is a lag it can only lead
//! by a fixed preview. This controller models it instead.
//!
//! **Model.** Per horizontal axis, with the tilt τ that accelerates the vehicle along it (x:
//! pitch θ; y: −roll φ, at the firmware's fixed yaw 0) and ξ the firmware's integral of the
//! attitude error ((3.54)–(3.55) with an ideal rate loop, in radians):
//!
//! ṗ = v, v̇ = g τ (small tilt), τ̇ = K_P (τ_c − τ) + K_I ξ, ξ̇ = τ_c − τ,
//!
//! with input the command τ_c. It is discretised by zero-order hold at the agent's 100 Hz and K
//! (1 × 4, the same for both axes) comes from our DARE solver ([`crate::riccati::dlqr`]).
//!
//! **Feed-forward (model inversion).** The reference's tilt τʳ(t) is the inverse map (3.50)–(3.53)
//! of its acceleration plus gravity, and τ̇ʳ its central difference (1 ms). The command that
//! makes the model's attitude follow τʳ exactly is τ_cʳ = τʳ + (τ̇ʳ − K_I ξʳ) / K_P, where ξʳ,
//! the integral the firmware would hold on the reference, is advanced every step by
//! ξʳ ← ξʳ + Δt (τ_cʳ − τʳ) from 0 (trajectories start at rest).
//!
//! **Control law.** τ_c = τ_cʳ − K (p − pʳ, v − vʳ, τ − τʳ, ξ̂ − ξʳ), clipped to the action
//! bound, where τ is the measured tilt and ξ̂ the controller's estimate of the firmware's
//! integral, ξ̂ ← clamp(ξ̂ + Δt (τ_c − τ)) at the firmware's limit (±20°·s). The controller
//! therefore assumes it is called once per agent step, in order, from [`TrackerController::reset`].

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use super::{ControllerError, ControllerInput, TrackerController, inverse_map};
use crate::checkpoint::ATTITUDE_LQR_BASE;
use crate::riccati::{dlqr, zoh};
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::tracker::{FirmwareGains, TrackerConfig, TrackerTrajectory};

/// Step of the central difference that gives τ̇ʳ, seconds.
const TILT_RATE_STEP_S: f64 = 1e-3;

/// Weights of [`AttitudeLqr`]: Q = diag(q_position, q_velocity, q_tilt, q_integral), R = r_tilt,
/// the same for both axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttitudeLqrConfig {
    /// Q weight of the position error, 1/m².
    pub q_position: f64,
    /// Q weight of the velocity error, 1/(m/s)².
    pub q_velocity: f64,
    /// Q weight of the tilt error, 1/rad².
    pub q_tilt: f64,
    /// Q weight of the firmware-integral error, 1/(rad·s)².
    pub q_integral: f64,
    /// R weight of the tilt command, 1/rad².
    pub r_tilt: f64,
    /// Add the drag of the reference velocity, (ρ C_D A_eff / 2m) ‖v‖ v, to the acceleration
    /// the reference tilt is computed from.
    pub drag_feedforward: bool,
}

impl AttitudeLqrConfig {
    /// The shipped weights, from Bryson's rule and a search on tuning trajectories disjoint from
    /// the evaluation's (docs/tracker.md): acceptable errors 0.3346 m and 1.793 m/s, no weight
    /// on the inner states, and the action bound (30°) as the acceptable command.
    pub fn tuned() -> Self {
        Self {
            q_position: 0.3346f64.powi(-2),
            q_velocity: 1.7930f64.powi(-2),
            q_tilt: 0.0,
            q_integral: 0.0,
            r_tilt: 30f64.to_radians().powi(-2),
            drag_feedforward: false,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), ControllerError> {
        let fields = [
            ("q_position", self.q_position, self.q_position >= 0.0),
            ("q_velocity", self.q_velocity, self.q_velocity >= 0.0),
            ("q_tilt", self.q_tilt, self.q_tilt >= 0.0),
            ("q_integral", self.q_integral, self.q_integral >= 0.0),
            ("r_tilt", self.r_tilt, self.r_tilt > 0.0),
        ];
        super::check_fields(&fields)
    }
}

/// The two integrals an attitude-loop controller carries per axis (x, y): ξʳ, the firmware's
/// attitude integral along the reference, and ξ̂, its estimate from the commands sent and the
/// tilt flown, clamped like the firmware's (its `attitude_integral_limit`).
#[derive(Debug, Clone)]
pub(crate) struct FirmwareIntegrals {
    dt: f64,
    limit: f64,
    /// ξʳ per axis.
    pub(crate) reference: [f64; 2],
    /// ξ̂ per axis.
    pub(crate) estimate: [f64; 2],
    /// Per axis, ξ̂ before the last [`Self::advance`] and the tilt it used, so that the step can
    /// be redone with the command actually sent ([`Self::resend`]).
    last: [(f64, f64); 2],
}

impl FirmwareIntegrals {
    pub(crate) fn new(task: &TrackerConfig) -> Self {
        Self {
            dt: task.step_dt(),
            limit: task.firmware.attitude_integral_limit.to_radians(),
            reference: [0.0; 2],
            estimate: [0.0; 2],
            last: [(0.0, 0.0); 2],
        }
    }

    pub(crate) fn reset(&mut self) {
        self.reference = [0.0; 2];
        self.estimate = [0.0; 2];
        self.last = [(0.0, 0.0); 2];
    }

    /// ξ̂ − ξʳ on `axis`: the integral error the gain acts on.
    pub(crate) fn error(&self, axis: usize) -> f64 {
        self.estimate[axis] - self.reference[axis]
    }

    /// One agent step on `axis`: the reference feed-forward `feedforward` against the reference
    /// tilt `tilt_ref`, the command `command` sent against the tilt `tilt` flown.
    pub(crate) fn advance(
        &mut self,
        axis: usize,
        feedforward: f64,
        tilt_ref: f64,
        command: f64,
        tilt: f64,
    ) {
        self.reference[axis] += self.dt * (feedforward - tilt_ref);
        self.last[axis] = (self.estimate[axis], tilt);
        self.estimate[axis] =
            (self.estimate[axis] + self.dt * (command - tilt)).clamp(-self.limit, self.limit);
    }

    /// Redoes the last step's ξ̂ on `axis` with `command`, the command actually sent.
    pub(crate) fn resend(&mut self, axis: usize, command: f64) {
        let (before, tilt) = self.last[axis];
        self.estimate[axis] = (before + self.dt * (command - tilt)).clamp(-self.limit, self.limit);
    }
}

/// The attitude-model LQR (module docs).
#[derive(Debug, Clone)]
pub struct AttitudeLqr {
    cfg: AttitudeLqrConfig,
    /// K on (position, velocity, tilt, integral) errors of one axis.
    gain: [f64; 4],
    kp: f64,
    ki: f64,
    action_limit: f64,
    integrals: FirmwareIntegrals,
    /// ρ C_D A_eff / 2m when the drag is fed forward, else 0; 1/m.
    drag_per_mass: f64,
}

impl AttitudeLqr {
    /// Designs the gain for `task` (its firmware gains, agent rate and action bound).
    pub fn new(cfg: AttitudeLqrConfig, task: &TrackerConfig) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let dt = task.step_dt();
        let gain = design_gain(&cfg, &task.firmware, dt)?;
        let drag_per_mass = if cfg.drag_feedforward {
            task.vehicle.drag_constant() / task.vehicle.mass
        } else {
            0.0
        };
        Ok(Self {
            cfg,
            gain,
            kp: task.firmware.attitude_kp,
            ki: task.firmware.attitude_ki,
            action_limit: task.action_limit,
            integrals: FirmwareIntegrals::new(task),
            drag_per_mass,
        })
    }

    /// The shipped weights ([`AttitudeLqrConfig::tuned`]).
    pub fn tuned(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new(AttitudeLqrConfig::tuned(), task)
    }

    /// The designed gain K on one axis's (position, velocity, tilt, integral) errors.
    pub fn gain(&self) -> [f64; 4] {
        self.gain
    }

    pub fn config(&self) -> &AttitudeLqrConfig {
        &self.cfg
    }
}

/// The model's (A, B) for one axis (module docs), continuous time.
pub fn axis_model(firmware: &FirmwareGains) -> (DMatrix<f64>, DMatrix<f64>) {
    let (kp, ki) = (firmware.attitude_kp, firmware.attitude_ki);
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, GRAVITY, 0.0,
        0.0, 0.0, -kp, ki,
        0.0, 0.0, -1.0, 0.0,
    ]);
    let b = DMatrix::from_column_slice(4, 1, &[0.0, 0.0, kp, 1.0]);
    (a, b)
}

/// One axis's discrete design problem: the ZOH-discretised [`axis_model`] (A_d, B_d) and the
/// weights (Q, R) of `cfg`.
#[derive(Debug, Clone)]
pub struct AxisDesign {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
}

impl AxisDesign {
    /// The design at step `dt` for the firmware `firmware` and the weights `cfg`.
    pub fn new(
        cfg: &AttitudeLqrConfig,
        firmware: &FirmwareGains,
        dt: f64,
    ) -> Result<Self, ControllerError> {
        let (a, b) = axis_model(firmware);
        let (a, b) = zoh(&a, &b, dt)?;
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![
            cfg.q_position,
            cfg.q_velocity,
            cfg.q_tilt,
            cfg.q_integral,
        ]));
        let r = DMatrix::from_element(1, 1, cfg.r_tilt);
        Ok(Self { a, b, q, r })
    }

    /// The DARE's gain K (1 × 4) and solution X.
    pub fn lqr(&self) -> Result<(DMatrix<f64>, DMatrix<f64>), ControllerError> {
        Ok(dlqr(&self.a, &self.b, &self.q, &self.r)?)
    }
}

/// K of the ZOH-discretised [`axis_model`] at step `dt` for the weights `cfg`.
pub fn design_gain(
    cfg: &AttitudeLqrConfig,
    firmware: &FirmwareGains,
    dt: f64,
) -> Result<[f64; 4], ControllerError> {
    let (k, _) = AxisDesign::new(cfg, firmware, dt)?.lqr()?;
    Ok([k[(0, 0)], k[(0, 1)], k[(0, 2)], k[(0, 3)]])
}

/// The reference's tilts τʳ (x: pitch, y: −roll) at time `t` and their rates τ̇ʳ, by a central
/// difference over ±[`TILT_RATE_STEP_S`] (one-sided before that time has passed).
pub fn reference_tilt_and_rate(
    trajectory: &TrackerTrajectory,
    t: f64,
    drag_per_mass: f64,
) -> Result<([f64; 2], [f64; 2]), ControllerError> {
    let h = TILT_RATE_STEP_S;
    let tilt = reference_tilt(trajectory, t, drag_per_mass)?;
    let before_t = (t - h).max(0.0);
    let before = reference_tilt(trajectory, before_t, drag_per_mass)?;
    let after = reference_tilt(trajectory, t + h, drag_per_mass)?;
    let rate = [0, 1].map(|axis| (after[axis] - before[axis]) / (t + h - before_t));
    Ok((tilt, rate))
}

/// The reference's tilts (x: pitch, y: −roll) at time `t`: the inverse map of its acceleration
/// plus gravity (plus the drag `drag_per_mass` ‖v‖ v it meets) at yaw 0.
fn reference_tilt(
    trajectory: &TrackerTrajectory,
    t: f64,
    drag_per_mass: f64,
) -> Result<[f64; 2], ControllerError> {
    let r = trajectory.reference(t)?;
    let drag = r.velocity * (drag_per_mass * r.velocity.norm());
    let u = r.acceleration + drag + Vector3::new(0.0, 0.0, GRAVITY);
    let [roll, pitch] = inverse_map(&u, 0.0);
    Ok([pitch, -roll])
}

impl TrackerController for AttitudeLqr {
    fn name(&self) -> &str {
        ATTITUDE_LQR_BASE
    }

    fn reset(&mut self) {
        self.integrals.reset();
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let s = input.state;
        let (tilt_ref, tilt_rate) =
            reference_tilt_and_rate(input.trajectory, s.time, self.drag_per_mass)?;
        let tilt = [s.body.euler.y, -s.body.euler.x];
        let mut command = [0.0; 2];
        for axis in 0..2 {
            let feedforward = tilt_ref[axis]
                + (tilt_rate[axis] - self.ki * self.integrals.reference[axis]) / self.kp;
            let error = [
                s.body.position[axis] - s.reference.position[axis],
                s.velocity[axis] - s.reference.velocity[axis],
                tilt[axis] - tilt_ref[axis],
                self.integrals.error(axis),
            ];
            let feedback: f64 = self.gain.iter().zip(error).map(|(k, e)| k * e).sum();
            let c = (feedforward - feedback).clamp(-self.action_limit, self.action_limit);
            command[axis] = c;
            self.integrals
                .advance(axis, feedforward, tilt_ref[axis], c, tilt[axis]);
        }
        Ok([-command[1], command[0]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_stabilises_the_attitude_model() {
        let task = TrackerConfig::thesis();
        let ctrl = AttitudeLqr::tuned(&task).unwrap();
        let (a, b) = axis_model(&task.firmware);
        let (ad, bd) = zoh(&a, &b, task.step_dt()).unwrap();
        let k = DMatrix::from_row_slice(1, 4, &ctrl.gain());
        let radius = (ad - bd * k)
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "{radius}");
        // Position and velocity errors push the command against themselves.
        assert!(ctrl.gain()[0] > 0.0 && ctrl.gain()[1] > 0.0);
    }

    #[test]
    fn bad_config_is_a_typed_error() {
        let cfg = AttitudeLqrConfig {
            r_tilt: f64::NAN,
            ..AttitudeLqrConfig::tuned()
        };
        assert!(matches!(
            AttitudeLqr::new(cfg, &TrackerConfig::thesis()),
            Err(ControllerError::Config {
                field: "r_tilt",
                ..
            })
        ));
    }
}
