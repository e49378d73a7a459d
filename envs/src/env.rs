//! The environment interface every knotfly task implements, and the PPO engine vectorises.
//!
//! It is shaped so an adapter maps it onto burn-rl's `Environment` (`reset`, `step` →
//! `{ next_state, reward, done, truncated }`): [`Env::step`] writes the next observation and
//! returns reward, `terminated` (burn-rl's `done`) and `truncated` apart, because PPO bootstraps
//! truncated episodes with V(final observation) and not terminated ones. Unlike burn-rl, reset
//! takes a seed and observations are written into caller-owned slices, so N environments can
//! share one contiguous buffer and results never depend on thread scheduling.

use serde::{Deserialize, Serialize};

/// Sizes and bounds of an environment's observation and action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpec {
    pub observation_dim: usize,
    pub action_dim: usize,
    /// Per-component action bounds: actions are clipped to [low, high] when applied.
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f64,
    /// The episode ended in a terminal state (no bootstrap).
    pub terminated: bool,
    /// The episode was cut by a time limit (bootstrap with the value of the final observation).
    pub truncated: bool,
}

/// A wrong-sized buffer or action.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    #[error("{what} has length {got}, expected {expected}")]
    Dimension {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("step called before reset")]
    NotReset,
    #[error(
        "environment {env}: replaying its saved episode ended the episode early (the saved state is not from this run)"
    )]
    ReplayMismatch { env: usize },
    #[error("{what}[{index}] is not finite")]
    NonFinite { what: &'static str, index: usize },
}

/// A reinforcement-learning environment with its own RNG.
pub trait Env: Send {
    fn spec(&self) -> EnvSpec;

    /// Starts an episode. `Some(seed)` reseeds the environment's RNG (so the episode is a pure
    /// function of the seed); `None` continues its stream. Writes the first observation.
    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError>;

    /// Applies `action` and writes the next observation (after a terminal step: the final one).
    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError>;
}

/// Checks a buffer's length.
pub fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), EnvError> {
    if expected == got {
        Ok(())
    } else {
        Err(EnvError::Dimension {
            what,
            expected,
            got,
        })
    }
}
