//! N environments in one contiguous structure, stepped in parallel with rayon (docs/training.md, "Environments").
//!
//! * **Seeding.** Episode k of environment i starts from `reset(Some(derive(derive(seed, i), k)))`,
//!   so every episode is a pure function of (run seed, env index, episode index): results do not
//!   depend on `RAYON_NUM_THREADS` or on scheduling, and a run can be resumed from counters alone.
//! * **Auto-reset.** When a step ends an episode (terminated or truncated) the environment is
//!   reset at once; [`VecEnv::observations`] then holds the new episode's first observation and
//!   [`VecEnv::final_observation`] the observation the episode ended in, which PPO needs to
//!   bootstrap a truncated episode with V(final observation).
//! * **Actions** of a box space are clipped to the spec's bounds before they reach an
//!   environment (the caller keeps the unclipped ones for the log-probability); a discrete
//!   action must be an integer index in `0..n` ([`crate::env::discrete_index`]); a non-finite
//!   action is an error.
//! * **Episode statistics** (return, length) are collected per environment and handed out in
//!   env-index order by [`VecEnv::drain_finished`].

use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use crate::seeding::derive;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    pub env: usize,
    /// Undiscounted sum of the environment's rewards.
    pub episode_return: f64,
    pub length: u64,
    /// Whether it ended by termination (true) or by a time limit (false).
    pub terminated: bool,
}

/// Per-environment bookkeeping: with the run seed, exactly where the environment is.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvCounters {
    /// Episodes started so far (the next reset uses this index).
    pub episodes: u64,
    pub episode_return: f64,
    pub episode_length: u64,
    /// The (clipped) actions applied since the current episode began: replaying them after a
    /// reset with the episode's seed restores the environment exactly (environments are
    /// deterministic given their seed), which is how a resumed run continues mid-episode.
    pub episode_actions: Vec<f32>,
}

/// A vector of environments of one kind.
pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    spec: EnvSpec,
    seed: u64,
    counters: Vec<EnvCounters>,
    observations: Vec<f32>,
    final_observations: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    finished: Vec<EpisodeStats>,
}

impl<E: Env> VecEnv<E> {
    /// Wraps `envs` (at least one, all with the same spec) and resets each for its first episode.
    pub fn new(envs: Vec<E>, seed: u64) -> Result<Self, EnvError> {
        let Some(first) = envs.first() else {
            return Err(EnvError::Dimension {
                what: "number of environments",
                expected: 1,
                got: 0,
            });
        };
        let spec = first.spec();
        for env in &envs {
            let other = env.spec();
            check_len(
                "observation_dim",
                spec.observation_dim,
                other.observation_dim,
            )?;
            check_len("action_dim", spec.action_dim(), other.action_dim())?;
            check_len(
                "discrete action count",
                spec.action_space.discrete_n().unwrap_or(0),
                other.action_space.discrete_n().unwrap_or(0),
            )?;
        }
        let n = envs.len();
        let d = spec.observation_dim;
        let mut vec_env = Self {
            envs,
            spec,
            seed,
            counters: vec![EnvCounters::default(); n],
            observations: vec![0.0; n * d],
            final_observations: vec![0.0; n * d],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            finished: Vec::new(),
        };
        vec_env.reset_all()?;
        Ok(vec_env)
    }

    /// Rebuilds a vector env at a saved position: each environment is reset with its current
    /// episode's seed and its episode's actions are replayed, so stepping on is bit-identical to
    /// never having stopped.
    pub fn restore(envs: Vec<E>, seed: u64, counters: Vec<EnvCounters>) -> Result<Self, EnvError> {
        let mut vec_env = Self::new(envs, seed)?;
        check_len(
            "saved environment counters",
            vec_env.envs.len(),
            counters.len(),
        )?;
        let (d, a) = (vec_env.spec.observation_dim, vec_env.spec.action_dim());
        vec_env
            .envs
            .par_iter_mut()
            .zip(vec_env.observations.par_chunks_mut(d))
            .zip(counters.par_iter())
            .enumerate()
            .try_for_each(|(i, ((env, obs), c))| replay_episode(env, seed, i, c, a, obs))?;
        vec_env.counters = counters;
        Ok(vec_env)
    }

    /// Resets every environment to a fresh episode (continuing each one's episode index).
    pub fn reset_all(&mut self) -> Result<(), EnvError> {
        let d = self.spec.observation_dim;
        let seed = self.seed;
        self.envs
            .par_iter_mut()
            .zip(self.observations.par_chunks_mut(d))
            .zip(self.counters.par_iter_mut())
            .enumerate()
            .try_for_each(|(i, ((env, obs), counters))| start_episode(env, seed, i, counters, obs))
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The current observations, `num_envs × observation_dim`, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// The rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// Which environments terminated at the last step.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Which environments were truncated (time limit) at the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// The observation environment `i` ended its episode in, if its last step ended one.
    pub fn final_observation(&self, i: usize) -> Option<&[f32]> {
        let d = self.spec.observation_dim;
        (self.terminated[i] || self.truncated[i])
            .then(|| &self.final_observations[i * d..(i + 1) * d])
    }

    /// The episodes finished since the last call, in step then env-index order.
    pub fn drain_finished(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }

    /// Per-environment counters (episode index, running return and length): with the run seed
    /// they say exactly where every environment is.
    pub fn counters(&self) -> &[EnvCounters] {
        &self.counters
    }

    /// Borrows the environments (e.g. to read task-specific state).
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Steps every environment with its row of `actions` (`num_envs × action_dim`).
    pub fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        let (n, d, a) = (
            self.envs.len(),
            self.spec.observation_dim,
            self.spec.action_dim(),
        );
        check_len("actions", n * a, actions.len())?;
        if let Some(index) = actions.iter().position(|x| !x.is_finite()) {
            return Err(EnvError::NonFinite {
                what: "action",
                index,
            });
        }
        let (space, seed) = (&self.spec.action_space, self.seed);
        // Every index is checked before any environment moves.
        if let Some(n) = space.discrete_n() {
            actions
                .iter()
                .try_for_each(|&x| crate::env::discrete_index(&[x], n).map(|_| ()))?;
        }
        let outcomes: Vec<Option<EpisodeStats>> = self
            .envs
            .par_iter_mut()
            .zip(self.observations.par_chunks_mut(d))
            .zip(self.final_observations.par_chunks_mut(d))
            .zip(actions.par_chunks(a))
            .zip(self.counters.par_iter_mut())
            .enumerate()
            .map(|(i, ((((env, obs), final_obs), action), counters))| {
                let mut clipped = vec![0.0; action.len()];
                space.apply(action, &mut clipped)?;
                let step: Step = env.step(&clipped, obs)?;
                counters.episode_actions.extend_from_slice(&clipped);
                counters.episode_return += step.reward;
                counters.episode_length += 1;
                if !(step.terminated || step.truncated) {
                    return Ok((step, None));
                }
                final_obs.copy_from_slice(obs);
                let stats = EpisodeStats {
                    env: i,
                    episode_return: counters.episode_return,
                    length: counters.episode_length,
                    terminated: step.terminated,
                };
                start_episode(env, seed, i, counters, obs)?;
                Ok((step, Some(stats)))
            })
            .collect::<Result<Vec<(Step, Option<EpisodeStats>)>, EnvError>>()?
            .into_iter()
            .enumerate()
            .map(|(i, (step, stats))| {
                self.rewards[i] = step.reward;
                self.terminated[i] = step.terminated;
                self.truncated[i] = step.truncated && !step.terminated;
                stats
            })
            .collect();
        self.finished.extend(outcomes.into_iter().flatten());
        Ok(())
    }
}

/// Resets `env` for its next episode, seeded from (run seed, env index, episode index).
fn start_episode<E: Env>(
    env: &mut E,
    seed: u64,
    index: usize,
    counters: &mut EnvCounters,
    observation: &mut [f32],
) -> Result<(), EnvError> {
    let episode_seed = derive(derive(seed, index as u64), counters.episodes);
    env.reset(Some(episode_seed), observation)?;
    counters.episodes += 1;
    counters.episode_return = 0.0;
    counters.episode_length = 0;
    counters.episode_actions.clear();
    Ok(())
}

/// Brings `env` back to where `counters` says it is: reset with the current episode's seed, then
/// replay the episode's actions. Fails if the replay ends the episode (the counters do not
/// belong to this environment or seed).
fn replay_episode<E: Env>(
    env: &mut E,
    seed: u64,
    index: usize,
    counters: &EnvCounters,
    action_dim: usize,
    observation: &mut [f32],
) -> Result<(), EnvError> {
    let episode = counters.episodes.checked_sub(1).ok_or(EnvError::NotReset)?;
    env.reset(
        Some(derive(derive(seed, index as u64), episode)),
        observation,
    )?;
    for action in counters.episode_actions.chunks(action_dim.max(1)) {
        let step = env.step(action, observation)?;
        if step.terminated || step.truncated {
            return Err(EnvError::ReplayMismatch { env: index });
        }
    }
    Ok(())
}
