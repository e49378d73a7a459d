//! Proximal Policy Optimisation with the clipped objective (Schulman et al. 2017; thesis §2.3,
//! eq. 3.36), following CleanRL's `ppo_continuous_action` detail for detail (and its `ppo` for
//! discrete actions: a categorical policy, [`crate::sampling`]). One call of
//! [`Ppo::update`] is one iteration, top to bottom:
//!
//! 1. **Learning rate**, annealed linearly from `learning_rate` towards 0.
//! 2. **Rollout**: `num_steps` steps of every environment. Observations are normalised by the
//!    running statistics (updated first); the policy runs batched on the training device without
//!    autodiff; actions are sampled from N(μ, σ²) (a discrete one as an index from softmax(ℓ)),
//!    stored unclipped with their log-probabilities, and clipped (an index: checked) by the
//!    vector env when applied. Rewards are scaled (optional) and a truncated episode's reward gets
//!    + γ·V(final observation).
//! 3. **GAE** over the rollout ([`crate::rollout::gae`]).
//! 4. **Epochs** over shuffled minibatches; per minibatch: advantage normalisation, the clipped
//!    surrogate and the entropy bonus, the clipped value loss (the two halves of the loss, side
//!    by side on two threads with the same bits as one backward pass: `ppo/losses.rs`), the *global*
//!    gradient-norm clip, an Adam step. Optional early stop when the approximate KL exceeds
//!    `target_kl`.
//! 5. **Statistics** CleanRL logs: losses, entropy, approximate KL (both estimators), clip
//!    fraction, explained variance, σ (Gaussian), and the episodes that finished.
//!
//! All Burn work must run inside one rayon pool's `install` (the training binary does this):
//! Burn hands every small op to rayon, and calls from outside the pool block on each.

mod imitation;
mod losses;

pub use imitation::{ImitationSettings, WarmStartError};

use crate::adam::FusedAdam;
use crate::config::{ConfigError, PpoConfig};
use crate::grad_clip::clip_global_norm;
use crate::network::ActorCritic;
use crate::normalize::RewardScaler;
use crate::resume::{
    OPTIMIZER_FILE, ResumeChecksums, ResumeError, TRAINER_FILE, TRAINER_FORMAT_VERSION,
    TrainerState,
};
use crate::rollout::{Rollout, explained_variance, gae};
use crate::sampling::Sampler;
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::{Device, Tensor, TensorData};
use knotfly_envs::{Env, EnvError, EpisodeStats, VecEnv};
use knotfly_policies::checksum::{Checksums, seal};
use knotfly_policies::network::{ActionDistribution, NetworkConfig, NetworkError};
use knotfly_policies::{Checkpoint, CheckpointMeta, RunningMeanStd};
use losses::Minibatch;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use std::path::Path;
use std::time::Instant;

/// Why training cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum PpoError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] knotfly_policies::CheckpointError),
    #[error("resume: {0}")]
    Resume(#[from] ResumeError),
    #[error(transparent)]
    WarmStart(#[from] WarmStartError),
    /// A NaN or infinity appeared; nothing was updated with it (the last checkpoint is good).
    #[error("non-finite value: {0}")]
    NonFinite(String),
}

/// What one update measured (CleanRL's logged quantities).
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateReport {
    /// Environment steps after this update.
    pub global_step: u64,
    /// 1-based index of this update.
    pub update: u64,
    pub learning_rate: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub explained_variance: f64,
    /// Mean σ of the policy after the update (NaN for a categorical policy: it has no σ).
    pub std: f64,
    /// Global gradient norm before clipping, averaged over minibatches.
    pub grad_norm: f64,
    /// Epochs run (fewer than `update_epochs` after a KL early stop).
    pub epochs: usize,
    /// max |ρ − 1| on the update's first minibatch, where the policy has not moved yet: 0 exactly
    /// when rollout and update compute log-probabilities identically.
    pub initial_ratio_error: f64,
    pub episodes: Vec<EpisodeStats>,
    pub rollout_seconds: f64,
    pub update_seconds: f64,
}

/// Running means of the per-minibatch statistics.
#[derive(Default)]
struct LossStats {
    n: f64,
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    old_approx_kl: f64,
    approx_kl: f64,
    clip_fraction: f64,
    grad_norm: f64,
}

/// A PPO learner over a vector of environments.
pub struct Ppo<E: Env> {
    config: PpoConfig,
    envs: VecEnv<E>,
    /// The network on the autodiff device.
    model: ActorCritic,
    optimizer: ModuleOptimizer,
    device: Device,
    observation_stats: RunningMeanStd,
    reward_scaler: Option<RewardScaler>,
    /// Action noise and minibatch order.
    rng: StdRng,
    rollout: Rollout,
    global_step: u64,
    updates: u64,
}

/// The CPU training device: the inference device (Burn's `flex` backend, or NdArray with the
/// `ndarray` feature) with autodiff ([`crate::device`] for the others).
pub fn training_device() -> Device {
    crate::policy::inference_device().autodiff()
}

impl<E: Env> Ppo<E> {
    /// A fresh learner on the CPU: `envs` (`config.num_envs` of them) are reset with seeds from
    /// `config.seed`, the network is initialised from it.
    pub fn new(config: PpoConfig, envs: Vec<E>) -> Result<Self, PpoError> {
        Self::new_on(training_device(), config, envs)
    }

    /// [`Ppo::new`] on `device`, an autodiff device
    /// ([`crate::device::ComputeDevice::training_device`]).
    pub fn new_on(device: Device, config: PpoConfig, envs: Vec<E>) -> Result<Self, PpoError> {
        config.validate()?;
        if envs.len() != config.num_envs {
            return Err(ConfigError {
                field: "num_envs",
                message: format!(
                    "{} environments given, config says {}",
                    envs.len(),
                    config.num_envs
                ),
            }
            .into());
        }
        device.seed(config.seed);
        let envs = VecEnv::new(envs, config.seed)?;
        let spec = envs.spec().clone();
        check_sde(&config, &spec)?;
        let network = network_config(&config, &spec);
        let model = ActorCritic::new(&network, config.seed, &device)?;
        let optimizer = FusedAdam::init(config.adam_eps as f32);
        let observation_stats = if config.normalize_observations {
            RunningMeanStd::new(spec.observation_dim, config.observation_clip)
        } else {
            RunningMeanStd::identity(spec.observation_dim)
        };
        let reward_scaler = config
            .normalize_rewards
            .then(|| RewardScaler::new(config.num_envs, config.gamma, config.reward_clip));
        let rollout = Rollout::new(
            config.num_steps,
            config.num_envs,
            spec.observation_dim,
            spec.action_dim(),
        );
        Ok(Self {
            rng: update_rng(config.seed, 0),
            config,
            envs,
            model,
            optimizer,
            device,
            observation_stats,
            reward_scaler,
            rollout,
            global_step: 0,
            updates: 0,
        })
    }

    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    pub fn updates_done(&self) -> u64 {
        self.updates
    }

    /// Changes the run's total steps (a resumed run may be extended; the learning-rate
    /// schedule follows the new total).
    pub fn set_total_steps(&mut self, total_steps: u64) {
        self.config.total_steps = total_steps.max(1);
    }

    /// Whether the configured number of steps has been trained.
    pub fn finished(&self) -> bool {
        self.updates >= self.config.num_updates()
    }

    /// The network on the autodiff device.
    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    pub fn observation_stats(&self) -> &RunningMeanStd {
        &self.observation_stats
    }

    pub fn envs(&self) -> &VecEnv<E> {
        &self.envs
    }

    /// The current policy as a checkpoint (its parameters and frozen statistics), of role
    /// [`knotfly_policies::PolicyRole::Direct`]: how the action is used is the task's to say
    /// (`CheckpointMeta::with_role`), not the learner's.
    pub fn checkpoint(&self, task: &str, preset: Option<&str>) -> Checkpoint {
        let spec = self.envs.spec().clone();
        let network = network_config(&self.config, &spec);
        Checkpoint {
            meta: CheckpointMeta {
                preset: preset.map(str::to_string),
                training: serde_json::to_value(&self.config).unwrap_or_default(),
                steps: self.global_step,
                seed: self.config.seed,
                git_commit: option_env!("KNOTFLY_GIT_COMMIT").map(str::to_string),
                ..CheckpointMeta::new(task, spec, network, self.observation_stats.clone())
            },
            tensors: self.model.named_tensors(),
        }
    }

    /// Writes `checkpoint` (this learner's [`Ppo::checkpoint`], its role set by the task) plus
    /// everything an exact resume needs ([`crate::resume`]) to `dir`, atomically. `run` is the
    /// caller's own state, handed back by [`Ppo::resume`].
    pub fn save(
        &self,
        dir: &Path,
        checkpoint: &Checkpoint,
        run: serde_json::Value,
    ) -> Result<(), PpoError> {
        let optimizer =
            self.optimizer
                .to_record()
                .into_bytes()
                .map_err(|e| ResumeError::Optimizer {
                    path: dir.join(OPTIMIZER_FILE),
                    message: format!("{e:?}"),
                })?;
        let sums = Checksums::unsealed(&optimizer);
        let state = TrainerState {
            format_version: TRAINER_FORMAT_VERSION,
            config: self.config.clone(),
            global_step: self.global_step,
            updates: self.updates,
            envs: self.envs.counters().to_vec(),
            reward_scaler: self.reward_scaler.clone(),
            run,
            checksums: Some(ResumeChecksums {
                optimizer: sums.weights,
                trainer: sums.meta,
            }),
        };
        let trainer = serde_json::to_string_pretty(&state).map_err(|e| ResumeError::Json {
            path: dir.join(TRAINER_FILE),
            message: e.to_string(),
        })?;
        let trainer = seal(&trainer).into_bytes();
        let files: [(&str, &[u8]); 2] = [(TRAINER_FILE, &trainer), (OPTIMIZER_FILE, &optimizer)];
        checkpoint.save_with(dir, &files)?;
        Ok(())
    }

    /// Continues the run saved in `dir` by [`Ppo::save`] on `envs` (fresh environments of the
    /// same task): weights, statistics, optimizer, counters and every environment's position
    /// come back, so the run goes on bit-identically. Returns the caller's run state too.
    pub fn resume(
        envs: Vec<E>,
        dir: &Path,
        task: &str,
    ) -> Result<(Self, serde_json::Value), PpoError> {
        Self::resume_on(training_device(), envs, dir, task)
    }

    /// [`Ppo::resume`] on `device`, an autodiff device.
    pub fn resume_on(
        device: Device,
        envs: Vec<E>,
        dir: &Path,
        task: &str,
    ) -> Result<(Self, serde_json::Value), PpoError> {
        let state = TrainerState::load(dir)?;
        let checkpoint = Checkpoint::load_for_task(dir, task)?;
        let config = state.config.clone();
        config.validate()?;
        let mismatch = |message: String| ResumeError::Mismatch {
            path: dir.join(TRAINER_FILE),
            message,
        };
        if envs.len() != config.num_envs || state.envs.len() != config.num_envs {
            let message = format!(
                "{} environments given, {} saved, config says {}",
                envs.len(),
                state.envs.len(),
                config.num_envs
            );
            return Err(mismatch(message).into());
        }
        let optimizer_path = dir.join(OPTIMIZER_FILE);
        let bytes = std::fs::read(&optimizer_path).map_err(|source| ResumeError::Io {
            path: optimizer_path.clone(),
            source,
        })?;
        let record =
            burn::optim::OptimizerRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| ResumeError::Optimizer {
                    path: optimizer_path,
                    message: format!("{e:?}"),
                })?;
        let optimizer = FusedAdam::init(config.adam_eps as f32).load_record(record);
        let envs = VecEnv::restore(envs, config.seed, state.envs)?;
        let spec = envs.spec().clone();
        if spec != checkpoint.meta.env {
            return Err(mismatch(format!(
                "the environments' spec {spec:?} differs from the checkpoint's"
            ))
            .into());
        }
        let rollout = Rollout::new(
            config.num_steps,
            config.num_envs,
            spec.observation_dim,
            spec.action_dim(),
        );
        let ppo = Self {
            rng: update_rng(config.seed, state.updates),
            envs,
            model: ActorCritic::from_checkpoint(&checkpoint, &device),
            optimizer,
            device,
            observation_stats: checkpoint.meta.observation_normalization,
            reward_scaler: state.reward_scaler,
            rollout,
            global_step: state.global_step,
            updates: state.updates,
            config,
        };
        Ok((ppo, state.run))
    }

    /// One PPO iteration: rollout, GAE, optimisation (module docs, steps 1–5).
    pub fn update(&mut self) -> Result<UpdateReport, PpoError> {
        // 1. Learning rate, annealed linearly (CleanRL: frac = 1 − (iteration − 1)/iterations).
        let frac = if self.config.anneal_lr {
            1.0 - self.updates as f64 / self.config.num_updates() as f64
        } else {
            1.0
        };
        let learning_rate = frac * self.config.learning_rate;
        self.rng = update_rng(self.config.seed, self.updates);

        // 2. Rollout.
        let started = Instant::now();
        let next_values = self.collect_rollout()?;
        let episodes = self.envs.drain_finished();
        let rollout_seconds = started.elapsed().as_secs_f64();

        // 3. GAE.
        let started = Instant::now();
        let r = &self.rollout;
        let (advantages, returns) = gae(
            &r.rewards,
            &r.values,
            &r.episode_ended,
            &next_values,
            self.config.gamma,
            self.config.gae_lambda,
        );

        // 4. Epochs over shuffled minibatches. The first update after a value warm-up starts
        // Adam afresh: the policy's moments, zero through the warm-up, would otherwise make its
        // first steps several times the learning rate (m warms up faster than v with no bias
        // correction left).
        if self.updates > 0 && self.updates == self.config.value_warmup_updates {
            self.optimizer = FusedAdam::init(self.config.adam_eps as f32);
        }
        let mut stats = LossStats::default();
        let mut order: Vec<usize> = (0..self.rollout.len()).collect();
        let minibatch = self.config.minibatch_size();
        let mut epochs = 0;
        let mut initial_ratio_error = None;
        for _ in 0..self.config.update_epochs {
            epochs += 1;
            order.shuffle(&mut self.rng);
            let mut epoch_kl = 0.0;
            for indices in order.chunks_exact(minibatch) {
                let (kl, ratio_error) =
                    self.minibatch_step(indices, &advantages, &returns, learning_rate, &mut stats)?;
                epoch_kl = kl;
                initial_ratio_error.get_or_insert(ratio_error);
            }
            if self
                .config
                .target_kl
                .is_some_and(|target| epoch_kl > target)
            {
                break;
            }
        }

        // 5. Statistics.
        let std = match (
            self.model.clamped_log_std(),
            self.model.clamped_sde_log_std(),
        ) {
            (Some(log_std), _) => log_std.exp().mean().into_scalar::<f32>(),
            (None, Some(log_std)) => log_std.exp().mean().into_scalar::<f32>(),
            (None, None) => f32::NAN,
        };
        self.updates += 1;
        let n = stats.n.max(1.0);
        Ok(UpdateReport {
            global_step: self.global_step,
            update: self.updates,
            learning_rate,
            policy_loss: stats.policy_loss / n,
            value_loss: stats.value_loss / n,
            entropy: stats.entropy / n,
            old_approx_kl: stats.old_approx_kl / n,
            approx_kl: stats.approx_kl / n,
            clip_fraction: stats.clip_fraction / n,
            explained_variance: explained_variance(&self.rollout.values, &returns),
            std: f64::from(std),
            grad_norm: stats.grad_norm / n,
            epochs,
            initial_ratio_error: initial_ratio_error.unwrap_or(0.0),
            episodes,
            rollout_seconds,
            update_seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Fills the rollout buffer; returns V of the observations after its last step.
    fn collect_rollout(&mut self) -> Result<Vec<f32>, PpoError> {
        let policy = self.model.valid();
        let device = self.device.clone().without_autodiff();
        let (n, d, a) = (
            self.config.num_envs,
            self.rollout.observation_dim,
            self.rollout.action_dim,
        );
        let mut sampler = Sampler::new(&policy, self.config.sde_sample_freq);
        for t in 0..self.config.num_steps {
            let mut obs = self.envs.observations().to_vec();
            if self.config.normalize_observations {
                self.observation_stats.update(&obs);
            }
            self.observation_stats.normalize_batch(&mut obs);
            let x = Tensor::<2>::from_data(TensorData::new(obs.clone(), [n, d]), &device);
            // The actor's and the critic's forward passes share no parameter: side by side.
            let ((features, head), values) = rayon::join(
                || policy.features_and_mean(x.clone()),
                || to_vec(policy.value(x.clone())),
            );
            let (actions, log_probs) = sampler.sample(features, head, t, &mut self.rng, &device);

            self.envs.step(&actions)?;
            self.global_step += n as u64;

            let ended: Vec<bool> = (0..n)
                .map(|i| self.envs.terminated()[i] || self.envs.truncated()[i])
                .collect();
            check_finite("observation", self.envs.observations(), self.global_step)?;
            let mut rewards = self.envs.rewards().to_vec();
            if let Some(i) = rewards.iter().position(|r| !r.is_finite()) {
                return Err(PpoError::NonFinite(format!(
                    "reward of env {i} at step {}",
                    self.global_step
                )));
            }
            if let Some(scaler) = &mut self.reward_scaler {
                scaler.scale(&mut rewards, &ended);
            }
            for (i, v) in self.truncated_final_values(&policy, &device)? {
                rewards[i] += self.config.gamma * f64::from(v);
            }

            let r = &mut self.rollout;
            let k = t * n;
            r.observations[k * d..(k + n) * d].copy_from_slice(&obs);
            r.actions[k * a..(k + n) * a].copy_from_slice(&actions);
            r.log_probs[k..k + n].copy_from_slice(&log_probs);
            r.values[k..k + n].copy_from_slice(&values);
            r.episode_ended[k..k + n].copy_from_slice(&ended);
            for (dst, src) in r.rewards[k..k + n].iter_mut().zip(&rewards) {
                *dst = *src as f32;
            }
        }
        let mut obs = self.envs.observations().to_vec();
        self.observation_stats.normalize_batch(&mut obs);
        Ok(to_vec(policy.value(Tensor::<2>::from_data(
            TensorData::new(obs, [n, d]),
            &device,
        ))))
    }

    /// V(final observation) of every environment truncated at the last step.
    fn truncated_final_values(
        &self,
        policy: &ActorCritic,
        device: &Device,
    ) -> Result<Vec<(usize, f32)>, PpoError> {
        let d = self.rollout.observation_dim;
        let truncated: Vec<usize> = (0..self.config.num_envs)
            .filter(|&i| self.envs.truncated()[i])
            .collect();
        if truncated.is_empty() {
            return Ok(Vec::new());
        }
        let mut obs: Vec<f32> = truncated
            .iter()
            .flat_map(|&i| {
                self.envs
                    .final_observation(i)
                    .unwrap_or_default()
                    .iter()
                    .copied()
            })
            .collect();
        self.observation_stats.normalize_batch(&mut obs);
        let x = Tensor::<2>::from_data(TensorData::new(obs, [truncated.len(), d]), device);
        Ok(truncated.into_iter().zip(to_vec(policy.value(x))).collect())
    }

    /// One gradient step on the minibatch `indices`; returns its approximate KL and max |ρ − 1|.
    fn minibatch_step(
        &mut self,
        indices: &[usize],
        advantages: &[f32],
        returns: &[f32],
        learning_rate: f64,
        stats: &mut LossStats,
    ) -> Result<(f64, f64), PpoError> {
        let (m, d, a) = (
            indices.len(),
            self.rollout.observation_dim,
            self.rollout.action_dim,
        );
        let r = &self.rollout;
        let rows = |src: &[f32], width: usize| -> Vec<f32> {
            indices
                .iter()
                .flat_map(|&k| src[k * width..(k + 1) * width].iter().copied())
                .collect()
        };
        let mut adv = rows(advantages, 1);
        if self.config.norm_adv {
            normalize_advantages(&mut adv);
        }
        let batch = Minibatch {
            rows: m,
            observation_dim: d,
            observations: rows(&r.observations, d),
            actions: rows(&r.actions, a),
            old_log_probs: rows(&r.log_probs, 1),
            old_values: rows(&r.values, 1),
            returns: rows(returns, 1),
            advantages: adv,
        };
        let model = &self.model;
        let value_warmup = self.updates < self.config.value_warmup_updates;
        let (mut grads, figures) =
            losses::gradients(model, &batch, &self.config, value_warmup, &self.device);
        let grad_norm = clip_global_norm(model, &mut grads, self.config.max_grad_norm);
        if !grad_norm.is_finite() {
            return Err(PpoError::NonFinite(format!(
                "loss or gradient at update {}, step {} (gradient norm {grad_norm})",
                self.updates + 1,
                self.global_step
            )));
        }
        let model = self.model.clone();
        self.model = self.optimizer.step(learning_rate, model, grads);

        let policy = figures.policy;
        stats.n += 1.0;
        stats.policy_loss += f64::from(policy.policy_loss);
        stats.value_loss += f64::from(figures.value_loss);
        stats.entropy += f64::from(policy.entropy);
        stats.old_approx_kl += policy.old_approx_kl;
        stats.approx_kl += policy.approx_kl;
        stats.clip_fraction += policy.clip_fraction;
        stats.grad_norm += grad_norm;
        Ok((policy.approx_kl, policy.ratio_error))
    }
}

/// The network PPO trains for `spec`: CleanRL's MLPs with the configured hidden layers, a
/// Gaussian head (gSDE's with `use_sde`) for a box action space, a categorical one (one logit
/// per choice) for a discrete one ([`check_sde`] refuses `use_sde` there first).
fn network_config(config: &PpoConfig, spec: &knotfly_envs::EnvSpec) -> NetworkConfig {
    let (d, space) = (spec.observation_dim, &spec.action_space);
    let base = match (space.discrete_n(), config.use_sde) {
        (Some(n), _) => NetworkConfig::categorical(d, n),
        (None, false) => NetworkConfig::cleanrl(d, space.dim()),
        (None, true) => NetworkConfig {
            distribution: ActionDistribution::StateDependent,
            ..NetworkConfig::cleanrl(d, space.dim())
        },
    };
    NetworkConfig {
        hidden: config.hidden.clone(),
        log_std_init: config.log_std_init,
        ..base
    }
}

/// gSDE draws continuous noise: `use_sde` is refused for a discrete action space.
fn check_sde(config: &PpoConfig, spec: &knotfly_envs::EnvSpec) -> Result<(), ConfigError> {
    match (config.use_sde, spec.action_space.discrete_n()) {
        (true, Some(n)) => Err(ConfigError {
            field: "use_sde",
            message: format!(
                "gSDE needs a box action space; this environment's has {n} discrete choices"
            ),
        }),
        _ => Ok(()),
    }
}

/// Fails on the first non-finite number of `values` (an environment's output).
fn check_finite(what: &str, values: &[f32], step: u64) -> Result<(), PpoError> {
    match values.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(PpoError::NonFinite(format!("{what}[{i}] at step {step}"))),
        None => Ok(()),
    }
}

/// The generator of update `update`'s action noise and minibatch order.
fn update_rng(seed: u64, update: u64) -> StdRng {
    let stream = knotfly_envs::seeding::derive(seed, u64::MAX);
    StdRng::seed_from_u64(knotfly_envs::seeding::derive(stream, update))
}

/// A tensor's values.
fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// (x − mean)/(std + 1e-8) with the unbiased std, as `torch.Tensor.std` computes it.
pub fn normalize_advantages(adv: &mut [f32]) {
    let n = adv.len() as f64;
    let mean = adv.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = adv
        .iter()
        .map(|&x| (f64::from(x) - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0).max(1.0);
    let std = var.sqrt();
    for x in adv {
        *x = ((f64::from(*x) - mean) / (std + 1e-8)) as f32;
    }
}

/// CleanRL's diagnostics from log ρ: old_approx_kl = mean(−log ρ), approx_kl = mean((ρ − 1) −
/// log ρ) (Schulman's low-variance estimator), clip fraction = share of |ρ − 1| > ε.
pub fn kl_and_clip_fraction(log_ratio: &[f32], clip_coef: f64) -> (f64, f64, f64) {
    let n = log_ratio.len().max(1) as f64;
    let (mut old_kl, mut kl, mut clipped) = (0.0, 0.0, 0.0);
    for &log_rho in log_ratio {
        let log_rho = f64::from(log_rho);
        let ratio = log_rho.exp();
        old_kl -= log_rho;
        kl += (ratio - 1.0) - log_rho;
        if (ratio - 1.0).abs() > clip_coef {
            clipped += 1.0;
        }
    }
    (old_kl / n, kl / n, clipped / n)
}
