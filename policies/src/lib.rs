//! # knotfly-policies — what acts
//!
//! The policies that choose actions in knotfly's worlds. Today: the replanner's non-learned
//! baselines ([`replanner::Heuristic`], [`replanner::Oracle`], SPEC §5), which implement
//! [`knotfly_envs::replanner::Relocator`] so the closed-loop flight and `eval` swap them freely;
//! the tracker's flatness-based LQR and LQI ([`tracker`], SPEC §6) behind the
//! [`tracker::TrackerController`] interface a trained policy will share, with their own Riccati
//! solver ([`riccati`]: ZOH discretisation, DARE and CARE by structure-preserving doubling).
//! The trained actor-critic network, checkpoints and the embedding API arrive with the PPO and
//! serving issues.

pub mod replanner;
pub mod riccati;
pub mod tracker;

pub use replanner::{Heuristic, Oracle, OracleConfig};
pub use tracker::{
    ControllerError, ControllerInput, FlatnessConfig, FlatnessController, TrackerController,
};
