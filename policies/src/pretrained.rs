//! The shipped default policies: checkpoints trained by knotfly's own `train` command and
//! committed under `policies/pretrained/<name>/` (each with a `TRAINED.md` saying the exact
//! command, seed, commit and measured quality). They are compiled into the crate, so
//! [`crate::Replanner::default_policy`] and [`crate::Tracker::default_policy`] work in an
//! embedded binary with no files beside it; loading still validates them like any checkpoint.

use crate::checkpoint::{Checkpoint, CheckpointError};
use knotfly_envs::replanner::ReplannerPreset;
use knotfly_envs::tracker::TrackerPreset;
use std::path::{Path, PathBuf};

/// A compiled-in checkpoint.
#[derive(Debug, Clone, Copy)]
pub struct Shipped {
    /// Folder name under `policies/pretrained/`.
    pub name: &'static str,
    /// The task it was trained for.
    pub task: &'static str,
    meta: &'static str,
    weights: &'static [u8],
}

macro_rules! shipped {
    ($name:literal, $task:literal) => {
        Shipped {
            name: $name,
            task: $task,
            meta: include_str!(concat!("../pretrained/", $name, "/policy.json")),
            weights: include_bytes!(concat!("../pretrained/", $name, "/policy.safetensors")),
        }
    };
}

/// The replanner for the `default` preset.
pub const REPLANNER_DEFAULT: Shipped = shipped!("replanner-default", "replanner");
/// The replanner for the `thesis` preset.
pub const REPLANNER_THESIS: Shipped = shipped!("replanner-thesis", "replanner");
/// The replanner for the `crazyflie` preset (docs/replanner.md, "The `crazyflie` preset").
pub const REPLANNER_CRAZYFLIE: Shipped = shipped!("replanner-crazyflie", "replanner");
/// The horizon-decision replanner for the `default` preset (docs/replanner.md, "The horizon
/// decision"); `thesis` keeps the knot decision.
pub const REPLANNER_HORIZON: Shipped = shipped!("replanner-horizon", "replanner");
/// The tracker for the `default` preset.
pub const TRACKER_DEFAULT: Shipped = shipped!("tracker-default", "tracker");
/// The stack tracker: trained on the `default` preset's vehicle following the stack's
/// crossings as the `crazyflie` replanner plans and replans them (docs/stack.md, "The stack
/// tracker"); `eval stack` flies it.
pub const TRACKER_STACK: Shipped = shipped!("tracker-stack", "tracker");
/// The tracker for the `thesis` preset.
pub const TRACKER_THESIS: Shipped = shipped!("tracker-thesis", "tracker");
/// The direct tracker for the `default` preset (docs/tracker.md, "The direct tracker"): the
/// network alone on its last three observations, no MPC in flight.
pub const TRACKER_DIRECT: Shipped = shipped!("tracker-direct", "tracker");

/// Every shipped policy.
pub const ALL: [Shipped; 8] = [
    REPLANNER_DEFAULT,
    REPLANNER_THESIS,
    REPLANNER_CRAZYFLIE,
    REPLANNER_HORIZON,
    TRACKER_DEFAULT,
    TRACKER_STACK,
    TRACKER_THESIS,
    TRACKER_DIRECT,
];

/// The shipped replanner for a preset.
pub fn replanner(preset: ReplannerPreset) -> Shipped {
    match preset {
        ReplannerPreset::Default => REPLANNER_DEFAULT,
        ReplannerPreset::Thesis => REPLANNER_THESIS,
        ReplannerPreset::Crazyflie => REPLANNER_CRAZYFLIE,
    }
}

/// The shipped horizon-decision replanner for a preset, where it has one (`default`).
pub fn replanner_horizon(preset: ReplannerPreset) -> Option<Shipped> {
    match preset {
        ReplannerPreset::Default => Some(REPLANNER_HORIZON),
        ReplannerPreset::Thesis | ReplannerPreset::Crazyflie => None,
    }
}

/// The shipped tracker for a preset.
pub fn tracker(preset: TrackerPreset) -> Shipped {
    match preset {
        TrackerPreset::Default => TRACKER_DEFAULT,
        TrackerPreset::Thesis => TRACKER_THESIS,
    }
}

/// The shipped direct tracker for a preset, where it has one (`default`).
pub fn tracker_direct(preset: TrackerPreset) -> Option<Shipped> {
    match preset {
        TrackerPreset::Default => Some(TRACKER_DIRECT),
        TrackerPreset::Thesis => None,
    }
}

impl Shipped {
    /// Where the checkpoint lives in the source tree (named in errors and reports).
    pub fn dir(&self) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("pretrained")
            .join(self.name)
    }

    /// The validated checkpoint.
    pub fn checkpoint(&self) -> Result<Checkpoint, CheckpointError> {
        let dir = self.dir();
        Checkpoint::from_bytes(&dir, self.meta, self.weights)?.for_task(&dir, self.task)
    }
}
