//! Reward scaling (Gymnasium's `NormalizeReward`, optional, docs/training.md, "PPO"): rewards are divided by
//! the running standard deviation of the discounted return and clipped, which keeps the value
//! targets of a task with large rewards (Pendulum's −16 per step) near unit scale. The
//! statistics are training state only; inference never sees rewards.

use knotfly_policies::RunningMeanStd;
use serde::{Deserialize, Serialize};

/// Per-environment discounted returns and their running variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    pub gamma: f64,
    pub clip: f64,
    /// Discounted return of each environment's current episode.
    pub returns: Vec<f64>,
    pub stats: RunningMeanStd,
}

impl RewardScaler {
    pub fn new(num_envs: usize, gamma: f64, clip: f64) -> Self {
        Self {
            gamma,
            clip,
            returns: vec![0.0; num_envs],
            stats: RunningMeanStd::new(1, f64::MAX),
        }
    }

    /// Scales one step's rewards (one per environment) in place; `ended[i]` restarts env i's
    /// discounted return after this step.
    pub fn scale(&mut self, rewards: &mut [f64], ended: &[bool]) {
        let batch: Vec<f32> = rewards
            .iter()
            .zip(&mut self.returns)
            .map(|(r, g)| {
                *g = *g * self.gamma + r;
                *g as f32
            })
            .collect();
        self.stats.update(&batch);
        let std = (self.stats.var[0] + 1e-8).sqrt();
        for ((r, g), &end) in rewards.iter_mut().zip(&mut self.returns).zip(ended) {
            *r = (*r / std).clamp(-self.clip, self.clip);
            if end {
                *g = 0.0;
            }
        }
    }
}
