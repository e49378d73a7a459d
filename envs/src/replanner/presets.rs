//! The replanner's numbers: every limit, size and weight of docs/replanner.md in one struct, and the
//! presets `thesis` (the thesis's numbers, unchanged), `default` (the thesis's numbers with the
//! changes that make the task solvable, each justified by a measurement in docs/replanner.md,
//! "Calibration") and `crazyflie` (the room-sized crossing the simulated Crazyflie of the tracker
//! can fly, SPEC §11; docs/replanner.md, "The `crazyflie` preset").

use crate::forest::{ForestConfig, Sensor};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which preset a configuration came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplannerPreset {
    Thesis,
    Default,
    Crazyflie,
}

impl ReplannerPreset {
    pub const ALL: [ReplannerPreset; 3] = [
        ReplannerPreset::Thesis,
        ReplannerPreset::Default,
        ReplannerPreset::Crazyflie,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ReplannerPreset::Thesis => "thesis",
            ReplannerPreset::Default => "default",
            ReplannerPreset::Crazyflie => "crazyflie",
        }
    }

    pub fn config(self) -> ReplannerConfig {
        match self {
            ReplannerPreset::Thesis => ReplannerConfig::thesis(),
            ReplannerPreset::Default => ReplannerConfig::default_preset(),
            ReplannerPreset::Crazyflie => ReplannerConfig::crazyflie(),
        }
    }

    /// What the run-up and run-out add to the sensor range and to (p + 1)/k: 1 m in the 20 m
    /// forest, 0.25 m in the 4 m room, each more than the preset's largest obstacle radius
    /// ([`ReplannerConfig::fit_run_lengths`]).
    pub fn run_length_extra(self) -> f64 {
        match self {
            ReplannerPreset::Thesis | ReplannerPreset::Default => 1.0,
            ReplannerPreset::Crazyflie => 0.25,
        }
    }
}

impl fmt::Display for ReplannerPreset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown preset name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown preset `{0}` (expected `thesis`, `default` or `crazyflie`)")]
pub struct UnknownPreset(pub String);

impl FromStr for ReplannerPreset {
    type Err = UnknownPreset;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "thesis" => Ok(ReplannerPreset::Thesis),
            "default" => Ok(ReplannerPreset::Default),
            "crazyflie" => Ok(ReplannerPreset::Crazyflie),
            other => Err(UnknownPreset(other.to_string())),
        }
    }
}

/// Weights of the agility cost (3.39): the time integral over the modified interval of
/// w_a (‖a‖/a_ref)² + w_j (‖j‖/j_ref)² + w_ω (‖ω‖/ω_ref)², body rates dominant as the thesis asks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgilityWeights {
    pub acceleration: f64,
    pub jerk: f64,
    pub body_rate: f64,
    /// Reference acceleration a_ref, m/s².
    pub acceleration_ref: f64,
    /// Reference jerk j_ref, m/s³.
    pub jerk_ref: f64,
    /// Reference body rate ω_ref, rad/s.
    pub body_rate_ref: f64,
}

/// Where the action's displacement is measured from (beyond the thesis; docs/replanner.md,
/// "Action").
///
/// * `Zero`: the thesis's action, V itself: a zero action leaves P_new where knot insertion put
///   it — on the obstacle.
/// * `SmoothPush` (both presets): V_j = smooth push_j + bound·a_j
///   ([`super::Decision::smooth_push`]). The push-away ([`super::Decision::push_away`]) is the
///   displacement that restores the clearance at ū by (3.29), what the `heuristic` baseline
///   does; the smooth push keeps that displacement of the curve at ū and shares it among the
///   moved points so that the new curve's squared jerk is smallest (the uniform push's bump
///   breaks the jerk limit where a shaped one does not). The policy learns the correction
///   (residual learning): a freshly initialised policy (mean ≈ 0) starts at the smooth push
///   instead of on the obstacle, where almost every sampled action is infeasible and the reward
///   (3.39) is the same constant, so PPO gets no signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionOrigin {
    Zero,
    SmoothPush,
}

/// What one replanning decision may change (docs/replanner.md, "The horizon decision").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionKind {
    /// One inserted knot and `relocated_points` adjacent control points (Alg. 4, §3.3.2).
    #[default]
    Knot,
    /// A knot per conflict group and every control point of the sensed horizon that (3.33) lets
    /// move ([`super::horizon::HorizonDecision`]; SPEC §13).
    Horizon,
}

impl DecisionKind {
    pub const ALL: [DecisionKind; 2] = [DecisionKind::Knot, DecisionKind::Horizon];

    /// The name configs, flags and checkpoints use.
    pub fn name(self) -> &'static str {
        match self {
            DecisionKind::Knot => "knot",
            DecisionKind::Horizon => "horizon",
        }
    }

    /// The decision of that name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }
}

/// Everything that defines a replanning problem (docs/replanner.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplannerConfig {
    pub preset: ReplannerPreset,
    /// What a replan's decision may change (the knot decision where a config does not say). An
    /// environment, a relocator or a policy of one decision acts in it whatever this says
    /// ([`ReplannerConfig::with_decision`]); it sets what the preset trains and serves.
    #[serde(default)]
    pub decision: DecisionKind,
    /// Spline degree p (6: C⁴ and jerk continuity, §3.3.1).
    pub degree: usize,
    /// Knot spans per metre of the initial straight plan: a flight of L metres starts as a
    /// spline of p + ⌈L · k⌉ control points ([`ReplannerConfig::control_point_count`]), so each
    /// knot span is at most 1/k metres long whatever the crossing's length.
    pub control_points_per_metre: f64,
    /// Adjacent control points the action relocates (1 in the thesis; docs/replanner.md, "Presets").
    pub relocated_points: usize,
    /// Speed band [v_min, v_max], m/s (3.41).
    pub v_min: f64,
    pub v_max: f64,
    /// Cruise speed of the initial plan, m/s.
    pub v_cruise: f64,
    /// ‖a‖ ≤ a_max, m/s² (3.42).
    pub a_max: f64,
    /// ‖j‖ ≤ j_max, m/s³ (3.43).
    pub j_max: f64,
    /// |roll|, |pitch| ≤ tilt_max, degrees (3.44)–(3.45).
    pub tilt_max_deg: f64,
    pub sensor: Sensor,
    /// Vehicle radius, m.
    pub vehicle_radius: f64,
    /// Safety margin d_safe, m (3.40).
    pub safety_margin: f64,
    /// Replan latency budget δ, seconds: the plan's next δ never changes (3.33).
    pub latency_budget_s: f64,
    pub forest: ForestConfig,
    /// Reward when any constraint breaks (3.39).
    pub infeasible_reward: f64,
    /// The action's bound: each displacement component is in [−bound, bound] metres around the
    /// action's origin.
    pub action_bound: f64,
    /// What a zero action means (see [`ActionOrigin`]).
    pub action_origin: ActionOrigin,
    pub agility: AgilityWeights,
    /// Constraint samples per knot span of the modified interval.
    pub samples_per_span: usize,
    /// Other sensed obstacles in the observation (padded and masked).
    pub observed_obstacles: usize,
    /// Replans after which a flight is abandoned as a timeout.
    pub max_replans_per_flight: usize,
}

impl ReplannerConfig {
    /// Every number the thesis states (§3.5.1: v ∈ [8.5, 11] m/s, a ≤ 15 m/s², j ≤ 50 m/s³;
    /// §3.5: 20° / 4 m sensor; §3.3.1: p = 6; one relocated control point). What it leaves open
    /// is set once here: tilt 60° (15 m/s² alone needs 57°) and the control-point count
    /// (calibrated in docs/replanner.md, Fig. 3.9).
    pub fn thesis() -> Self {
        Self {
            preset: ReplannerPreset::Thesis,
            decision: DecisionKind::Knot,
            degree: 6,
            control_points_per_metre: 0.5,
            relocated_points: 1,
            v_min: 8.5,
            v_max: 11.0,
            v_cruise: 9.75,
            a_max: 15.0,
            j_max: 50.0,
            tilt_max_deg: 60.0,
            sensor: Sensor {
                fov_deg: 20.0,
                range: 4.0,
            },
            vehicle_radius: 0.15,
            safety_margin: 0.10,
            latency_budget_s: 0.005,
            forest: ForestConfig {
                side: 20.0,
                density: 0.1,
                radius_range: (0.15, 0.35),
                min_chord: 16.0,
                // The sensor's range and 1 m more: the first obstacle is sensed at full range.
                run_up: 5.0,
                // (p + 1) / k = 14 m, and 1 m more (docs/replanner.md, "Run-out").
                run_out: 15.0,
            },
            infeasible_reward: -10.0,
            action_bound: 0.5,
            action_origin: ActionOrigin::SmoothPush,
            agility: AgilityWeights {
                acceleration: 0.1,
                jerk: 0.2,
                body_rate: 0.7,
                acceleration_ref: 15.0,
                jerk_ref: 50.0,
                body_rate_ref: 3.0,
            },
            samples_per_span: 32,
            observed_obstacles: 4,
            max_replans_per_flight: 64,
        }
    }

    /// The thesis preset with the changes that make the forest crossing most solvable
    /// (docs/replanner.md, "Calibration": range 20 m, j_max 200 m/s³, 8 relocated points), and
    /// the decision that flies it best: the horizon decision (docs/replanner.md, "The horizon
    /// decision": 98.6 % of the crossings at ρ 0.1 against the knot decision's 76 %).
    pub fn default_preset() -> Self {
        let mut cfg = Self::thesis();
        cfg.preset = ReplannerPreset::Default;
        cfg.decision = DecisionKind::Horizon;
        cfg.sensor.range = 20.0;
        cfg.j_max = 200.0;
        cfg.relocated_points = 8;
        // The sensor's range and 1 m more, as in the thesis preset.
        cfg.forest.run_up = 21.0;
        cfg
    }

    /// The room-sized crossing of SPEC §11 for the simulated Crazyflie the tracker flies
    /// (docs/replanner.md, "The `crazyflie` preset"). The limits lie inside the tracker's `default`
    /// envelope, κ · (min(c₁, g tan 30°) − c₂v²) with κ = 0.9: at v_max = 2 m/s that is
    /// 4.63 m/s², above both a_max = 4.5 m/s² and g tan 25° = 4.57 m/s² (tested against the
    /// envelope's own numbers). Cruise 1.5 m/s in a band of 1–2 m/s, where the tracker's
    /// references fly (peak speed 1.9–2.7 m/s, 10th–90th percentile). A 4 m square (the
    /// tracker's box) of pipes 0.05–0.10 m in radius, a vehicle of 0.07 m radius, the 20° sensor
    /// along the velocity, sensing and replanning at 100 Hz (δ = 10 ms). Sensor range, jerk
    /// limit, relocated points, control-point density and obstacle density are the calibration's
    /// (docs/replanner.md, "Calibration of `crazyflie`").
    pub fn crazyflie() -> Self {
        let mut cfg = Self {
            preset: ReplannerPreset::Crazyflie,
            decision: DecisionKind::Knot,
            degree: 6,
            control_points_per_metre: 2.0,
            relocated_points: 8,
            v_min: 1.0,
            v_max: 2.0,
            v_cruise: 1.5,
            a_max: 4.5,
            j_max: 20.0,
            tilt_max_deg: 25.0,
            sensor: Sensor {
                fov_deg: 20.0,
                range: 3.0,
            },
            vehicle_radius: 0.07,
            safety_margin: 0.05,
            latency_budget_s: 0.01,
            forest: ForestConfig {
                side: 4.0,
                density: 1.2,
                radius_range: (0.05, 0.10),
                min_chord: 3.2,
                run_up: 0.0,
                run_out: 0.0,
            },
            infeasible_reward: -10.0,
            action_bound: 0.25,
            action_origin: ActionOrigin::SmoothPush,
            agility: AgilityWeights {
                acceleration: 0.1,
                jerk: 0.2,
                body_rate: 0.7,
                acceleration_ref: 4.5,
                jerk_ref: 40.0,
                body_rate_ref: 3.0,
            },
            samples_per_span: 32,
            observed_obstacles: 4,
            max_replans_per_flight: 64,
        };
        cfg.fit_run_lengths();
        cfg
    }

    /// Sets the run-up to the sensor range and the run-out to (p + 1)/k, each plus the preset's
    /// [`ReplannerPreset::run_length_extra`] (more than the largest obstacle radius): nothing is
    /// sensed at the start and the first obstacle is sensed at full range, and the last p + 1
    /// control points act outside the square (docs/replanner.md, "Run-out").
    pub fn fit_run_lengths(&mut self) {
        let extra = self.preset.run_length_extra();
        self.forest.run_up = self.sensor.range + extra;
        self.forest.run_out = (self.degree + 1) as f64 / self.control_points_per_metre + extra;
    }

    /// Control points of the initial straight plan over `length` metres: p + ⌈length · k⌉
    /// (k = [`ReplannerConfig::control_points_per_metre`]), and at least 2p + 2.
    pub fn control_point_count(&self, length: f64) -> usize {
        let spans = (length.max(0.0) * self.control_points_per_metre).ceil() as usize;
        (self.degree + spans).max(2 * self.degree + 2)
    }

    /// The required distance between a trajectory point and an obstacle's edge:
    /// r_vehicle + d_safe (3.40).
    pub fn clearance(&self) -> f64 {
        self.vehicle_radius + self.safety_margin
    }

    /// The constraint set (3.40)–(3.45) as the checker uses it.
    pub fn limits(&self) -> super::Limits {
        super::Limits {
            v_min: self.v_min,
            v_max: self.v_max,
            a_max: self.a_max,
            j_max: self.j_max,
            tilt_max: self.tilt_max_deg.to_radians(),
            clearance: self.clearance(),
            latency_budget_s: self.latency_budget_s,
        }
    }

    /// Draws a forest and mission for this configuration.
    pub fn sample_forest(&self, rng: &mut impl rand::Rng) -> crate::forest::Forest {
        self.forest.sample(rng)
    }

    /// This configuration in `decision`.
    pub fn with_decision(mut self, decision: DecisionKind) -> Self {
        self.decision = decision;
        self
    }

    /// Observation length in this configuration's decision ([`ReplannerConfig::observation_dim_in`]).
    pub fn observation_dim(&self) -> usize {
        self.observation_dim_in(self.decision)
    }

    /// Observation length in `decision`: see [`super::observation`] and
    /// [`super::horizon::HorizonDecision::observe`].
    pub fn observation_dim_in(&self, decision: DecisionKind) -> usize {
        match decision {
            DecisionKind::Knot => super::observation::dimension(self),
            DecisionKind::Horizon => super::horizon::decision::observation_dim(),
        }
    }

    /// Action length in this configuration's decision ([`ReplannerConfig::action_dim_in`]).
    pub fn action_dim(&self) -> usize {
        self.action_dim_in(self.decision)
    }

    /// Action length in `decision`: for the knot decision a 2-D displacement per relocated
    /// control point; for the horizon decision one side per cluster.
    pub fn action_dim_in(&self, decision: DecisionKind) -> usize {
        match decision {
            DecisionKind::Knot => 2 * self.relocated_points,
            DecisionKind::Horizon => super::horizon::decision::ACTION_DIM,
        }
    }

    /// Checks the numbers a user may have edited; names the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("v_min", self.v_min),
            ("v_max", self.v_max),
            ("v_cruise", self.v_cruise),
            ("a_max", self.a_max),
            ("j_max", self.j_max),
            ("tilt_max_deg", self.tilt_max_deg),
            ("sensor.fov_deg", self.sensor.fov_deg),
            ("sensor.range", self.sensor.range),
            ("latency_budget_s", self.latency_budget_s),
            ("action_bound", self.action_bound),
            ("control_points_per_metre", self.control_points_per_metre),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::new(
                    field,
                    value,
                    "must be finite and positive",
                ));
            }
        }
        self.forest.validate().map_err(|e| ConfigError {
            field: forest_field(e.field),
            value: e.value,
            requirement: e.requirement.to_string(),
        })?;
        let sensed_from = self.sensor.range + self.forest.radius_range.1;
        if self.forest.run_up < sensed_from {
            return Err(ConfigError {
                field: "forest.run_up",
                value: self.forest.run_up,
                requirement: format!(
                    "must be at least the sensor range plus the largest obstacle radius \
                     ({sensed_from} m), so that nothing is sensed at the start"
                ),
            });
        }
        let support = (self.degree + 1) as f64 / self.control_points_per_metre;
        if self.forest.run_out < support {
            return Err(ConfigError {
                field: "forest.run_out",
                value: self.forest.run_out,
                requirement: format!(
                    "must be at least (degree + 1) / control_points_per_metre ({support} m), so \
                     that the last degree + 1 control points act outside the square"
                ),
            });
        }
        let checks = [
            (
                "v_cruise",
                self.v_cruise,
                self.v_cruise >= self.v_min && self.v_cruise <= self.v_max,
            ),
            (
                "degree",
                self.degree as f64,
                (1..=crate::bspline::MAX_DEGREE).contains(&self.degree),
            ),
            (
                "relocated_points",
                self.relocated_points as f64,
                (1..=super::MAX_RELOCATED).contains(&self.relocated_points),
            ),
            (
                "samples_per_span",
                self.samples_per_span as f64,
                self.samples_per_span >= 2,
            ),
            ("tilt_max_deg", self.tilt_max_deg, self.tilt_max_deg < 90.0),
            (
                "sensor.fov_deg",
                self.sensor.fov_deg,
                self.sensor.fov_deg < 180.0,
            ),
            (
                "vehicle_radius",
                self.vehicle_radius,
                self.vehicle_radius >= 0.0 && self.vehicle_radius.is_finite(),
            ),
            (
                "safety_margin",
                self.safety_margin,
                self.safety_margin >= 0.0 && self.safety_margin.is_finite(),
            ),
        ];
        for (field, value, ok) in checks {
            if !ok {
                return Err(ConfigError::new(field, value, "is out of range"));
            }
        }
        Ok(())
    }
}

/// A configuration field with an unusable value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("replanner config field `{field}` has an invalid value {value}: {requirement}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: f64,
    /// What the value must be.
    pub requirement: String,
}

impl ConfigError {
    fn new(field: &'static str, value: f64, requirement: &str) -> Self {
        Self {
            field,
            value,
            requirement: requirement.to_string(),
        }
    }
}

/// The replanner configuration's name of a [`ForestConfig`] field.
fn forest_field(field: &'static str) -> &'static str {
    match field {
        "side" => "forest.side",
        "density" => "forest.density",
        "radius_range.0" => "forest.radius_range.0",
        "radius_range.1" => "forest.radius_range.1",
        "min_chord" => "forest.min_chord",
        "run_up" => "forest.run_up",
        "run_out" => "forest.run_out",
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_differ_only_where_allowed() {
        let t = ReplannerConfig::thesis();
        let d = ReplannerConfig::default_preset();
        t.validate().unwrap();
        d.validate().unwrap();
        let mut d_as_t = d.clone();
        d_as_t.preset = ReplannerPreset::Thesis;
        d_as_t.sensor.range = t.sensor.range;
        d_as_t.j_max = t.j_max;
        d_as_t.relocated_points = t.relocated_points;
        d_as_t.control_points_per_metre = t.control_points_per_metre;
        // The run-up follows the sensor range (at least range + largest radius).
        d_as_t.forest.run_up = t.forest.run_up;
        d_as_t.forest.run_out = t.forest.run_out;
        assert_eq!(d.decision, DecisionKind::Horizon);
        d_as_t.decision = t.decision;
        assert_eq!(
            d_as_t, t,
            "default may change only jerk, sensor range, relocated points, control-point density and the decision"
        );
    }

    #[test]
    fn crazyflie_run_lengths_follow_its_sensor_range_and_knot_density() {
        let cfg = ReplannerConfig::crazyflie();
        cfg.validate().unwrap();
        let extra = ReplannerPreset::Crazyflie.run_length_extra();
        assert!(extra > cfg.forest.radius_range.1);
        let support = (cfg.degree + 1) as f64 / cfg.control_points_per_metre;
        assert!((cfg.forest.run_up - (cfg.sensor.range + extra)).abs() < 1e-12);
        assert!((cfg.forest.run_out - (support + extra)).abs() < 1e-12);
        // Another range and density move them the same way.
        let mut other = cfg.clone();
        other.sensor.range = 3.5;
        other.control_points_per_metre = 4.0;
        other.fit_run_lengths();
        assert!((other.forest.run_up - (3.5 + extra)).abs() < 1e-12);
        assert!((other.forest.run_out - (7.0 / 4.0 + extra)).abs() < 1e-12);
        other.validate().unwrap();
        // The rule reproduces the other presets' lengths.
        for mut preset in [ReplannerConfig::thesis(), ReplannerConfig::default_preset()] {
            let written = preset.forest.clone();
            preset.fit_run_lengths();
            assert_eq!(preset.forest, written);
        }
    }

    #[test]
    fn crazyflie_limits_lie_inside_the_tracker_default_envelope() {
        use crate::flatness::GRAVITY;
        use crate::tracker::{FlightEnvelope, TrackerConfig};
        let cfg = ReplannerConfig::crazyflie();
        let tracker = TrackerConfig::default_preset();
        let kappa = tracker.trajectory.limit_fraction;
        let envelope =
            FlightEnvelope::of(&tracker.vehicle).with_tilt_limit(tracker.trajectory.tilt_limit);
        // Flown at constant altitude, the replanner's horizontal acceleration is at most
        // min(a_max, g tan tilt_max); the tracker's references stay within κ(c₁' − c₂v²), least
        // at the top of the speed band.
        for k in 0..=100 {
            let v = cfg.v_max * k as f64 / 100.0;
            assert!(
                cfg.a_max <= kappa * envelope.max_acceleration(v),
                "a_max at {v} m/s"
            );
            assert!(
                GRAVITY * cfg.tilt_max_deg.to_radians().tan()
                    <= kappa * envelope.max_acceleration(v),
                "tilt at {v} m/s"
            );
        }
        assert!(cfg.v_max < envelope.max_forward_speed());
        assert!(cfg.tilt_max_deg.to_radians() <= tracker.action_limit);
        assert!(cfg.v_cruise >= 1.5 && cfg.v_min < cfg.v_cruise && cfg.v_cruise < cfg.v_max);
        // The tracker's box, the vehicle, the pipes and the sensor of SPEC §11.
        assert_eq!(cfg.forest.side, tracker.arena[0]);
        assert_eq!(cfg.forest.side, tracker.arena[1]);
        assert_eq!(cfg.vehicle_radius, 0.07);
        assert_eq!(cfg.forest.radius_range, (0.05, 0.10));
        assert_eq!(cfg.sensor.fov_deg, 20.0);
        assert_eq!(cfg.decision, DecisionKind::Knot);
        // Sensing and replanning at the tracker's 100 Hz.
        assert!((cfg.latency_budget_s - tracker.step_dt()).abs() < 1e-12);
    }

    #[test]
    fn preset_names_round_trip() {
        for p in ReplannerPreset::ALL {
            assert_eq!(p.name().parse::<ReplannerPreset>().unwrap(), p);
        }
        assert!("fast".parse::<ReplannerPreset>().is_err());
    }
}
