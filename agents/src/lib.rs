//! # knotfly-agents — how it learns
//!
//! PPO with the clipped objective (thesis eq. 3.36) in Burn, CleanRL's `ppo_continuous_action`
//! detail for detail (and CleanRL's `ppo` for discrete actions): [`ppo`] is the algorithm,
//! readable top to bottom; [`sampling`] the Gaussian and categorical action distributions;
//! [`rollout`] the storage and GAE; [`grad_clip`] the global gradient-norm clip; [`normalize`]
//! reward scaling; [`config`] the hyper-parameters; [`resume`] the training state a checkpoint keeps for an
//! exact resume.

pub mod config;
pub mod grad_clip;
pub mod normalize;
pub mod ppo;
pub mod resume;
pub mod rollout;
pub mod sampling;

pub use config::{ConfigError, PpoConfig};
pub use ppo::{Ppo, PpoError, UpdateReport};
