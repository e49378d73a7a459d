//! # knotfly
//!
//! A pure-Rust deep reinforcement learning framework for agile quadrotor flight, after
//! Hasanzade's thesis (ITU 2021): B-spline trajectory replanning in unknown forests (chapter 3)
//! and trajectory tracking (chapter 4). This crate re-exports the workspace:
//!
//! * [`envs`] — the worlds (B-splines, flatness, forests, the replanner task, the `Env` trait),
//! * [`policies`] — what acts (replanner baselines; later the trained networks),
//! * [`agents`] — how it learns (PPO, with the PPO issue).
//!
//! The `train` and `eval` binaries live in `knotfly-training`.

pub use knotfly_agents as agents;
pub use knotfly_envs as envs;
pub use knotfly_policies as policies;
