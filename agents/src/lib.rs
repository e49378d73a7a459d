//! # knotfly-agents — how it learns
//!
//! Placeholder: PPO (clipped objective, GAE, running normalisation, global grad-norm clipping,
//! SPEC §7) arrives with the PPO issue. The crate exists now so the workspace has its final
//! shape and the dependency direction envs ← policies ← agents ← training is fixed.

pub use knotfly_envs as envs;
pub use knotfly_policies as policies;
