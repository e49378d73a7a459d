//! # knotfly-policies — what acts
//!
//! The policies that choose actions in knotfly's worlds: the actor-critic network of SPEC §7
//! ([`network`], a Burn module used for training and inference), the checkpoint format of SPEC §9
//! ([`checkpoint`]), observation normalisation ([`normalization`]), a loaded policy that acts
//! ([`policy`]), the replanner's non-learned baselines ([`replanner::Heuristic`],
//! [`replanner::Oracle`], SPEC §5), which implement [`knotfly_envs::replanner::Relocator`] so
//! the closed-loop flight and `eval` swap them freely, and the tracker's flatness-based LQR and
//! LQI ([`tracker`], SPEC §6) behind the [`tracker::TrackerController`] interface, with their
//! own Riccati solver ([`riccati`]: ZOH discretisation, DARE and CARE by structure-preserving
//! doubling).

pub mod checkpoint;
pub mod fast_mlp;
pub mod network;
pub mod normalization;
pub mod policy;
pub mod pretrained;
pub mod replanner;
pub mod riccati;
pub mod tracker;

pub use checkpoint::{Checkpoint, CheckpointError, CheckpointMeta};
pub use network::{ActorCritic, NetworkConfig};
pub use normalization::RunningMeanStd;
pub use policy::{Policy, PolicyError};

pub use fast_mlp::FastPolicy;
pub use replanner::{Heuristic, Oracle, OracleConfig, Replanner, ReplannerError};
pub use tracker::{
    ControllerError, ControllerInput, FlatnessConfig, FlatnessController, Tracker,
    TrackerController, TrackerError,
};
