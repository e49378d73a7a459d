//! # knotfly
//!
//! A pure-Rust deep reinforcement learning framework for agile quadrotor flight, after
//! Hasanzade's thesis (ITU 2021): B-spline trajectory replanning in unknown forests (chapter 3)
//! and trajectory tracking (chapter 4). This crate re-exports the workspace:
//!
//! * [`envs`] — the worlds: B-splines, differential flatness, the forest crossing and the
//!   replanner task, the Crazyflie tracker task, Pendulum-v1, the `Env` trait and the rayon
//!   vector environment;
//! * [`policies`] — what acts, with no Burn on the serving path: the `Replanner` and `Tracker`
//!   embedding API, the shipped policies, checkpoints, the fast f32 inference path, and the
//!   classical baselines (push-away, smooth push, oracle; LQR, LQI, attitude-model LQR);
//! * `agents` (the `training` feature) — how it learns: PPO with the clipped objective (Burn),
//!   the actor-critic network, rollout storage and GAE, running normalisation, save and exact
//!   resume. Without the feature nothing of Burn is compiled: `knotfly = "…"` serves,
//!   `knotfly = { version = "…", features = ["training"] }` also trains.
//!
//! The `train` and `eval` binaries live in `knotfly-training`; research programs in
//! `knotfly-experiments`.

#[cfg(feature = "training")]
pub use knotfly_agents as agents;
pub use knotfly_envs as envs;
pub use knotfly_policies as policies;
