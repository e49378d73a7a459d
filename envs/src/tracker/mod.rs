//! The tracker task (thesis ch. 4, docs/tracker.md): the Crazyflie 2.1 rigid body ([`dynamics`]), its
//! on-board inner loops ([`firmware`]), random feasible trajectories ([`trajectories`]), the
//! 100 Hz roll/pitch tracking environment ([`env`](mod@env)), its observations
//! ([`observation`](mod@observation)) and the two presets `thesis` and `default`
//! ([`presets`]). This module holds the task's numbers, [`TrackerConfig`], validated into a typed
//! [`TrackerConfigError`].

pub mod dynamics;
pub mod env;
pub mod firmware;
pub mod mismatch;
pub mod observation;
pub mod presets;
pub mod references;
pub mod trajectories;

pub use dynamics::{RigidBodyState, VehicleParams};
pub use env::{TrackerEnv, applied_action};
pub use firmware::{Firmware, FirmwareGains, Setpoint};
pub use mismatch::{MismatchCase, PlantMismatch};
pub use observation::{
    DEFAULT_OBSERVATION_DIM, OBSERVATION_DIM, PREVIEW_HORIZONS, TrackerSnapshot, observation,
    write_observation,
};
pub use presets::{DEFAULT_MARGIN, DEFAULT_WALL_CLEARANCE, TrackerPreset, UnknownTrackerPreset};
pub use references::{ReferenceSource, Schedule};
pub use trajectories::{FlightEnvelope, Reference, TrackerTrajectory, TrajectoryConfig};

use serde::{Deserialize, Serialize};

/// The reward thresholds of Table 4.2: each term of (4.22) is positive exactly below its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardThresholds {
    /// |P − x|, |P − y|, m (4 cm).
    pub position: f64,
    /// |Ṗ − ẋ|, |Ṗ − ẏ|, m/s (50 cm/s).
    pub velocity: f64,
    /// ‖A(t−1) − A(t−2)‖ / Δt, deg/s (600 °/s).
    pub action_rate_deg_s: f64,
}

/// Everything that defines the tracking problem (docs/tracker.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// The preset this task was made from (a configuration saved without one is `thesis`).
    #[serde(default = "thesis_preset")]
    pub preset: TrackerPreset,
    pub vehicle: VehicleParams,
    pub firmware: FirmwareGains,
    pub trajectory: TrajectoryConfig,
    /// Physics ticks (1 kHz) per agent step: 10 → the agent acts at 100 Hz.
    pub ticks_per_step: u64,
    /// Roll and pitch commands are clipped to ±this, rad (30°).
    pub action_limit: f64,
    pub thresholds: RewardThresholds,
    /// Reward of the step that leaves the box (−100).
    pub termination_reward: f64,
    /// The box 0 < x < `arena[0]`, 0 < y < `arena[1]`, 0 < z < `arena[2]`, m.
    pub arena: [f64; 3],
    /// A roll or pitch beyond this ends the episode like leaving the box (the Euler kinematics
    /// (4.6) are singular at ±90°), rad.
    pub max_tilt: f64,
    /// How the vehicle flown differs from `vehicle`, the one every controller assumes
    /// ([`mismatch`]; none by default).
    #[serde(default, skip_serializing_if = "PlantMismatch::is_nominal")]
    pub plant: PlantMismatch,
}

fn thesis_preset() -> TrackerPreset {
    TrackerPreset::Thesis
}

impl TrackerConfig {
    /// The thesis's task: Table 4.1's vehicle, the legacy firmware gains, §4.3's trajectories,
    /// 100 Hz, ±30°, Table 4.2's thresholds, −100 outside 4 × 4 × 2 m.
    pub fn thesis() -> Self {
        Self {
            preset: TrackerPreset::Thesis,
            vehicle: VehicleParams::crazyflie(),
            firmware: FirmwareGains::thesis(),
            trajectory: TrajectoryConfig::thesis(),
            ticks_per_step: 10,
            action_limit: 30f64.to_radians(),
            thresholds: RewardThresholds {
                position: 0.04,
                velocity: 0.5,
                action_rate_deg_s: 600.0,
            },
            termination_reward: -100.0,
            arena: [4.0, 4.0, 2.0],
            max_tilt: 80f64.to_radians(),
            plant: PlantMismatch::default(),
        }
    }

    /// Seconds between agent steps.
    pub fn step_dt(&self) -> f64 {
        self.ticks_per_step as f64 / firmware::TICK_HZ as f64
    }

    /// Checks every field; the first bad one is named in the error.
    pub fn validate(&self) -> Result<(), TrackerConfigError> {
        let v = &self.vehicle;
        let t = &self.trajectory;
        let positive = [
            ("vehicle.mass", v.mass),
            ("vehicle.arm", v.arm),
            ("vehicle.inertia[0]", v.inertia[0]),
            ("vehicle.inertia[1]", v.inertia[1]),
            ("vehicle.inertia[2]", v.inertia[2]),
            ("vehicle.air_density", v.air_density),
            ("vehicle.drag_coefficient", v.drag_coefficient),
            ("vehicle.effective_area", v.effective_area),
            ("action_limit", self.action_limit),
            ("thresholds.position", self.thresholds.position),
            ("thresholds.velocity", self.thresholds.velocity),
            (
                "thresholds.action_rate_deg_s",
                self.thresholds.action_rate_deg_s,
            ),
            ("arena[0]", self.arena[0]),
            ("arena[1]", self.arena[1]),
            ("arena[2]", self.arena[2]),
            ("max_tilt", self.max_tilt),
            ("trajectory.limit_fraction", t.limit_fraction),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(TrackerConfigError { field, value });
            }
        }
        let checks = [
            (
                "vehicle.max_thrust",
                v.max_thrust,
                v.max_thrust.is_finite() && v.max_thrust > v.mass * crate::flatness::GRAVITY,
            ),
            (
                "ticks_per_step",
                self.ticks_per_step as f64,
                (1..=firmware::TICK_HZ).contains(&self.ticks_per_step),
            ),
            (
                "trajectory.degree",
                t.degree as f64,
                (1..=crate::bspline::MAX_DEGREE).contains(&t.degree),
            ),
            (
                "trajectory.random_points",
                t.random_points as f64,
                t.random_points >= 2 && t.random_points + 4 > t.degree,
            ),
            (
                "trajectory.area_min",
                t.area_min,
                t.area_min.is_finite() && t.area_min >= 0.0,
            ),
            (
                "trajectory.area_max",
                t.area_max,
                t.area_max.is_finite()
                    && t.area_max > t.area_min
                    && t.area_max < self.arena[0].min(self.arena[1]),
            ),
            (
                "trajectory.altitude",
                t.altitude,
                t.altitude.is_finite() && t.altitude > 0.0 && t.altitude < self.arena[2],
            ),
            (
                "trajectory.limit_fraction",
                t.limit_fraction,
                t.limit_fraction <= 1.0,
            ),
            (
                "trajectory.tilt_limit",
                t.tilt_limit.unwrap_or(0.5),
                t.tilt_limit
                    .is_none_or(|b| b.is_finite() && b > 0.0 && b < std::f64::consts::FRAC_PI_2),
            ),
            (
                "termination_reward",
                self.termination_reward,
                self.termination_reward.is_finite(),
            ),
            (
                "max_tilt",
                self.max_tilt,
                self.max_tilt < std::f64::consts::FRAC_PI_2,
            ),
            (
                "action_limit",
                self.action_limit,
                self.action_limit < self.max_tilt,
            ),
        ];
        for (field, value, ok) in checks {
            if !ok {
                return Err(TrackerConfigError { field, value });
            }
        }
        self.plant.validate()?;
        let flown = self.plant.plant(v);
        if flown.max_thrust <= flown.mass * crate::flatness::GRAVITY {
            return Err(TrackerConfigError {
                field: "plant.thrust_scale",
                value: self.plant.thrust_scale,
            });
        }
        Ok(())
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self::thesis()
    }
}

/// A tracker configuration field with an invalid value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("tracker config field `{field}` has an invalid value {value}")]
pub struct TrackerConfigError {
    pub field: &'static str,
    pub value: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_config_is_valid_and_bad_fields_are_named() {
        assert_eq!(TrackerConfig::thesis().validate(), Ok(()));
        let mut c = TrackerConfig::thesis();
        c.vehicle.mass = -1.0;
        assert_eq!(c.validate().map_err(|e| e.field), Err("vehicle.mass"));
        let mut c = TrackerConfig::thesis();
        c.trajectory.limit_fraction = 1.5;
        assert_eq!(
            c.validate().map_err(|e| e.field),
            Err("trajectory.limit_fraction")
        );
        let mut c = TrackerConfig::thesis();
        c.ticks_per_step = 0;
        assert_eq!(c.validate().map_err(|e| e.field), Err("ticks_per_step"));
        let mut c = TrackerConfig::thesis();
        c.vehicle.max_thrust = 0.2;
        assert_eq!(c.validate().map_err(|e| e.field), Err("vehicle.max_thrust"));
        for bad in [0.0, -0.1, 1.6, f64::NAN] {
            let mut c = TrackerConfig::default_preset();
            c.trajectory.tilt_limit = Some(bad);
            assert_eq!(
                c.validate().map_err(|e| e.field),
                Err("trajectory.tilt_limit")
            );
        }
    }
}
