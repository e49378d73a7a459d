//! The sanity tasks, Gymnasium's Pendulum-v1 (continuous actions) and CartPole-v1 (discrete):
//! `eval pendulum`, `eval cartpole` and the held-out evaluation `train` runs on them, one code
//! path for both ([`SanityTask`]). [`evaluate_episodes`] runs N episodes of any [`Env`] under a
//! trained policy's deterministic actions, stepped in lock-step so the network runs batched,
//! episode i reset with seed derive(seed, i): results do not depend on the thread count. Both
//! register with `train` and `eval` as one [`crate::task::Task`] each ([`task`]).

mod task;

use crate::checks::{DimensionMismatch, check_dims};
use crate::output::{OutputError, print_report};
use knotfly_agents::Policy;
use knotfly_envs::seeding::derive;
use knotfly_envs::{CartPole, Env, EnvError, Pendulum, cartpole, pendulum};
use knotfly_policies::CheckpointError;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

/// `eval pendulum` and `eval cartpole` options.
#[derive(Debug, clap::Args)]
pub struct SanityArgs {
    /// A checkpoint directory written by `train pendulum` (`train cartpole`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Number of episodes.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=crate::values::MAX_EPISODES))]
    pub episodes: u64,
    /// Run seed: episode i starts from the state drawn with seed (seed, i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the summary object (docs/cli.md, "JSON summaries") to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A sanity task: a Gymnasium environment PPO must solve on its shipped defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SanityTask {
    /// Pendulum-v1: the target is a mean return of at least −200.
    Pendulum,
    /// CartPole-v1: the target is a mean return of at least 475 (of 500).
    CartPole,
}

impl SanityTask {
    /// The task's name (`train`, `eval`, checkpoints).
    pub fn name(self) -> &'static str {
        match self {
            Self::Pendulum => "pendulum",
            Self::CartPole => "cartpole",
        }
    }

    /// Gymnasium's name for it.
    pub fn gymnasium_id(self) -> &'static str {
        match self {
            Self::Pendulum => "Pendulum-v1",
            Self::CartPole => "CartPole-v1",
        }
    }

    /// The mean return over 100 deterministic episodes a trained policy must reach.
    pub fn target_return(self) -> f64 {
        match self {
            Self::Pendulum => -200.0,
            Self::CartPole => 475.0,
        }
    }

    /// Each episode's return under `policy`'s deterministic actions (episode i seeded
    /// derive(seed, i), at most the task's time limit).
    pub fn evaluate(self, policy: &Policy, episodes: u64, seed: u64) -> Result<Vec<f64>, EnvError> {
        match self {
            Self::Pendulum => evaluate_episodes(
                || Pendulum::new(0),
                policy,
                episodes,
                seed,
                u64::from(pendulum::MAX_EPISODE_STEPS),
            ),
            Self::CartPole => evaluate_episodes(
                || CartPole::new(0),
                policy,
                episodes,
                seed,
                u64::from(cartpole::MAX_EPISODE_STEPS),
            ),
        }
    }

    /// Checks that `policy` acts in this task's world.
    pub fn check_dims(self, policy: &Policy) -> Result<(), DimensionMismatch> {
        match self {
            Self::Pendulum => check_dims(&policy.meta, &Pendulum::new(0)),
            Self::CartPole => check_dims(&policy.meta, &CartPole::new(0)),
        }
    }
}

/// Runs `episodes` episodes of environments from `make_env`, episode i reset with seed
/// derive(seed, i), under `policy`'s deterministic actions (at most `max_steps` steps each).
/// Returns each episode's undiscounted return.
pub fn evaluate_episodes<E: Env>(
    make_env: impl Fn() -> E + Sync,
    policy: &Policy,
    episodes: u64,
    seed: u64,
    max_steps: u64,
) -> Result<Vec<f64>, EnvError> {
    let spec = make_env().spec();
    let (d, a) = (spec.observation_dim, spec.action_dim());
    let mut envs: Vec<E> = (0..episodes).map(|_| make_env()).collect();
    let mut obs = vec![0.0f32; envs.len() * d];
    envs.par_iter_mut()
        .zip(obs.par_chunks_mut(d))
        .enumerate()
        .try_for_each(|(i, (env, o))| env.reset(Some(derive(seed, i as u64)), o))?;
    let mut returns = vec![0.0f64; envs.len()];
    let mut active: Vec<usize> = (0..envs.len()).collect();
    for _ in 0..max_steps {
        if active.is_empty() {
            break;
        }
        let batch: Vec<f32> = active
            .iter()
            .flat_map(|&i| obs[i * d..(i + 1) * d].iter().copied())
            .collect();
        let actions = policy.act_batch(&batch).map_err(|_| EnvError::NonFinite {
            what: "observation",
            index: 0,
        })?;
        let mut stepping: Vec<(usize, &mut E, &mut [f32])> = envs
            .iter_mut()
            .zip(obs.chunks_mut(d))
            .enumerate()
            .filter(|(i, _)| active.binary_search(i).is_ok())
            .map(|(i, (env, o))| (i, env, o))
            .collect();
        let steps: Vec<knotfly_envs::Step> = stepping
            .par_iter_mut()
            .enumerate()
            .map(|(k, (_, env, o))| env.step(&actions[k * a..(k + 1) * a], o))
            .collect::<Result<_, _>>()?;
        let mut still = Vec::with_capacity(active.len());
        for (&i, step) in active.iter().zip(&steps) {
            returns[i] += step.reward;
            if !(step.terminated || step.truncated) {
                still.push(i);
            }
        }
        active = still;
    }
    Ok(returns)
}

/// The summary object of `eval pendulum` and `eval cartpole` (docs/cli.md, "JSON summaries").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SanitySummary {
    pub task: &'static str,
    pub policy: String,
    pub episodes: u64,
    pub seed: u64,
    pub mean_return: f64,
    /// Population standard deviation of the episode returns.
    pub std_return: f64,
}

impl SanitySummary {
    pub fn new(task: SanityTask, policy: &str, seed: u64, returns: &[f64]) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
        Self {
            task: task.name(),
            policy: policy.into(),
            episodes: returns.len() as u64,
            seed,
            mean_return: mean,
            std_return: var.sqrt(),
        }
    }

    /// The table people read.
    pub fn table(&self) -> String {
        format!(
            "{}, policy {}, {} episodes, seed {}\n  {:<32} {:.2} ± {:.2}\n",
            self.task,
            self.policy,
            self.episodes,
            self.seed,
            "mean return",
            self.mean_return,
            self.std_return
        )
    }
}

/// What can go wrong in `eval pendulum` and `eval cartpole`.
#[derive(Debug, thiserror::Error)]
pub enum SanityEvalError {
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Mismatch(#[from] DimensionMismatch),
    #[error("episode failed: {0}")]
    Env(#[from] EnvError),
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl SanityEvalError {
    /// 2 for bad input, 1 for a failure during the episodes.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Env(_) => 1,
            _ => 2,
        }
    }
}

/// `eval pendulum` / `eval cartpole`: the checkpoint's deterministic policy on `--episodes`
/// episodes.
pub fn run(task: SanityTask, args: SanityArgs) -> Result<(), SanityEvalError> {
    let policy = Policy::load(&args.checkpoint, task.name())?;
    task.check_dims(&policy)?;
    let started = std::time::Instant::now();
    let returns = task.evaluate(&policy, args.episodes, args.seed)?;
    let summary = SanitySummary::new(task, "checkpoint", args.seed, &returns);
    print_report(&summary.table(), started, args.json.as_deref(), &summary)?;
    Ok(())
}
