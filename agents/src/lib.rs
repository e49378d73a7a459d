//! # knotfly-agents — how it learns
//!
//! PPO with the clipped objective (thesis eq. 3.36) in Burn, CleanRL's `ppo_continuous_action`
//! detail for detail (and CleanRL's `ppo` for discrete actions): [`ppo`] is the algorithm,
//! readable top to bottom; [`network`] the Burn actor-critic, [`activation`] its tanh (one fused Burn operation on the CPU, its exponentials from [`exponential`]), and [`distribution`] its Gaussian
//! and categorical log-probabilities and entropies; [`policy`] a trained network acting on Burn's
//! path (the reference for the fast path serving runs); [`sampling`] drawing actions;
//! [`rollout`] the storage and GAE; [`grad_clip`] the global gradient-norm clip; [`adam`] Burn's Adam in one pass per parameter; [`normalize`]
//! reward scaling; [`config`] the hyper-parameters; [`device`] the CPU or GPU it runs on; [`resume`] the training state a checkpoint keeps for an
//! exact resume.

pub mod activation;
pub mod adam;
pub mod config;
pub mod device;
pub mod distribution;
pub mod exponential;
pub mod grad_clip;
pub mod network;
pub mod normalize;
pub mod policy;
pub mod ppo;
pub mod resume;
pub mod rollout;
pub mod sampling;

pub use config::{ConfigError, PpoConfig};
pub use device::{ComputeDevice, DeviceError};
pub use network::ActorCritic;
pub use policy::{Policy, inference_device};
pub use ppo::{ImitationSettings, Ppo, PpoError, UpdateReport, WarmStartError};
