//! The actor-critic network's shape as a checkpoint records it (`policy.json`'s `network`): the
//! layer widths, the action distribution and the Gaussian's log σ bounds. The network itself —
//! the Burn module PPO trains — lives on the training side (`knotfly_agents::network`); serving
//! runs its actor through the fast path ([`crate::fast_mlp`]) and needs only this.
//!
//! The policy is the diagonal Gaussian π(a|s) = N(μ(s), diag σ²) of thesis §3.4 (PPO, 3.36) for a
//! box action space, the categorical softmax(ℓ(s)) for a discrete one ([`ActionDistribution`]).

use serde::{Deserialize, Serialize};

/// The distribution the actor's outputs parameterise.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionDistribution {
    /// N(μ, diag σ²): `action_dim` means and a `log_std` parameter (box action spaces).
    #[default]
    Gaussian,
    /// softmax of `action_dim` logits, one per choice (discrete action spaces); no `log_std`.
    Categorical,
    /// Generalized state-dependent exploration (gSDE; Raffin et al. 2022, Stable-Baselines3's
    /// `use_sde`): N(μ(s), diag σ(s)²) with σⱼ(s)² = Σₖ zₖ(s)² σₖⱼ² + ε, z(s) the actor's last
    /// hidden features; `log_std` is `[latent_dim, action_dim]` (box action spaces). Served as
    /// the Gaussian is: the deterministic action is μ(s).
    #[serde(rename = "gsde")]
    StateDependent,
}

impl ActionDistribution {
    pub fn is_gaussian(&self) -> bool {
        *self == Self::Gaussian
    }
}

/// The shape of an actor-critic network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    pub observation_dim: usize,
    /// The actor's outputs: the Gaussian's means, or the categorical's logits (one per choice).
    pub action_dim: usize,
    /// Hidden layer widths, shared by actor and critic (CleanRL: [64, 64]).
    pub hidden: Vec<usize>,
    /// The Gaussian's log σ: initial value and clamp (written, unused, for a categorical one).
    pub log_std_init: f32,
    pub log_std_min: f32,
    pub log_std_max: f32,
    /// Absent in `policy.json` for the Gaussian (format 1's only distribution).
    #[serde(default, skip_serializing_if = "ActionDistribution::is_gaussian")]
    pub distribution: ActionDistribution,
}

impl NetworkConfig {
    /// CleanRL's network for the given dimensions.
    pub fn cleanrl(observation_dim: usize, action_dim: usize) -> Self {
        Self {
            observation_dim,
            action_dim,
            hidden: vec![64, 64],
            log_std_init: 0.0,
            log_std_min: -5.0,
            log_std_max: 2.0,
            distribution: ActionDistribution::Gaussian,
        }
    }

    /// CleanRL's discrete-action network (`ppo.py`): the same MLPs, `n` logits, no σ.
    pub fn categorical(observation_dim: usize, n: usize) -> Self {
        Self {
            distribution: ActionDistribution::Categorical,
            ..Self::cleanrl(observation_dim, n)
        }
    }

    /// Whether the actor's outputs are a categorical's logits.
    pub fn is_categorical(&self) -> bool {
        self.distribution == ActionDistribution::Categorical
    }

    /// The features gSDE's noise is drawn from: the actor's last hidden layer (the observation
    /// when there is none).
    pub fn latent_dim(&self) -> usize {
        self.hidden.last().copied().unwrap_or(self.observation_dim)
    }

    /// The shape of the `log_std` parameter: `[action_dim]` for the Gaussian, `[latent_dim,
    /// action_dim]` for gSDE, none for the categorical.
    pub fn log_std_shape(&self) -> Option<Vec<usize>> {
        match self.distribution {
            ActionDistribution::Gaussian => Some(vec![self.action_dim]),
            ActionDistribution::StateDependent => Some(vec![self.latent_dim(), self.action_dim]),
            ActionDistribution::Categorical => None,
        }
    }

    /// Checks the sizes and bounds.
    pub fn validate(&self) -> Result<(), NetworkError> {
        let bad =
            |field: &'static str, message: String| Err(NetworkError::Config { field, message });
        if self.observation_dim == 0 {
            return bad("observation_dim", "must be at least 1".into());
        }
        if self.action_dim == 0 {
            return bad("action_dim", "must be at least 1".into());
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                format!(
                    "{:?}: need at least one layer, none of width 0",
                    self.hidden
                ),
            );
        }
        let finite = [self.log_std_init, self.log_std_min, self.log_std_max]
            .iter()
            .all(|x| x.is_finite());
        if !finite || self.log_std_min > self.log_std_max {
            return bad(
                "log_std_min/log_std_max",
                format!(
                    "[{}, {}] is not a finite interval",
                    self.log_std_min, self.log_std_max
                ),
            );
        }
        Ok(())
    }

    /// The layer sizes of the actor (`value = false`) or the critic, input first.
    pub fn layer_sizes(&self, value: bool) -> Vec<usize> {
        let out = if value { 1 } else { self.action_dim };
        std::iter::once(self.observation_dim)
            .chain(self.hidden.iter().copied())
            .chain(std::iter::once(out))
            .collect()
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        let mlp = |sizes: Vec<usize>| sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum::<usize>();
        let log_std = self
            .log_std_shape()
            .map_or(0, |shape| shape.iter().product());
        mlp(self.layer_sizes(false)) + mlp(self.layer_sizes(true)) + log_std
    }
}

/// An invalid network configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkError {
    #[error("network config field `{field}`: {message}")]
    Config {
        field: &'static str,
        message: String,
    },
}
