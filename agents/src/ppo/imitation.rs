//! Behaviour cloning, the supervised step of DAgger (Ross, Gordon & Bagnell 2011): the policy's
//! mean action μ(s) is fitted to a teacher's actions on recorded observations, by mean squared
//! error with the PPO learner's own network, normalisation and Adam. A policy warm-started this
//! way is a checkpoint like any other ([`Ppo::checkpoint`]), and PPO can fine-tune from it
//! ([`Ppo::warm_start`]).

use super::{Ppo, PpoError};
use crate::config::ConfigError;
use crate::grad_clip::clip_global_norm;
use crate::network::ActorCritic;
use burn::optim::GradientsParams;
use burn::tensor::{Tensor, TensorData};
use knotfly_envs::Env;
use knotfly_policies::Checkpoint;
use knotfly_policies::network::NetworkConfig;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;

/// How [`Ppo::imitate`] fits.
#[derive(Debug, Clone, PartialEq)]
pub struct ImitationSettings {
    /// Passes over the data.
    pub epochs: usize,
    /// Samples per Adam step.
    pub minibatch: usize,
    pub learning_rate: f64,
    /// The seed of the minibatch order.
    pub seed: u64,
}

impl<E: Env> Ppo<E> {
    /// Adds `observations` (rows of the environment's raw observations) to the running
    /// statistics the policy normalises with (a no-op when normalisation is off).
    pub fn update_observation_statistics(&mut self, observations: &[f32]) {
        if self.config.normalize_observations {
            self.observation_stats.update(observations);
        }
    }

    /// Fits the policy's mean action to `targets` (n rows of actions) on `observations` (n rows
    /// of raw observations, normalised with the current statistics) by mean squared error:
    /// `epochs` passes over shuffled minibatches, each an Adam step after the global gradient
    /// clip of `max_grad_norm`. The value head is not trained. Returns the mean loss of the last
    /// pass.
    pub fn imitate(
        &mut self,
        observations: &[f32],
        targets: &[f32],
        settings: &ImitationSettings,
    ) -> Result<f64, PpoError> {
        let spec = self.envs.spec().clone();
        let (d, a) = (spec.observation_dim, spec.action_dim());
        let n = observations.len() / d.max(1);
        if observations.len() != n * d || targets.len() != n * a || n == 0 {
            return Err(ConfigError {
                field: "imitation",
                message: format!(
                    "{} observation and {} target numbers do not make whole rows of {d} and {a}",
                    observations.len(),
                    targets.len()
                ),
            }
            .into());
        }
        if settings.epochs == 0 || settings.minibatch == 0 {
            return Err(ConfigError {
                field: "imitation",
                message: "epochs and minibatch must be at least 1".into(),
            }
            .into());
        }
        super::check_finite("imitation observation", observations, self.global_step)?;
        super::check_finite("imitation target", targets, self.global_step)?;
        let mut normalized = observations.to_vec();
        self.observation_stats.normalize_batch(&mut normalized);
        let mut rng = StdRng::seed_from_u64(settings.seed);
        let mut order: Vec<usize> = (0..n).collect();
        let mut last = 0.0;
        for _ in 0..settings.epochs {
            order.shuffle(&mut rng);
            let (mut sum, mut batches) = (0.0, 0.0);
            for indices in order.chunks(settings.minibatch) {
                sum +=
                    self.imitation_step(indices, &normalized, targets, settings.learning_rate)?;
                batches += 1.0;
            }
            last = sum / batches;
        }
        Ok(last)
    }

    /// One Adam step of ½‖μ(s) − a*‖² averaged over the minibatch `indices`.
    fn imitation_step(
        &mut self,
        indices: &[usize],
        observations: &[f32],
        targets: &[f32],
        learning_rate: f64,
    ) -> Result<f64, PpoError> {
        let spec = self.envs.spec();
        let (m, d, a) = (indices.len(), spec.observation_dim, spec.action_dim());
        let rows = |src: &[f32], width: usize| -> Vec<f32> {
            indices
                .iter()
                .flat_map(|&k| src[k * width..(k + 1) * width].iter().copied())
                .collect()
        };
        let dev = &self.device;
        let x = Tensor::<2>::from_data(TensorData::new(rows(observations, d), [m, d]), dev);
        let y = Tensor::<2>::from_data(TensorData::new(rows(targets, a), [m, a]), dev);
        let model = &self.model;
        let loss = (model.mean(x) - y)
            .square()
            .sum_dim(1)
            .mean()
            .mul_scalar(0.5);
        let loss_value = loss.clone().into_scalar::<f32>();
        let mut grads = GradientsParams::from_grads(loss.backward(), model);
        let grad_norm = clip_global_norm(model, &mut grads, self.config.max_grad_norm);
        if !(grad_norm.is_finite() && loss_value.is_finite()) {
            return Err(PpoError::NonFinite(format!(
                "imitation loss {loss_value} or gradient norm {grad_norm} (minibatch of {m})"
            )));
        }
        let model = self.model.clone();
        self.model = self.optimizer.step(learning_rate, model, grads);
        Ok(f64::from(loss_value))
    }
}

/// Why [`Ppo::warm_start`] refused a policy.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the policy to start from does not fit this learner: {0}")]
pub struct WarmStartError(String);

impl<E: Env> Ppo<E> {
    /// Starts from `checkpoint`'s policy (a distilled student, say): its actor and its
    /// observation statistics replace this learner's, which keeps its own fresh critic, its
    /// log σ (`log_std_init`: fine-tuning usually explores less than a fresh run) and its fresh
    /// Adam state. The statistics stay frozen from then on (`normalize_observations` is turned
    /// off): updated with PPO's noisier rollouts they moved every input the actor was fitted on
    /// (docs/experiments.md, the direct tracker's fine-tuning). Only before the first update;
    /// the checkpoint's observation and action sizes, hidden widths and distribution must be
    /// this learner's.
    pub fn warm_start(&mut self, checkpoint: &Checkpoint) -> Result<(), WarmStartError> {
        if self.updates > 0 {
            return Err(WarmStartError(format!(
                "the learner has made {} updates already",
                self.updates
            )));
        }
        let ours = super::network_config(&self.config, self.envs.spec());
        let theirs = &checkpoint.meta.network;
        let shape = |n: &NetworkConfig| {
            (
                n.observation_dim,
                n.action_dim,
                n.hidden.clone(),
                n.distribution,
            )
        };
        if shape(&ours) != shape(theirs) {
            return Err(WarmStartError(format!(
                "its network is {:?}, this learner's {:?} (observation, action, hidden, distribution)",
                shape(theirs),
                shape(&ours)
            )));
        }
        if checkpoint.meta.observation_normalization.dim() != self.observation_stats.dim() {
            return Err(WarmStartError(
                "its observation statistics have another size".into(),
            ));
        }
        let actor = ActorCritic::from_checkpoint(checkpoint, &self.device).actor;
        let model = self.model.clone();
        let log_std = model.log_std_parts();
        self.model = ActorCritic::from_parts(&ours, actor, model.critic, log_std);
        self.observation_stats = checkpoint.meta.observation_normalization.clone();
        // Frozen: PPO's rollouts, noisier than the flights the policy was fitted on, would move
        // the normalisation of every input under it.
        self.config.normalize_observations = false;
        Ok(())
    }
}
