//! # knotfly-policies — what acts
//!
//! The policies that choose actions in knotfly's worlds. Today: the replanner's non-learned
//! baselines ([`replanner::Heuristic`], [`replanner::Oracle`], SPEC §5), which implement
//! [`knotfly_envs::replanner::Relocator`] so the closed-loop flight and `eval` swap them freely.
//! The trained actor-critic network, checkpoints and the embedding API arrive with the PPO and
//! serving issues.

pub mod replanner;

pub use replanner::{Heuristic, Oracle, OracleConfig};
