//! PPO hyper-parameters (docs/training.md, "PPO"), a serde struct read from TOML with command-line overrides.
//! [`PpoConfig::default`] is CleanRL `ppo_continuous_action`'s; each task's tuned defaults live
//! with the task in the training crate.

use serde::{Deserialize, Serialize};

/// Every PPO hyper-parameter, in CleanRL's names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Environment steps to train for (summed over all environments).
    pub total_steps: u64,
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per environment per rollout; batch = num_envs × num_steps.
    pub num_steps: usize,
    /// Minibatches per epoch; minibatch = batch / num_minibatches.
    pub num_minibatches: usize,
    /// Passes over each batch.
    pub update_epochs: usize,
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0 over training.
    pub anneal_lr: bool,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Surrogate clipping ε (3.36).
    pub clip_coef: f64,
    /// Clip the value update by the same ε around the old value.
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value-loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm bound.
    pub max_grad_norm: f64,
    /// Stop an update's epochs early when the approximate KL exceeds this.
    pub target_kl: Option<f64>,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Running observation normalisation (statistics saved in every checkpoint): the statistics
    /// are updated as rollouts are collected. A warm-started learner ([`crate::Ppo::warm_start`])
    /// turns this off, so that the statistics of the policy it starts from stay as they are.
    pub normalize_observations: bool,
    /// Scale rewards by the running std of the discounted return (Gymnasium's NormalizeReward).
    pub normalize_rewards: bool,
    /// Clip normalised observations to ±this.
    pub observation_clip: f64,
    /// Clip scaled rewards to ±this.
    pub reward_clip: f64,
    /// Adam's ε.
    pub adam_eps: f64,
    /// Hidden layer widths of actor and critic.
    pub hidden: Vec<usize>,
    /// Initial log σ of the Gaussian policy.
    pub log_std_init: f32,
    /// Run seed: network initialisation, action noise, minibatch order, environments.
    pub seed: u64,
    /// Updates at the start of a run that train the value function alone (the policy and its
    /// σ stay as they are), so that a policy started from elsewhere ([`crate::Ppo::warm_start`])
    /// is not moved by the advantages of an untrained critic. 0, the default, for a fresh policy.
    #[serde(skip_serializing_if = "is_zero")]
    pub value_warmup_updates: u64,
    /// Generalized state-dependent exploration (gSDE, Stable-Baselines3's `use_sde`; box
    /// actions only): the noise is zₜ·Eᵢ, the actor's last hidden features times a matrix
    /// Eᵢ ~ N(0, σ²) per environment, redrawn every `sde_sample_freq` steps (docs/training.md,
    /// "PPO"). Off by default.
    #[serde(skip_serializing_if = "is_false")]
    pub use_sde: bool,
    /// With `use_sde`: the steps between two draws of the exploration matrices (≥ 1; a rollout
    /// starts with a fresh draw, so `num_steps` or more draws once per rollout, SB3's −1).
    #[serde(skip_serializing_if = "is_default_sde_sample_freq")]
    pub sde_sample_freq: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// The exploration matrices' default lifetime in steps (the RL Zoo's Pendulum setting).
pub const DEFAULT_SDE_SAMPLE_FREQ: u64 = 4;

fn is_default_sde_sample_freq(n: &u64) -> bool {
    *n == DEFAULT_SDE_SAMPLE_FREQ
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            total_steps: 1_000_000,
            num_envs: 1,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
            learning_rate: 3e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            norm_adv: true,
            normalize_observations: true,
            normalize_rewards: true,
            observation_clip: 10.0,
            reward_clip: 10.0,
            adam_eps: 1e-5,
            hidden: vec![64, 64],
            log_std_init: 0.0,
            seed: 1,
            value_warmup_updates: 0,
            use_sde: false,
            sde_sample_freq: DEFAULT_SDE_SAMPLE_FREQ,
        }
    }
}

/// A hyper-parameter out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("PPO config field `{field}`: {message}")]
pub struct ConfigError {
    pub field: &'static str,
    pub message: String,
}

/// The largest values a configuration may hold, the same from the command line and from a
/// config file (docs/cli.md, "Bad input"): past them a run is refused, naming the field and its
/// maximum, before any work. The memory they bound stays within a few GiB: a rollout of
/// [`MAX_BATCH`] samples of a 100-number observation takes about 0.5 GiB, and
/// [`MAX_HIDDEN_PARAMETERS`] weights with their gradients and Adam's moments about 0.3 GiB.
pub const MAX_ENVS: usize = 4096;
pub const MAX_ROLLOUT_STEPS: usize = 1 << 20;
/// Samples per update, num_envs × num_steps.
pub const MAX_BATCH: usize = 1 << 20;
pub const MAX_TOTAL_STEPS: u64 = 1_000_000_000_000;
pub const MAX_UPDATE_EPOCHS: usize = 1000;
pub const MAX_HIDDEN_LAYERS: usize = 16;
pub const MAX_HIDDEN_WIDTH: usize = 4096;
/// Σ wᵢ·wᵢ₊₁ over consecutive hidden layers.
pub const MAX_HIDDEN_PARAMETERS: usize = 1 << 24;

impl PpoConfig {
    /// Samples per update.
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    /// Samples per minibatch.
    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches.max(1)
    }

    /// Updates the run will make (at least one).
    pub fn num_updates(&self) -> u64 {
        (self.total_steps / self.batch_size().max(1) as u64).max(1)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |field, message: String| Err(ConfigError { field, message });
        let positive = [
            ("num_envs", self.num_envs),
            ("num_steps", self.num_steps),
            ("num_minibatches", self.num_minibatches),
            ("update_epochs", self.update_epochs),
        ];
        for (field, value) in positive {
            if value == 0 {
                return err(field, "must be at least 1".into());
            }
        }
        if self.total_steps == 0 {
            return err("total_steps", "must be at least 1".into());
        }
        let maxima = [
            ("num_envs", self.num_envs as u64, MAX_ENVS as u64),
            ("num_steps", self.num_steps as u64, MAX_ROLLOUT_STEPS as u64),
            (
                "update_epochs",
                self.update_epochs as u64,
                MAX_UPDATE_EPOCHS as u64,
            ),
            ("total_steps", self.total_steps, MAX_TOTAL_STEPS),
            ("hidden", self.hidden.len() as u64, MAX_HIDDEN_LAYERS as u64),
        ];
        for (field, value, max) in maxima {
            if value > max {
                return err(field, format!("{value} is above the maximum {max}"));
            }
        }
        if self.num_envs.saturating_mul(self.num_steps) > MAX_BATCH {
            let message = format!(
                "num_envs × num_steps = {} is above the maximum batch of {MAX_BATCH} samples",
                self.num_envs.saturating_mul(self.num_steps)
            );
            return err("num_steps", message);
        }
        if let Some(&w) = self.hidden.iter().find(|&&w| w > MAX_HIDDEN_WIDTH) {
            return err(
                "hidden",
                format!("a layer of width {w} is above the maximum {MAX_HIDDEN_WIDTH}"),
            );
        }
        let weights: usize = self.hidden.windows(2).map(|w| w[0] * w[1]).sum();
        if weights > MAX_HIDDEN_PARAMETERS {
            return err(
                "hidden",
                format!(
                    "{weights} weights between hidden layers are above the maximum {MAX_HIDDEN_PARAMETERS}"
                ),
            );
        }
        if self.num_minibatches > self.batch_size() {
            let message = format!(
                "{} exceeds the batch size {}",
                self.num_minibatches,
                self.batch_size()
            );
            return err("num_minibatches", message);
        }
        if !self.batch_size().is_multiple_of(self.num_minibatches) {
            let message = format!(
                "{} does not divide the batch size {} (num_envs × num_steps): {} samples of every update would be dropped",
                self.num_minibatches,
                self.batch_size(),
                self.batch_size() % self.num_minibatches
            );
            return err("num_minibatches", message);
        }
        let in_range = [
            ("learning_rate", self.learning_rate, 0.0, 1.0, false),
            ("gamma", self.gamma, 0.0, 1.0, true),
            ("gae_lambda", self.gae_lambda, 0.0, 1.0, true),
            ("clip_coef", self.clip_coef, 0.0, 10.0, false),
            ("ent_coef", self.ent_coef, 0.0, 10.0, true),
            ("vf_coef", self.vf_coef, 0.0, 100.0, true),
            ("max_grad_norm", self.max_grad_norm, 0.0, f64::MAX, false),
            (
                "observation_clip",
                self.observation_clip,
                0.0,
                f64::MAX,
                false,
            ),
            ("reward_clip", self.reward_clip, 0.0, f64::MAX, false),
            ("adam_eps", self.adam_eps, 0.0, 1.0, false),
        ];
        for (field, value, low, high, low_inclusive) in in_range {
            let above = if low_inclusive {
                value >= low
            } else {
                value > low
            };
            if !(value.is_finite() && above && value <= high) {
                let open = if low_inclusive { "[" } else { "(" };
                return err(field, format!("{value} is not in {open}{low}, {high}]"));
            }
        }
        if let Some(kl) = self.target_kl
            && !(kl.is_finite() && kl > 0.0)
        {
            return err("target_kl", format!("{kl} must be a positive number"));
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return err(
                "hidden",
                format!(
                    "{:?}: need at least one layer, none of width 0",
                    self.hidden
                ),
            );
        }
        if !self.log_std_init.is_finite() {
            return err("log_std_init", "must be finite".into());
        }
        if self.sde_sample_freq == 0 {
            return err(
                "sde_sample_freq",
                "0: the exploration matrices are redrawn every 1 or more steps".into(),
            );
        }
        if self.value_warmup_updates > self.num_updates() {
            return err(
                "value_warmup_updates",
                format!(
                    "{} is more than the run's {} updates",
                    self.value_warmup_updates,
                    self.num_updates()
                ),
            );
        }
        Ok(())
    }
}
