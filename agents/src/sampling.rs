//! The policy's distribution in PPO: how a rollout draws actions from the actor's outputs, and how
//! an update scores the stored actions again (log-probability and entropy, differentiable).
//!
//! * **Gaussian** (box action spaces; CleanRL `ppo_continuous_action.py`): a = μ + σ·z with
//!   z ~ N(0, 1) drawn per component, stored unclipped; entropy Σᵢ log σᵢ + ½(1 + ln 2π).
//! * **gSDE** (box action spaces with `use_sde`; Stable-Baselines3's `use_sde`): a = μ + z·Eᵢ
//!   with z the actor's last hidden features and Eᵢ a `[latent_dim, action_dim]` matrix of
//!   N(0, σ²) entries for environment i, drawn at the rollout's first step and every
//!   `sde_sample_freq` steps after (SB3's `reset_noise`), in environment order; its
//!   log-probability and entropy are those of N(μ, σ(s)²) ([`crate::distribution::sde_std`]).
//! * **Categorical** (discrete action spaces; CleanRL `ppo.py`, `Categorical(logits=…)`): the
//!   index is drawn by inverting the CDF of softmax(ℓ) at one u ~ U[0, 1) per environment, and
//!   stored as an `f32`; the entropy term is the minibatch mean of −Σₖ πₖ log πₖ.
//!
//! Both draw from the update's generator in environment order, so the actions do not depend on
//! the thread count. The log-probabilities a rollout stores and the ones an update recomputes are
//! the same Burn functions ([`crate::distribution`]), so the first minibatch's ratio
//! is exactly 1.

use crate::distribution::{
    categorical_entropy, categorical_log_prob, gaussian_entropy, gaussian_entropy_per_row,
    gaussian_log_prob, gaussian_log_prob_per_row, one_hot, sde_std,
};
use crate::network::ActorCritic;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// Draws a rollout's actions from a frozen policy.
pub enum Sampler {
    Gaussian {
        /// σ per action component.
        std: Vec<f32>,
        /// Clamped log σ (boxed: a tensor handle is large beside the empty categorical variant).
        log_std: Box<Tensor<1>>,
    },
    StateDependent(Box<SdeNoise>),
    Categorical,
}

/// gSDE's exploration matrices for one rollout.
pub struct SdeNoise {
    /// σ of each matrix entry, `[latent_dim, action_dim]` row-major (clamped log σ, exp).
    std: Vec<f32>,
    /// Clamped log σ, `[latent_dim, action_dim]`.
    log_std: Tensor<2>,
    /// Steps between two draws (≥ 1).
    sample_freq: usize,
    /// One `[latent_dim, action_dim]` matrix per environment, row-major, drawn at step 0 and
    /// every `sample_freq` steps.
    matrices: Vec<f32>,
}

impl SdeNoise {
    /// New matrices for `rows` environments, in environment order, entry by entry.
    fn draw(&mut self, rows: usize, rng: &mut StdRng) {
        self.matrices = (0..rows * self.std.len())
            .map(|k| {
                let z: f32 = StandardNormal.sample(rng);
                self.std[k % self.std.len()] * z
            })
            .collect();
    }
}

/// gSDE's actions a = μ + z·Eᵢ for each row i of `means` (`width` per row) and `features`
/// (`latent_dim` per row), with `matrices` one row-major `[latent_dim, width]` matrix per row
/// (SB3's `get_noise`: `bmm(latent_sde, exploration_matrices)`).
pub fn sde_actions(means: &[f32], features: &[f32], matrices: &[f32], width: usize) -> Vec<f32> {
    let width = width.max(1);
    let rows = means.len() / width;
    let latent = features.len() / rows.max(1);
    let mut actions = means.to_vec();
    for (i, row) in actions.chunks_exact_mut(width).enumerate() {
        let z = &features[i * latent..(i + 1) * latent];
        let matrix = &matrices[i * latent * width..(i + 1) * latent * width];
        for (k, &zk) in z.iter().enumerate() {
            for (j, a) in row.iter_mut().enumerate() {
                *a += zk * matrix[k * width + j];
            }
        }
    }
    actions
}

impl Sampler {
    /// The sampler of `policy`'s distribution (σ read once per rollout); gSDE's matrices are
    /// redrawn every `sde_sample_freq` steps.
    pub fn new(policy: &ActorCritic, sde_sample_freq: u64) -> Self {
        if let Some(log_std) = policy.clamped_sde_log_std() {
            let std = to_vec(log_std.clone().exp());
            return Self::StateDependent(Box::new(SdeNoise {
                std,
                log_std,
                sample_freq: sde_sample_freq.max(1) as usize,
                matrices: Vec::new(),
            }));
        }
        match policy.clamped_log_std() {
            Some(log_std) => {
                let std = log_std
                    .clone()
                    .exp()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap_or_default();
                Self::Gaussian {
                    std,
                    log_std: Box::new(log_std),
                }
            }
            None => Self::Categorical,
        }
    }

    /// Actions (row-major, `action_dim` per row: the box's dimension, or 1 index) and their
    /// log-probabilities for the actor's outputs `head` (`[rows, outputs]`: means or logits) and
    /// last hidden `features` (gSDE's), at step `step` of the rollout.
    pub fn sample(
        &mut self,
        features: Tensor<2>,
        head: Tensor<2>,
        step: usize,
        rng: &mut StdRng,
        device: &Device,
    ) -> (Vec<f32>, Vec<f32>) {
        let [rows, width] = head.dims();
        let outputs = to_vec(head.clone());
        match self {
            Self::StateDependent(noise) => {
                // Step 0 of every rollout draws (a fresh sampler holds no matrices).
                if step.is_multiple_of(noise.sample_freq) {
                    noise.draw(rows, rng);
                }
                let features_now = to_vec(features.clone());
                let actions = sde_actions(&outputs, &features_now, &noise.matrices, width);
                let action_tensor =
                    Tensor::<2>::from_data(TensorData::new(actions.clone(), [rows, width]), device);
                let std = sde_std(features, noise.log_std.clone());
                let log_probs = to_vec(gaussian_log_prob_per_row(action_tensor, head, std));
                (actions, log_probs)
            }
            Self::Gaussian { std, log_std } => {
                let actions: Vec<f32> = outputs
                    .iter()
                    .enumerate()
                    .map(|(k, &m)| {
                        let noise: f32 = StandardNormal.sample(rng);
                        m + std[k % width] * noise
                    })
                    .collect();
                let action_tensor =
                    Tensor::<2>::from_data(TensorData::new(actions.clone(), [rows, width]), device);
                let log_probs = to_vec(gaussian_log_prob(action_tensor, head, (**log_std).clone()));
                (actions, log_probs)
            }
            Self::Categorical => {
                let actions: Vec<f32> = outputs
                    .chunks_exact(width.max(1))
                    .map(|logits| inverse_cdf(logits, rng.random::<f64>()) as f32)
                    .collect();
                let mask = one_hot(&actions, width, device);
                (actions, to_vec(categorical_log_prob(head, mask)))
            }
        }
    }
}

/// The index k of softmax(`logits`) with CDF(k − 1) ≤ u < CDF(k), in f64 (the last index with
/// a positive probability when rounding leaves u above the total).
pub fn inverse_cdf(logits: &[f32], u: f64) -> usize {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let weights: Vec<f64> = logits
        .iter()
        .map(|&l| (f64::from(l) - f64::from(max)).exp())
        .collect();
    let target = u * weights.iter().sum::<f64>();
    let mut cumulative = 0.0;
    let mut last_positive = 0;
    for (k, &w) in weights.iter().enumerate() {
        if w > 0.0 {
            last_positive = k;
        }
        cumulative += w;
        if target < cumulative {
            return k;
        }
    }
    last_positive
}

/// An update's view of the policy on a minibatch: the stored actions' new log-probabilities,
/// and what the entropy term needs.
pub struct Scored {
    pub log_probs: Tensor<1>,
    entropy_of: EntropyOf,
}

enum EntropyOf {
    Gaussian(Tensor<1>),
    /// gSDE's σ(s), `[rows, action_dim]`.
    StateDependent(Tensor<2>),
    Categorical(Tensor<2>),
}

impl Scored {
    /// log π(a|s) of the minibatch's `actions` (`rows × action_dim`, as the rollout stored them)
    /// under `model` (on the autodiff device).
    pub fn new(
        model: &ActorCritic,
        observations: Tensor<2>,
        actions: Vec<f32>,
        device: &Device,
    ) -> Self {
        let rows = observations.dims()[0];
        if let Some(log_std) = model.clamped_sde_log_std() {
            let width = actions.len() / rows.max(1);
            let actions = Tensor::<2>::from_data(TensorData::new(actions, [rows, width]), device);
            let (features, mean) = model.features_and_mean(observations);
            let std = sde_std(features, log_std);
            return Self {
                log_probs: gaussian_log_prob_per_row(actions, mean, std.clone()),
                entropy_of: EntropyOf::StateDependent(std),
            };
        }
        match model.clamped_log_std() {
            Some(log_std) => {
                let width = actions.len() / rows.max(1);
                let actions =
                    Tensor::<2>::from_data(TensorData::new(actions, [rows, width]), device);
                let log_probs =
                    gaussian_log_prob(actions, model.mean(observations), log_std.clone());
                Self {
                    log_probs,
                    entropy_of: EntropyOf::Gaussian(log_std),
                }
            }
            None => {
                let logits = model.logits(observations);
                let n = logits.dims()[1];
                let mask = one_hot(&actions, n, device);
                Self {
                    log_probs: categorical_log_prob(logits.clone(), mask),
                    entropy_of: EntropyOf::Categorical(logits),
                }
            }
        }
    }

    /// The entropy term (one element): the Gaussian's (state-independent), or the mean of
    /// gSDE's or the categorical's over the minibatch.
    pub fn entropy(self) -> Tensor<1> {
        match self.entropy_of {
            EntropyOf::Gaussian(log_std) => gaussian_entropy(log_std),
            EntropyOf::StateDependent(std) => gaussian_entropy_per_row(std).mean(),
            EntropyOf::Categorical(logits) => categorical_entropy(logits).mean(),
        }
    }
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}
