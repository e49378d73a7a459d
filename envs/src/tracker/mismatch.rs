//! A plant the controllers were not designed for (docs/tracker.md, "Plant mismatch"): the
//! vehicle flown differs from the nominal one the firmware, the classical controllers and the
//! policies assume, in mass, drag or maximum thrust; the command arrives late; the motors lag; or
//! the state the controllers see is noisy.
//!
//! Only the simulated vehicle changes: the firmware keeps the nominal parameters (its hover
//! feed-forward is the nominal mass's), and so does every controller built from the task's
//! configuration. Errors, rewards and terminations are measured on the true state.
//!
//! * **Mass, drag, thrust**: the rigid body (4.2) integrates with m, C_D and T_max scaled (the
//!   PWM → thrust map scales with T_max).
//! * **Command latency**: the roll and pitch the vehicle receives are the ones commanded that
//!   many agent steps (10 ms each) before; level before the first.
//! * **Motor lag**: each motor's PWM follows the firmware's command through a first-order lag of
//!   time constant τ, ṗ = (p_cmd − p)/τ, discretised exactly at 1 kHz (the motor's speed
//!   follows its command; thrust stays the identified map of the lagged PWM).
//! * **Observation noise**: every agent step, the controllers see the position and the world
//!   velocity plus white Gaussian noise of the given standard deviations per axis, drawn from
//!   the episode's own stream (so an episode is still a function of its seed).

use serde::{Deserialize, Serialize};

use super::TrackerConfigError;
use super::dynamics::VehicleParams;

/// How the flown plant differs from the nominal one. [`PlantMismatch::default`] is none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantMismatch {
    /// The mass flown, as a multiple of the nominal.
    pub mass_scale: f64,
    /// The drag coefficient flown, as a multiple of the nominal.
    pub drag_scale: f64,
    /// The maximum thrust flown, as a multiple of the nominal.
    pub thrust_scale: f64,
    /// Agent steps between a command and the vehicle receiving it.
    pub latency_steps: u32,
    /// The motors' first-order time constant, s (0: they follow at once).
    pub motor_lag_s: f64,
    /// Standard deviation of the observed position, per axis, m.
    pub position_noise_m: f64,
    /// Standard deviation of the observed world velocity, per axis, m/s.
    pub velocity_noise_mps: f64,
}

impl Default for PlantMismatch {
    fn default() -> Self {
        Self {
            mass_scale: 1.0,
            drag_scale: 1.0,
            thrust_scale: 1.0,
            latency_steps: 0,
            motor_lag_s: 0.0,
            position_noise_m: 0.0,
            velocity_noise_mps: 0.0,
        }
    }
}

/// Most agent steps of command latency.
pub const MAX_LATENCY_STEPS: u32 = 100;

impl PlantMismatch {
    /// No mismatch: the nominal plant, seen exactly.
    pub fn is_nominal(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the controllers see a noisy state.
    pub fn has_noise(&self) -> bool {
        self.position_noise_m > 0.0 || self.velocity_noise_mps > 0.0
    }

    /// The vehicle flown, for the `nominal` one.
    pub fn plant(&self, nominal: &VehicleParams) -> VehicleParams {
        VehicleParams {
            mass: nominal.mass * self.mass_scale,
            drag_coefficient: nominal.drag_coefficient * self.drag_scale,
            max_thrust: nominal.max_thrust * self.thrust_scale,
            ..nominal.clone()
        }
    }

    /// Checks every field: scales in (0, 10], a latency up to [`MAX_LATENCY_STEPS`], lag and
    /// noise in [0, 1].
    pub fn validate(&self) -> Result<(), TrackerConfigError> {
        let bad = |field: &'static str, value: f64| Err(TrackerConfigError { field, value });
        for (field, value) in [
            ("plant.mass_scale", self.mass_scale),
            ("plant.drag_scale", self.drag_scale),
            ("plant.thrust_scale", self.thrust_scale),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= 10.0) {
                return bad(field, value);
            }
        }
        if self.latency_steps > MAX_LATENCY_STEPS {
            return bad("plant.latency_steps", f64::from(self.latency_steps));
        }
        for (field, value) in [
            ("plant.motor_lag_s", self.motor_lag_s),
            ("plant.position_noise_m", self.position_noise_m),
            ("plant.velocity_noise_mps", self.velocity_noise_mps),
        ] {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return bad(field, value);
            }
        }
        Ok(())
    }
}

/// The named mismatch cases `eval tracker --mismatch` flies (docs/tracker.md, "Plant mismatch").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MismatchCase {
    Nominal,
    /// Mass ×0.85 and ×1.15.
    MassLow,
    MassHigh,
    /// Drag ×0.5 and ×2.
    DragLow,
    DragHigh,
    /// Maximum thrust ×0.9 and ×1.1.
    ThrustLow,
    ThrustHigh,
    /// A command latency of 1 and 2 agent steps.
    Latency1,
    Latency2,
    /// A motor lag of 20 and 50 ms.
    MotorLag20,
    MotorLag50,
    /// Observation noise: 5 mm of position and 2 cm/s of velocity per axis (a motion-capture or
    /// Lighthouse-class estimate, not a flow deck's).
    Noise,
}

impl MismatchCase {
    /// Every case, nominal first.
    pub const ALL: [MismatchCase; 12] = [
        Self::Nominal,
        Self::MassLow,
        Self::MassHigh,
        Self::DragLow,
        Self::DragHigh,
        Self::ThrustLow,
        Self::ThrustHigh,
        Self::Latency1,
        Self::Latency2,
        Self::MotorLag20,
        Self::MotorLag50,
        Self::Noise,
    ];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Nominal => "nominal",
            Self::MassLow => "mass-0.85",
            Self::MassHigh => "mass-1.15",
            Self::DragLow => "drag-0.5",
            Self::DragHigh => "drag-2",
            Self::ThrustLow => "thrust-0.9",
            Self::ThrustHigh => "thrust-1.1",
            Self::Latency1 => "latency-1",
            Self::Latency2 => "latency-2",
            Self::MotorLag20 => "motor-lag-20ms",
            Self::MotorLag50 => "motor-lag-50ms",
            Self::Noise => "noise",
        }
    }

    /// The case named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The plant it flies.
    pub fn mismatch(self) -> PlantMismatch {
        let nominal = PlantMismatch::default();
        match self {
            Self::Nominal => nominal,
            Self::MassLow | Self::MassHigh => PlantMismatch {
                mass_scale: if self == Self::MassLow { 0.85 } else { 1.15 },
                ..nominal
            },
            Self::DragLow | Self::DragHigh => PlantMismatch {
                drag_scale: if self == Self::DragLow { 0.5 } else { 2.0 },
                ..nominal
            },
            Self::ThrustLow | Self::ThrustHigh => PlantMismatch {
                thrust_scale: if self == Self::ThrustLow { 0.9 } else { 1.1 },
                ..nominal
            },
            Self::Latency1 | Self::Latency2 => PlantMismatch {
                latency_steps: if self == Self::Latency1 { 1 } else { 2 },
                ..nominal
            },
            Self::MotorLag20 | Self::MotorLag50 => PlantMismatch {
                motor_lag_s: if self == Self::MotorLag20 { 0.02 } else { 0.05 },
                ..nominal
            },
            Self::Noise => PlantMismatch {
                position_noise_m: 0.005,
                velocity_noise_mps: 0.02,
                ..nominal
            },
        }
    }
}

impl std::fmt::Display for MismatchCase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_is_named_once_and_valid() {
        for case in MismatchCase::ALL {
            assert_eq!(MismatchCase::from_name(case.name()), Some(case));
            assert!(case.mismatch().validate().is_ok(), "{case}");
            assert_eq!(case.mismatch().is_nominal(), case == MismatchCase::Nominal);
        }
        assert_eq!(MismatchCase::from_name("mass-2"), None);
    }

    #[test]
    fn the_plant_scales_only_what_it_names() {
        let nominal = VehicleParams::crazyflie();
        let heavy = MismatchCase::MassHigh.mismatch().plant(&nominal);
        assert!((heavy.mass - 1.15 * nominal.mass).abs() < 1e-15);
        assert_eq!(heavy.max_thrust, nominal.max_thrust);
        assert_eq!(heavy.inertia, nominal.inertia);
        let bad = PlantMismatch {
            thrust_scale: 0.0,
            ..PlantMismatch::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "plant.thrust_scale");
    }
}
