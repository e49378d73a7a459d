//! The cascaded position and velocity loops of ArduPilot's position controller, as the thesis
//! flew them outdoors (§3.7, Figs. 3.31 and 3.34): a proportional loop on the position error
//! sets the velocity target around the reference velocity, a PID loop on the velocity error
//! sets the acceleration, and the acceleration is turned into roll and pitch by the flatness map
//! (3.50)–(3.51). The thesis's "pos+vel" controller ([`CascadeConfig::pv_tuned`]) ends there;
//! its "pos+vel+acc" ([`CascadeConfig::pva_tuned`]) adds the reference acceleration to the
//! velocity loop's output as a feed-forward.
//!
//! Per horizontal axis, at the agent rate (dt = 10 ms on the tracker's tasks):
//!
//! ```text
//! v_target = v_ref + k_p (p_ref − p)
//! e_v      = v_target − v
//! a        = k_vp e_v + k_vi ∫ e_v dt + k_vd de_v/dt  (+ a_ref with feed-forward)
//! ```
//!
//! The integral is bounded to ±`integral_limit` m/s² of acceleration (anti-windup), and the
//! derivative is the backward difference of e_v (zero on the first step after a reset). The
//! vertical acceleration is the reference's plus gravity; altitude itself is the tracker
//! world's (docs/tracker.md).

use super::lqr::inverse_map;
use super::{ControllerError, ControllerInput, TrackerController, check_fields};
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::tracker::TrackerConfig;
use nalgebra::{Vector2, Vector3};

/// The gains of the cascade (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CascadeConfig {
    /// Position loop gain k_p, 1/s.
    pub position_gain: f64,
    /// Velocity loop proportional gain k_vp, 1/s.
    pub velocity_p: f64,
    /// Velocity loop integral gain k_vi, 1/s².
    pub velocity_i: f64,
    /// Velocity loop derivative gain k_vd (dimensionless).
    pub velocity_d: f64,
    /// Bound on the integral term's acceleration, m/s².
    pub integral_limit: f64,
    /// Add the reference acceleration to the velocity loop's output ("pos+vel+acc").
    pub acceleration_feedforward: bool,
}

impl CascadeConfig {
    /// The thesis's "pos+vel" controller, its gains from the search of
    /// docs/recorded/tracker-cascade-tuning.md (`default` references of tuning seed 1000).
    pub fn pv_tuned() -> Self {
        Self {
            position_gain: 3.3502,
            velocity_p: 54.840,
            velocity_i: 0.0,
            velocity_d: 21.885,
            integral_limit: 2.0,
            acceleration_feedforward: false,
        }
    }

    /// The thesis's "pos+vel+acc" controller, its gains from the same search.
    pub fn pva_tuned() -> Self {
        Self {
            position_gain: 3.7690,
            velocity_p: 32.498,
            velocity_i: 0.0,
            velocity_d: 15.502,
            integral_limit: 2.0,
            acceleration_feedforward: true,
        }
    }

    fn validate(&self) -> Result<(), ControllerError> {
        check_fields(&[
            (
                "position_gain",
                self.position_gain,
                self.position_gain >= 0.0,
            ),
            ("velocity_p", self.velocity_p, self.velocity_p >= 0.0),
            ("velocity_i", self.velocity_i, self.velocity_i >= 0.0),
            ("velocity_d", self.velocity_d, self.velocity_d >= 0.0),
            (
                "integral_limit",
                self.integral_limit,
                self.integral_limit >= 0.0,
            ),
        ])
    }
}

/// The cascade of the module docs, as a [`TrackerController`].
#[derive(Debug, Clone)]
pub struct Cascade {
    name: String,
    cfg: CascadeConfig,
    dt: f64,
    action_limit: f64,
    /// ∫ e_v dt per horizontal axis, m.
    integral: Vector2<f64>,
    /// The last step's velocity error, for the derivative; `None` after a reset.
    last_error: Option<Vector2<f64>>,
}

impl Cascade {
    /// The cascade with gains `cfg` on the task `task` (its agent rate and action bound).
    pub fn new(
        name: &str,
        cfg: CascadeConfig,
        task: &TrackerConfig,
    ) -> Result<Self, ControllerError> {
        cfg.validate()?;
        Ok(Self {
            name: name.to_string(),
            cfg,
            dt: task.step_dt(),
            action_limit: task.action_limit,
            integral: Vector2::zeros(),
            last_error: None,
        })
    }

    /// The shipped "pos+vel" controller, named `cascade-pv`.
    pub fn pv(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new("cascade-pv", CascadeConfig::pv_tuned(), task)
    }

    /// The shipped "pos+vel+acc" controller, named `cascade-pva`.
    pub fn pva(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new("cascade-pva", CascadeConfig::pva_tuned(), task)
    }

    pub fn config(&self) -> &CascadeConfig {
        &self.cfg
    }

    /// The horizontal acceleration the loops ask for, m/s².
    fn acceleration(&mut self, input: &ControllerInput<'_>) -> Vector2<f64> {
        let s = input.state;
        let r = &s.reference;
        let horizontal = |v: Vector3<f64>| Vector2::new(v.x, v.y);
        let position_error = horizontal(r.position - s.body.position);
        let velocity_target = horizontal(r.velocity) + self.cfg.position_gain * position_error;
        let error = velocity_target - horizontal(s.velocity);
        let limit = self.cfg.integral_limit;
        if self.cfg.velocity_i > 0.0 {
            let bound = limit / self.cfg.velocity_i;
            self.integral = (self.integral + error * self.dt).map(|i| i.clamp(-bound, bound));
        }
        let derivative = self
            .last_error
            .map_or(Vector2::zeros(), |last| (error - last) / self.dt);
        self.last_error = Some(error);
        let mut acceleration = self.cfg.velocity_p * error
            + self.cfg.velocity_i * self.integral
            + self.cfg.velocity_d * derivative;
        if self.cfg.acceleration_feedforward {
            acceleration += horizontal(r.acceleration);
        }
        acceleration
    }
}

impl TrackerController for Cascade {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.integral = Vector2::zeros();
        self.last_error = None;
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let a = self.acceleration(input);
        if !(a.x.is_finite() && a.y.is_finite()) {
            return Err(ControllerError::NonFinite {
                what: "cascade's acceleration",
            });
        }
        let vertical = input.state.reference.acceleration.z + GRAVITY;
        let u = Vector3::new(a.x, a.y, vertical);
        let [roll, pitch] = inverse_map(&u, input.state.body.euler.z);
        let lim = self.action_limit;
        Ok([roll.clamp(-lim, lim), pitch.clamp(-lim, lim)])
    }
}
