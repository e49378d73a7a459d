//! What flies the tracker (docs/tracker.md): the [`TrackerController`] interface that every roll/pitch
//! commander implements — the classical LQR and LQI of [`lqr`], the thesis's cascaded
//! position and velocity loops of [`cascade`], the LQR on the attitude-loop
//! model of [`attitude_lqr`] and the constrained MPC on that model of [`mpc`] (both beyond the
//! thesis), a trained PPO checkpoint on the
//! fast path ([`TrainedTracker`]: a direct policy, or a residual one that corrects the LQR,
//! [`residual`]) — and [`Tracker`], the embedding API a flight stack calls at 100 Hz.

pub mod attitude_lqr;
pub mod cascade;
pub mod lqr;
pub mod mpc;
pub mod residual;

pub use attitude_lqr::{AttitudeLqr, AttitudeLqrConfig};
pub use cascade::{Cascade, CascadeConfig};
pub use lqr::{FlatnessConfig, FlatnessController, design_gain, inverse_map};
pub use mpc::{Mpc, MpcConfig};
pub use residual::{ResidualTrackerEnv, TrainedTracker};

use crate::checkpoint::CheckpointError;
use crate::fast_mlp::FastPolicy;
use crate::pretrained;
use crate::riccati::RiccatiError;
use knotfly_envs::bspline::SplineError;
use knotfly_envs::tracker::env::ACTION_DIM;
use knotfly_envs::tracker::{
    RigidBodyState, TrackerConfig, TrackerConfigError, TrackerPreset, TrackerSnapshot,
    TrackerTrajectory, UnknownTrackerPreset, applied_action, write_observation,
};
use std::path::{Path, PathBuf};

/// What a tracker controller sees at each 100 Hz step.
#[derive(Debug, Clone, Copy)]
pub struct ControllerInput<'a> {
    /// The environment's observation (4.21), as a learned policy gets it.
    pub observation: &'a [f32],
    /// The full simulation state and the current reference, for model-based controllers.
    pub state: &'a TrackerSnapshot,
    /// The whole reference trajectory (for preview).
    pub trajectory: &'a TrackerTrajectory,
}

/// Why a controller could not produce a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    #[error("reference evaluation failed: {0}")]
    Reference(#[from] SplineError),
    #[error("gain design failed: {0}")]
    Design(#[from] RiccatiError),
    #[error("invalid controller config field `{field}` = {value}")]
    Config { field: &'static str, value: f64 },
    #[error("policy failed: {0}")]
    Policy(String),
    #[error("the {what} is not finite")]
    NonFinite { what: &'static str },
}

/// The first config field (name, value, its own condition) that is not finite or breaks its
/// condition, as a typed error.
fn check_fields(fields: &[(&'static str, f64, bool)]) -> Result<(), ControllerError> {
    match fields
        .iter()
        .find(|(_, value, ok)| !(value.is_finite() && *ok))
    {
        Some(&(field, value, _)) => Err(ControllerError::Config { field, value }),
        None => Ok(()),
    }
}

/// Anything that commands roll and pitch to the tracker: LQR, LQI, a trained policy.
pub trait TrackerController: Send {
    /// A short name for tables ("lqr", "lqi", "ppo").
    fn name(&self) -> &str;
    /// Forgets any per-episode memory (integrators, previous actions).
    fn reset(&mut self);
    /// The command (φ_cmd, θ_cmd) in radians for this step.
    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError>;
    /// Told, after [`Self::command`], the command actually sent when a residual policy changed it,
    /// for a controller whose memory depends on what the firmware received (the MPC's estimate of
    /// the firmware's attitude integral). The default ignores it.
    fn sent(&mut self, _command: [f64; 2]) {}
}

/// A policy's action as (roll, pitch).
fn roll_pitch(action: Result<Vec<f32>, crate::PolicyError>) -> Result<[f64; 2], ControllerError> {
    let action = action.map_err(|e| ControllerError::Policy(e.to_string()))?;
    match action.as_slice() {
        [roll, pitch] => Ok([f64::from(*roll), f64::from(*pitch)]),
        _ => Err(ControllerError::Policy(format!(
            "the policy acts in {} dimensions, the tracker needs 2",
            action.len()
        ))),
    }
}

/// Why a tracker could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(
        "{path}: the policy has observation/action dimensions {found:?}, the tracker needs {expected:?}"
    )]
    Dimensions {
        path: PathBuf,
        found: (usize, usize),
        expected: (usize, usize),
    },
    #[error(transparent)]
    Controller(#[from] ControllerError),
    #[error("invalid tracker config: {0}")]
    Config(#[from] TrackerConfigError),
    #[error("{path}: field `preset`: {source}")]
    ReplannerPreset {
        path: PathBuf,
        source: UnknownTrackerPreset,
    },
}

/// A roll/pitch commander ready for a flight loop: call [`Tracker::command`] every agent step
/// (10 ms for the thesis's task) with the vehicle's state and the reference trajectory; call
/// [`Tracker::reset`] before a new trajectory (controllers with memory — the LQI's integrator, the
/// attitude-model LQR's integrals — advance once per call). The observation of the task's preset
/// ((4.21) on `thesis`) is built and normalised inside exactly as in training
/// ([`knotfly_envs::tracker::write_observation`]), including the action history
/// A(t−1) − A(t−2), which the tracker keeps from its own commands.
pub struct Tracker {
    config: TrackerConfig,
    controller: Box<dyn TrackerController>,
    /// A(t−1) and A(t−2), as applied (clipped).
    actions: [[f64; 2]; 2],
    /// The observation buffer, [`TrackerConfig::observation_dim`] long.
    observation: Vec<f32>,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("controller", &self.controller.name())
            .field("actions", &self.actions)
            .finish_non_exhaustive()
    }
}

impl Tracker {
    /// Any controller on a validated task configuration.
    pub fn new(
        config: TrackerConfig,
        controller: impl TrackerController + 'static,
    ) -> Result<Self, TrackerError> {
        config.validate()?;
        Ok(Self {
            observation: vec![0.0; config.observation_dim()],
            config,
            controller: Box::new(controller),
            actions: [[0.0; 2]; 2],
        })
    }

    /// The shipped LQR baseline on the thesis's task.
    pub fn lqr() -> Result<Self, TrackerError> {
        let config = TrackerConfig::thesis();
        let controller = FlatnessController::lqr(&config)?;
        Self::new(config, controller)
    }

    /// The shipped LQI baseline on the thesis's task.
    pub fn lqi() -> Result<Self, TrackerError> {
        let config = TrackerConfig::thesis();
        let controller = FlatnessController::lqi(&config)?;
        Self::new(config, controller)
    }

    /// The LQR on the attitude-loop model ([`AttitudeLqr`]) on the thesis's task.
    pub fn lqr_attitude() -> Result<Self, TrackerError> {
        let config = TrackerConfig::thesis();
        let controller = AttitudeLqr::tuned(&config)?;
        Self::new(config, controller)
    }

    /// The constrained MPC on the attitude-loop model ([`Mpc`]) on the thesis's task.
    pub fn mpc() -> Result<Self, TrackerError> {
        let config = TrackerConfig::thesis();
        let controller = Mpc::tuned(&config)?;
        Self::new(config, controller)
    }

    /// A trained policy on the fast inference path (direct, or residual on the LQR when its
    /// checkpoint says so), on the task of the preset its checkpoint (in `dir`) records
    /// (`"preset": null`, as in checkpoints from before the tracker had presets, is `thesis`).
    pub fn from_policy(policy: FastPolicy, dir: &Path) -> Result<Self, TrackerError> {
        let preset =
            TrackerPreset::of_checkpoint(policy.meta().preset.as_deref()).map_err(|source| {
                TrackerError::ReplannerPreset {
                    path: dir.join("policy.json"),
                    source,
                }
            })?;
        let config = preset.config();
        let controller = TrainedTracker::new(policy, &config)?;
        let expected = (controller.expected_observation_dim(), ACTION_DIM);
        let policy = controller.policy();
        let found = (policy.observation_dim(), policy.action_dim());
        if found != expected {
            return Err(TrackerError::Dimensions {
                path: dir.join("policy.json"),
                found,
                expected,
            });
        }
        Self::new(config, controller)
    }

    /// Loads the trained tracker in checkpoint directory `dir`.
    pub fn load(dir: &Path) -> Result<Self, TrackerError> {
        Self::from_policy(FastPolicy::load(dir, "tracker")?, dir)
    }

    /// The shipped tracker policy of the `default` preset (`policies/pretrained/tracker-default`).
    pub fn default_policy() -> Result<Self, TrackerError> {
        Self::default_policy_for(TrackerPreset::Default)
    }

    /// The shipped tracker policy of `preset` (`policies/pretrained/tracker-<preset>`).
    pub fn default_policy_for(preset: TrackerPreset) -> Result<Self, TrackerError> {
        let shipped = pretrained::tracker(preset);
        Self::from_policy(FastPolicy::new(&shipped.checkpoint()?), &shipped.dir())
    }

    /// The shipped stack tracker (`policies/pretrained/tracker-stack`): a residual on the MPC
    /// of the `default` preset, trained on the stack's crossings (docs/stack.md).
    pub fn stack_policy() -> Result<Self, TrackerError> {
        let shipped = pretrained::TRACKER_STACK;
        Self::from_policy(FastPolicy::new(&shipped.checkpoint()?), &shipped.dir())
    }

    /// The shipped direct tracker of the `default` preset (`policies/pretrained/tracker-direct`):
    /// the network alone, with no MPC in flight (docs/tracker.md, "The direct tracker").
    pub fn direct_policy() -> Result<Self, TrackerError> {
        let shipped = pretrained::TRACKER_DIRECT;
        Self::from_policy(FastPolicy::new(&shipped.checkpoint()?), &shipped.dir())
    }

    pub fn name(&self) -> &str {
        self.controller.name()
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Forgets the action history and the controller's memory (a new trajectory).
    pub fn reset(&mut self) {
        self.actions = [[0.0; 2]; 2];
        self.controller.reset();
    }

    /// The (roll, pitch) command in radians, clipped to ±[`TrackerConfig::action_limit`], for
    /// the vehicle in `state` at `time` seconds into `reference`. A non-finite state or time is a
    /// typed error; nothing panics.
    pub fn command(
        &mut self,
        state: &RigidBodyState,
        reference: &TrackerTrajectory,
        time: f64,
    ) -> Result<[f64; 2], ControllerError> {
        if !time.is_finite() {
            return Err(ControllerError::NonFinite { what: "time" });
        }
        if !state.is_finite() {
            return Err(ControllerError::NonFinite {
                what: "vehicle state",
            });
        }
        let snapshot = TrackerSnapshot {
            time,
            body: *state,
            velocity: state.world_velocity(),
            reference: reference.reference(time)?,
            last_action: self.actions[0],
        };
        write_observation(
            self.config.preset,
            &snapshot,
            self.actions[1],
            reference,
            &mut self.observation,
        )?;
        let command = self.controller.command(&ControllerInput {
            observation: &self.observation,
            state: &snapshot,
            trajectory: reference,
        })?;
        let applied = applied_action(command, self.config.action_limit);
        self.actions = [applied, self.actions[0]];
        Ok(applied)
    }
}
