//! The environment interface every knotfly task implements, and the PPO engine vectorises.
//!
//! [`Env::step`] writes the next observation and returns the reward with `terminated` and
//! `truncated` apart, because PPO bootstraps truncated episodes with V(final observation) and not
//! terminated ones. Reset takes a seed and observations are written into caller-owned slices, so
//! N environments can share one contiguous buffer and results never depend on thread scheduling.
//! (burn-rl's `Environment` has the same reset/step shape but neither the seed nor the buffers;
//! knotfly ships no adapter to it.)

use serde::{Deserialize, Serialize};

/// Sizes and bounds of an environment's observation and action.
///
/// In `policy.json` it keeps the shape of checkpoint format 1 ([`EnvSpecFile`]): a box space is
/// `{observation_dim, action_dim, action_low, action_high}` exactly as before discrete spaces
/// existed, a discrete one `{observation_dim, action_dim: 1, action_space: {type: "discrete", n}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "EnvSpecFile", into = "EnvSpecFile")]
pub struct EnvSpec {
    pub observation_dim: usize,
    pub action_space: ActionSpace,
}

/// What an environment's action is (Gymnasium's `spaces.Box` and `spaces.Discrete`).
#[derive(Debug, Clone, PartialEq)]
pub enum ActionSpace {
    /// `low.len()` real numbers, clipped to `[low, high]` component by component when applied.
    Box { low: Vec<f32>, high: Vec<f32> },
    /// One of `n` choices. [`Env::step`] receives it as a one-element slice holding the index
    /// `0..n` as an `f32` (exact up to 2²⁴); anything else is [`EnvError::DiscreteAction`].
    Discrete { n: usize },
}

/// The largest `n` of a discrete space: every index up to it is an exact `f32`.
pub const MAX_DISCRETE_ACTIONS: usize = 1 << 24;

impl EnvSpec {
    /// A box action space of `low.len()` components.
    pub fn continuous(observation_dim: usize, low: Vec<f32>, high: Vec<f32>) -> Self {
        Self {
            observation_dim,
            action_space: ActionSpace::Box { low, high },
        }
    }

    /// A discrete action space of `n` choices.
    pub fn discrete(observation_dim: usize, n: usize) -> Self {
        Self {
            observation_dim,
            action_space: ActionSpace::Discrete { n },
        }
    }

    /// The length of the action slice [`Env::step`] takes: the box's dimension, 1 for discrete.
    pub fn action_dim(&self) -> usize {
        self.action_space.dim()
    }
}

impl ActionSpace {
    /// The length of the action slice: the box's dimension, 1 for discrete.
    pub fn dim(&self) -> usize {
        match self {
            Self::Box { low, .. } => low.len(),
            Self::Discrete { .. } => 1,
        }
    }

    /// How many numbers a policy's actor outputs for it: one mean per box component, one logit
    /// per discrete choice.
    pub fn policy_outputs(&self) -> usize {
        match self {
            Self::Box { low, .. } => low.len(),
            Self::Discrete { n } => *n,
        }
    }

    /// The number of choices of a discrete space.
    pub fn discrete_n(&self) -> Option<usize> {
        match self {
            Self::Discrete { n } => Some(*n),
            Self::Box { .. } => None,
        }
    }

    /// Writes the action as applied into `out` (same length): a box action clipped to its
    /// bounds, a discrete index checked ([`discrete_index`]) and copied.
    pub fn apply(&self, action: &[f32], out: &mut [f32]) -> Result<(), EnvError> {
        check_len("action", self.dim(), action.len())?;
        check_len("applied action", self.dim(), out.len())?;
        match self {
            Self::Box { low, high } => {
                for (((o, &x), &lo), &hi) in out.iter_mut().zip(action).zip(low).zip(high) {
                    *o = x.clamp(lo, hi);
                }
            }
            Self::Discrete { n } => {
                discrete_index(action, *n)?;
                out.copy_from_slice(action);
            }
        }
        Ok(())
    }
}

/// The index a discrete action slice holds: exactly one element, an integer in `0..n`.
pub fn discrete_index(action: &[f32], n: usize) -> Result<usize, EnvError> {
    check_len("action", 1, action.len())?;
    let value = action[0];
    if value.is_finite() && value >= 0.0 && value.fract() == 0.0 && (value as usize) < n {
        Ok(value as usize)
    } else {
        Err(EnvError::DiscreteAction { value, n })
    }
}

/// [`EnvSpec`] as `policy.json` writes it (docs/checkpoint-format.md): the fields of checkpoint
/// format 1, plus `action_space` for a discrete space (absent: a box with `action_low` and
/// `action_high`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvSpecFile {
    pub observation_dim: usize,
    pub action_dim: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_low: Option<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_high: Option<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_space: Option<ActionSpaceFile>,
}

/// `env.action_space` of `policy.json`: only a discrete space is written this way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionSpaceFile {
    Discrete { n: usize },
}

/// A `policy.json` `env` object that is no valid [`EnvSpec`]; `field` is its path from `env`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("field `env.{field}`: {message}")]
pub struct SpecError {
    pub field: &'static str,
    pub message: String,
}

impl TryFrom<EnvSpecFile> for EnvSpec {
    type Error = SpecError;

    fn try_from(file: EnvSpecFile) -> Result<Self, SpecError> {
        let bad = |field, message: String| Err(SpecError { field, message });
        match file.action_space {
            Some(ActionSpaceFile::Discrete { n }) => {
                if !(1..=MAX_DISCRETE_ACTIONS).contains(&n) {
                    let message = format!("{n} choices: need 1 to {MAX_DISCRETE_ACTIONS}");
                    return bad("action_space.n", message);
                }
                if file.action_dim != 1 {
                    let message = format!("{}: a discrete action is one index", file.action_dim);
                    return bad("action_dim", message);
                }
                if file.action_low.is_some() || file.action_high.is_some() {
                    let message = "a discrete action space has no bounds".into();
                    return bad("action_low", message);
                }
                Ok(Self::discrete(file.observation_dim, n))
            }
            None => {
                let (Some(low), Some(high)) = (file.action_low, file.action_high) else {
                    return bad(
                        "action_low",
                        "a box action space needs `action_low` and `action_high`".into(),
                    );
                };
                for (field, bound) in [("action_low", &low), ("action_high", &high)] {
                    if bound.len() != file.action_dim || bound.iter().any(|x| !x.is_finite()) {
                        let message = format!("{bound:?}: need {} finite numbers", file.action_dim);
                        return bad(field, message);
                    }
                }
                if low.iter().zip(&high).any(|(lo, hi)| lo > hi) {
                    return bad("action_low", "a lower bound exceeds its upper bound".into());
                }
                Ok(Self::continuous(file.observation_dim, low, high))
            }
        }
    }
}

impl From<EnvSpec> for EnvSpecFile {
    fn from(spec: EnvSpec) -> Self {
        let action_dim = spec.action_dim();
        match spec.action_space {
            ActionSpace::Box { low, high } => Self {
                observation_dim: spec.observation_dim,
                action_dim,
                action_low: Some(low),
                action_high: Some(high),
                action_space: None,
            },
            ActionSpace::Discrete { n } => Self {
                observation_dim: spec.observation_dim,
                action_dim,
                action_low: None,
                action_high: None,
                action_space: Some(ActionSpaceFile::Discrete { n }),
            },
        }
    }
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

/// A wrong-sized buffer, a bad action, or a step out of turn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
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
    #[error("action {value} is not a discrete action: expected an integer index in 0..{n}")]
    DiscreteAction { value: f32, n: usize },
}

/// A reinforcement-learning environment with its own RNG.
pub trait Env: Send {
    fn spec(&self) -> EnvSpec;

    /// Starts an episode. `Some(seed)` reseeds the environment's RNG (so the episode is a pure
    /// function of the seed); `None` continues its stream. Writes the first observation.
    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError>;

    /// Applies `action` and writes the next observation (after a terminal step: the final one).
    /// A discrete action is a one-element slice holding the index ([`ActionSpace::Discrete`]).
    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError>;
}

/// A boxed environment is one, so that one vector env can hold any task chosen at run time
/// (the Python package's).
impl<E: Env + ?Sized> Env for Box<E> {
    fn spec(&self) -> EnvSpec {
        (**self).spec()
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        (**self).reset(seed, observation)
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        (**self).step(action, observation)
    }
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
