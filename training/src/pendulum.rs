//! Pendulum-v1, the sanity task: `eval pendulum` and the held-out evaluation `train` runs on it.
//! [`evaluate_episodes`] runs N episodes of any [`Env`] under a trained policy's deterministic
//! actions, stepped in lock-step so the network runs batched, episode i reset with seed
//! derive(seed, i): results do not depend on the thread count.

use crate::cli::PendulumArgs;
use crate::output::{OutputError, print_report};
use knotfly_envs::pendulum::{MAX_EPISODE_STEPS, Pendulum};
use knotfly_envs::seeding::derive;
use knotfly_envs::{Env, EnvError};
use knotfly_policies::{CheckpointError, Policy};
use rayon::prelude::*;
use serde::Serialize;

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
    let (d, a) = (spec.observation_dim, spec.action_dim);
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

/// The summary object of `eval pendulum` (docs/cli.md, "JSON summaries").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PendulumSummary {
    pub task: &'static str,
    pub policy: String,
    pub episodes: u64,
    pub seed: u64,
    pub mean_return: f64,
    /// Population standard deviation of the episode returns.
    pub std_return: f64,
}

impl PendulumSummary {
    pub fn new(policy: &str, seed: u64, returns: &[f64]) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
        Self {
            task: "pendulum",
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
            "pendulum, policy {}, {} episodes, seed {}\n  {:<32} {:.2} ± {:.2}\n",
            self.policy, self.episodes, self.seed, "mean return", self.mean_return, self.std_return
        )
    }
}

/// What can go wrong in `eval pendulum`.
#[derive(Debug, thiserror::Error)]
pub enum PendulumEvalError {
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Mismatch(#[from] crate::checks::DimensionMismatch),
    #[error("episode failed: {0}")]
    Env(#[from] EnvError),
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl PendulumEvalError {
    /// 2 for bad input, 1 for a failure during the episodes.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Env(_) => 1,
            _ => 2,
        }
    }
}

/// `eval pendulum`: the checkpoint's deterministic policy on `--episodes` episodes.
pub fn run(args: PendulumArgs) -> Result<(), PendulumEvalError> {
    let policy = Policy::load(&args.checkpoint, "pendulum")?;
    crate::checks::check_dims(&policy, &Pendulum::new(0))?;
    let started = std::time::Instant::now();
    let returns = evaluate_episodes(
        || Pendulum::new(0),
        &policy,
        args.episodes,
        args.seed,
        u64::from(MAX_EPISODE_STEPS),
    )?;
    let summary = PendulumSummary::new("checkpoint", args.seed, &returns);
    print_report(&summary.table(), started, args.json.as_deref(), &summary)?;
    Ok(())
}
