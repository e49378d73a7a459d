//! Rollout storage and generalised advantage estimation.
//!
//! Everything is stored time-major: sample (t, i) — step t of environment i — sits at index
//! `t·num_envs + i`, with observations and actions as rows of that index.

/// One rollout of `num_steps` steps of `num_envs` environments.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    pub num_steps: usize,
    pub num_envs: usize,
    pub observation_dim: usize,
    pub action_dim: usize,
    /// Normalised observations the policy saw.
    pub observations: Vec<f32>,
    /// Sampled actions, unclipped (the log-probabilities are of these).
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    /// Rewards as PPO learns from them: scaled, and for a truncated step plus γ·V(final obs).
    pub rewards: Vec<f32>,
    /// Whether step (t, i) ended its episode (terminated or truncated).
    pub episode_ended: Vec<bool>,
    pub values: Vec<f32>,
}

impl Rollout {
    pub fn new(
        num_steps: usize,
        num_envs: usize,
        observation_dim: usize,
        action_dim: usize,
    ) -> Self {
        let n = num_steps * num_envs;
        Self {
            num_steps,
            num_envs,
            observation_dim,
            action_dim,
            observations: vec![0.0; n * observation_dim],
            actions: vec![0.0; n * action_dim],
            log_probs: vec![0.0; n],
            rewards: vec![0.0; n],
            episode_ended: vec![false; n],
            values: vec![0.0; n],
        }
    }

    pub fn len(&self) -> usize {
        self.num_steps * self.num_envs
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// GAE(γ, λ) (Schulman et al. 2016), as CleanRL computes it, for time-major rewards, values and
/// episode ends; `next_values` are V(s_T) of the observations after the last step. Returns
/// (advantages, returns = advantages + values).
///
/// δₜ = rₜ + γ·V(sₜ₊₁)·(1 − endₜ) − V(sₜ),  Âₜ = δₜ + γλ·(1 − endₜ)·Âₜ₊₁.
///
/// A truncated step is an end here too: its bootstrap γ·V(final observation) is already in its
/// reward, because after an auto-reset sₜ₊₁ belongs to the next episode.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    episode_ended: &[bool],
    next_values: &[f32],
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let n = next_values.len();
    let t_max = rewards.len() / n.max(1);
    let mut advantages = vec![0.0f32; rewards.len()];
    let mut last = vec![0.0f64; n];
    for t in (0..t_max).rev() {
        for i in 0..n {
            let k = t * n + i;
            let next_value = if t + 1 == t_max {
                next_values[i]
            } else {
                values[k + n]
            };
            let continues = if episode_ended[k] { 0.0 } else { 1.0 };
            let delta = f64::from(rewards[k]) + gamma * f64::from(next_value) * continues
                - f64::from(values[k]);
            last[i] = delta + gamma * lambda * continues * last[i];
            advantages[k] = last[i] as f32;
        }
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}

/// 1 − Var(y − ŷ)/Var(y): how much of the returns' variance the value function explains
/// (NaN when the returns are constant, as in CleanRL).
pub fn explained_variance(predicted: &[f32], actual: &[f32]) -> f64 {
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64
    };
    let var_y = var(&mut actual.iter().map(|&x| f64::from(x)));
    if var_y == 0.0 {
        return f64::NAN;
    }
    let var_res = var(&mut actual
        .iter()
        .zip(predicted)
        .map(|(&y, &p)| f64::from(y) - f64::from(p)));
    1.0 - var_res / var_y
}
