//! # knotfly-policies — what acts
//!
//! The policies that choose actions in knotfly's worlds: the actor-critic network of SPEC §7
//! ([`network`], a Burn module used for training and inference), the checkpoint format of SPEC §9
//! ([`checkpoint`]), observation normalisation ([`normalization`]), a loaded policy that acts
//! ([`policy`]), and the replanner's non-learned baselines ([`replanner::Heuristic`],
//! [`replanner::Oracle`], SPEC §5), which implement [`knotfly_envs::replanner::Relocator`] so
//! the closed-loop flight and `eval` swap them freely.

pub mod checkpoint;
pub mod network;
pub mod normalization;
pub mod policy;
pub mod replanner;

pub use checkpoint::{Checkpoint, CheckpointError, CheckpointMeta};
pub use network::{ActorCritic, NetworkConfig};
pub use normalization::RunningMeanStd;
pub use policy::{Policy, PolicyError};

pub use replanner::{Heuristic, Oracle, OracleConfig};
