//! The sanity tasks as tasks of `train` and `eval`: RL Zoo-style defaults, no presets and no
//! `[env]` options, scored by the mean return of the held-out episodes.

use super::{SanityArgs, SanityTask};
use crate::config::{EvaluationConfig, NoEnvOptions, TrainConfig};
use crate::task::{CommandError, NoFlags, NoPreset, RunOf, Task};
use crate::trainer::{Callbacks, TrainError, TrainSummary, TrainTask, train_task};
use knotfly_agents::{Policy, PpoConfig};
use knotfly_envs::{CartPole, Env, Pendulum};
use knotfly_policies::Checkpoint;

impl Task for SanityTask {
    type Preset = NoPreset;
    type Env = NoEnvOptions;
    type TrainFlags = NoFlags;
    type EvalArgs = SanityArgs;

    fn name(&self) -> &'static str {
        SanityTask::name(*self)
    }

    fn about(&self) -> &'static str {
        match self {
            Self::Pendulum => "Gymnasium's Pendulum-v1: the sanity task for continuous actions.",
            Self::CartPole => {
                "Gymnasium's CartPole-v1: the sanity task for discrete actions (categorical PPO)."
            }
        }
    }

    fn eval_about(&self) -> &'static str {
        match self {
            Self::Pendulum => {
                "Pendulum-v1 episodes under a trained policy's deterministic actions."
            }
            Self::CartPole => {
                "CartPole-v1 episodes under a trained policy's deterministic actions."
            }
        }
    }

    fn defaults(&self, _preset: NoPreset) -> TrainConfig<NoEnvOptions> {
        let evaluation = EvaluationConfig::default();
        let (ppo, evaluation) = match self {
            // gSDE, its matrices redrawn every 32 steps, from log σ₀ −1: −200 in 25–37 k steps
            // on seeds 1–3 against 66–78 k without it, and a final return of −153 to −156
            // (docs/experiments.md).
            Self::Pendulum => (
                PpoConfig {
                    total_steps: 200_000,
                    num_envs: 8,
                    num_steps: 256,
                    num_minibatches: 8,
                    learning_rate: 1e-3,
                    gamma: 0.95,
                    use_sde: true,
                    sde_sample_freq: 32,
                    log_std_init: -1.0,
                    ..PpoConfig::default()
                },
                evaluation,
            ),
            // RL Zoo's CartPole-v1 PPO (8 envs, n_steps 32, batch 256, 20 epochs, γ 0.98,
            // λ 0.8, lr 1e-3 annealed, clip 0.2, no entropy bonus, no normalisation).
            Self::CartPole => (
                PpoConfig {
                    total_steps: 100_000,
                    num_envs: 8,
                    num_steps: 32,
                    num_minibatches: 1,
                    update_epochs: 20,
                    learning_rate: 1e-3,
                    gamma: 0.98,
                    gae_lambda: 0.8,
                    clip_vloss: false,
                    normalize_observations: false,
                    normalize_rewards: false,
                    ..PpoConfig::default()
                },
                EvaluationConfig {
                    every_steps: 10_240,
                    ..evaluation
                },
            ),
        };
        TrainConfig {
            ppo,
            evaluation,
            env: NoEnvOptions {},
        }
    }

    fn train(
        &self,
        run: &RunOf<Self>,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError> {
        let options = run.options();
        match self {
            Self::Pendulum => {
                let task = SanityTraining::new(*self, || Pendulum::new(0));
                train_task(&task, &options, callbacks)
            }
            Self::CartPole => {
                let task = SanityTraining::new(*self, || CartPole::new(0));
                train_task(&task, &options, callbacks)
            }
        }
    }

    fn eval(&self, args: SanityArgs) -> Result<(), CommandError> {
        super::run(*self, args).map_err(|e| CommandError::new(e.exit_code(), e))
    }
}

/// `train pendulum` and `train cartpole` on the generic loop.
struct SanityTraining<E> {
    task: SanityTask,
    make: fn() -> E,
}

impl<E> SanityTraining<E> {
    fn new(task: SanityTask, make: fn() -> E) -> Self {
        Self { task, make }
    }
}

impl<E: Env> TrainTask for SanityTraining<E> {
    type Env = E;

    fn name(&self) -> &str {
        self.task.name()
    }

    fn make_env(&self) -> Result<E, TrainError> {
        Ok((self.make)())
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        let returns = self
            .task
            .evaluate(&Policy::new(checkpoint), episodes, seed)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        Ok(returns.iter().sum::<f64>() / returns.len().max(1) as f64)
    }

    fn score_name(&self) -> &str {
        "mean_return"
    }
}
