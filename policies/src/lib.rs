//! # knotfly-policies — what acts
//!
//! Everything that chooses actions in knotfly's worlds, and the crate a flight stack embeds:
//!
//! * **Serving** — [`Replanner`] (`load`, `default_policy`, `replan`: detect → insert → relocate →
//!   double-checked new spline, never an unchecked plan) and [`Tracker`] (`load`,
//!   `default_policy`, `command`: the observation built exactly as in training, and for a
//!   residual checkpoint the classical controller it corrects, [`tracker::residual`]); the fast
//!   allocation-free inference path [`FastPolicy`] ([`fast_mlp`]); the shipped default policies,
//!   compiled in ([`pretrained`]).
//! * **Learned policies** — the checkpoint format of docs/checkpoint-format.md ([`checkpoint`]:
//!   metadata and named f32 tensors, read and written with no network library), the network's
//!   shape it records ([`network`]) and observation normalisation ([`normalization`]). The Burn
//!   network PPO trains, and its reference forward, are on the training side
//!   (`knotfly-agents`): this crate has no Burn in its dependency tree.
//! * **Baselines** behind the same interfaces — the replanner's heuristic and oracle
//!   ([`replanner::baselines`], docs/replanner.md, implementing [`knotfly_envs::replanner::Relocator`]) and
//!   the tracker's flatness-based LQR and LQI ([`tracker::lqr`], docs/tracker.md) and the LQR on the
//!   attitude-loop model ([`tracker::attitude_lqr`]), implementing
//!   [`tracker::TrackerController`], with their own Riccati solver ([`riccati`]: ZOH
//!   discretisation, DARE and CARE by structure-preserving doubling).

pub mod autopilot;
pub mod checkpoint;
pub mod checksum;
pub mod fast_mlp;
pub mod network;
pub mod normalization;
pub mod pretrained;
pub mod replanner;
pub mod riccati;
pub mod task_envs;
pub mod tracker;

pub use autopilot::{Autopilot, AutopilotError, AutopilotStep, PlanStatus};
pub use checkpoint::{Checkpoint, CheckpointError, CheckpointMeta, PolicyRole, ResidualBase};
pub use network::{ActionDistribution, NetworkConfig};
pub use normalization::RunningMeanStd;

pub use fast_mlp::{FastPolicy, PolicyError};
pub use replanner::{
    Ceiling, Heuristic, Horizon, HorizonError, HorizonPolicy, HorizonPolicyError, HorizonReplanner,
    HorizonReplannerError, HorizonSettings, Oracle, OracleConfig, OracleObjective, PolicySearch,
    Replanner, ReplannerError, SearchSettings, SmoothHeuristic,
};
pub use tracker::{
    ControllerError, ControllerInput, FlatnessConfig, FlatnessController, Tracker,
    TrackerController, TrackerError,
};

// The world types an embedder passes to and gets from `Replanner` and `Tracker`, so that one
// dependency line is enough.
pub use knotfly_envs::bspline::{BSpline, Point, Trajectory};
pub use knotfly_envs::forest::Obstacle;
pub use knotfly_envs::replanner::ReplanOutcome;
pub use knotfly_envs::tracker::{RigidBodyState, TrackerTrajectory};
pub use nalgebra::Vector3;
