//! The tracker's presets (docs/tracker.md, "Presets"), separate from the replanner's: `thesis`,
//! the task exactly as first built from §4.3–4.4, and `default`, the same vehicle, firmware,
//! reward and box with trajectories the commands can fly and an observation a tracker can use
//! anywhere in the box.
//!
//! * **`thesis`**: trajectories up to the full drag-limited envelope a_max(v) of (4.15), the
//!   observation (4.21) ([`super::observation::observation`], 9 numbers in SI units).
//! * **`default`**: trajectories within κ · min(a_max(v), g·tan(bound) − c₂v²), κ =
//!   [`DEFAULT_MARGIN`] = 0.9 and the bound the command bound (30°), so the reference never asks
//!   for more tilt than the commands allow, with a margin left for control (the thesis's example
//!   peaks at 6.2 of a feasible 7 m/s²: "nearly at its limits … to leave enough control space");
//!   the observation of [`super::observation`] (no absolute x, y; the reference acceleration and a
//!   0.1–0.3 s preview, scaled for the network); and the thesis's 3.5 m square of control points
//!   centred in the 4 m box, [`DEFAULT_WALL_CLEARANCE`] from every wall. The thesis puts the
//!   square in the box's corner, [0, 3.5]², so its references may run along the walls x = 0 and
//!   y = 0, where a controller a centimetre behind leaves the box; a B-spline stays inside its
//!   control points' convex hull, so the `default` references keep 0.25 m from every wall.

use super::TrackerConfig;
use super::observation::DEFAULT_OBSERVATION_DIM;
use super::observation::OBSERVATION_DIM;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// κ of the `default` preset: the fraction of the tilt-capped envelope its trajectories use.
pub const DEFAULT_MARGIN: f64 = 0.9;

/// The `default` preset's least distance from its references to the box's walls, m: the thesis's
/// 3.5 m square centred in the 4 m box (module docs).
pub const DEFAULT_WALL_CLEARANCE: f64 = 0.25;

/// Which tracker preset a configuration came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackerPreset {
    Thesis,
    Default,
}

impl TrackerPreset {
    pub const ALL: [TrackerPreset; 2] = [TrackerPreset::Thesis, TrackerPreset::Default];

    pub fn name(self) -> &'static str {
        match self {
            TrackerPreset::Thesis => "thesis",
            TrackerPreset::Default => "default",
        }
    }

    /// The preset's task.
    pub fn config(self) -> TrackerConfig {
        match self {
            TrackerPreset::Thesis => TrackerConfig::thesis(),
            TrackerPreset::Default => TrackerConfig::default_preset(),
        }
    }

    /// Length of the preset's observation vector.
    pub fn observation_dim(self) -> usize {
        match self {
            TrackerPreset::Thesis => OBSERVATION_DIM,
            TrackerPreset::Default => DEFAULT_OBSERVATION_DIM,
        }
    }

    /// The preset `policy.json`'s `preset` names; `None` (checkpoints written before the tracker
    /// had presets, such as the shipped `policies/pretrained/tracker`) is `thesis`.
    pub fn of_checkpoint(preset: Option<&str>) -> Result<Self, UnknownTrackerPreset> {
        preset.map_or(Ok(TrackerPreset::Thesis), |name| name.parse())
    }
}

impl fmt::Display for TrackerPreset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown tracker preset name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown tracker preset `{0}` (expected `thesis` or `default`)")]
pub struct UnknownTrackerPreset(pub String);

impl FromStr for TrackerPreset {
    type Err = UnknownTrackerPreset;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TrackerPreset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownTrackerPreset(s.to_string()))
    }
}

impl TrackerConfig {
    /// The `default` preset (module docs): the thesis's task with trajectories within
    /// κ · min(a_max(v), g·tan(bound) − c₂v²), their control points
    /// [`DEFAULT_WALL_CLEARANCE`] inside the walls, and the `default` observation.
    pub fn default_preset() -> Self {
        let mut cfg = Self::thesis();
        cfg.preset = TrackerPreset::Default;
        cfg.trajectory.limit_fraction = DEFAULT_MARGIN;
        cfg.trajectory.tilt_limit = Some(cfg.action_limit);
        let side = cfg.trajectory.area_max - cfg.trajectory.area_min;
        cfg.trajectory.area_min = DEFAULT_WALL_CLEARANCE;
        cfg.trajectory.area_max = DEFAULT_WALL_CLEARANCE + side;
        cfg
    }

    /// Length of this task's observation vector (9 for `thesis`, 21 for `default`).
    pub fn observation_dim(&self) -> usize {
        self.preset.observation_dim()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_null_is_thesis() {
        for p in TrackerPreset::ALL {
            assert_eq!(p.name().parse::<TrackerPreset>(), Ok(p));
            assert_eq!(p.config().preset, p);
            assert_eq!(p.config().validate(), Ok(()));
        }
        assert!("fast".parse::<TrackerPreset>().is_err());
        assert_eq!(
            TrackerPreset::of_checkpoint(None),
            Ok(TrackerPreset::Thesis)
        );
        assert_eq!(
            TrackerPreset::of_checkpoint(Some("default")),
            Ok(TrackerPreset::Default)
        );
    }

    #[test]
    fn a_config_without_preset_or_tilt_limit_reads_as_the_thesis() {
        let mut json = serde_json::to_value(TrackerConfig::thesis()).unwrap();
        let object = json.as_object_mut().unwrap();
        object.remove("preset");
        object["trajectory"]
            .as_object_mut()
            .unwrap()
            .remove("tilt_limit");
        let back: TrackerConfig = serde_json::from_value(json).unwrap();
        assert_eq!(back, TrackerConfig::thesis());
    }
}
