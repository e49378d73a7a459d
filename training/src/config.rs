//! What a training run is configured by, for any task: the PPO hyper-parameters, how often and on
//! how many held-out episodes to evaluate, and the task's own `[env]` table ([`TrainConfig`]).
//! A TOML file (`train --config`) overrides the task's defaults field by field:
//!
//! ```toml
//! [ppo]
//! learning_rate = 1e-3
//! num_envs = 8
//! [evaluation]
//! every_steps = 20000
//! episodes = 100
//! ```

use knotfly_agents::PpoConfig;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use crate::values::MAX_EPISODES;

/// A task's `[env]` table: the options that shape its training environment. Any plain data type
/// with serde's derives is one; [`NoEnvOptions`] is the table of a task that has none.
pub trait EnvTable:
    Serialize + DeserializeOwned + Default + Clone + PartialEq + std::fmt::Debug + Send + Sync + 'static
{
}

impl<T> EnvTable for T where
    T: Serialize
        + DeserializeOwned
        + Default
        + Clone
        + PartialEq
        + std::fmt::Debug
        + Send
        + Sync
        + 'static
{
}

/// The `[env]` table of a task without options: any key in it is refused.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoEnvOptions {}

/// The seed of the held-out episodes `train` evaluates on to pick its best checkpoint. It differs
/// from `eval`'s default seed (1), so the reported numbers are not the ones the selection saw.
pub const VALIDATION_SEED: u64 = 1_000_003;

/// Evaluation during training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// Evaluate (and write `checkpoints/last`) every this many environment steps.
    pub every_steps: u64,
    /// Held-out episodes per evaluation (forest flights for the replanner).
    pub episodes: u64,
    /// Their seed.
    pub seed: u64,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self {
            every_steps: 20_480,
            episodes: 100,
            seed: VALIDATION_SEED,
        }
    }
}

impl EvaluationConfig {
    /// Checks the schedule: at least one held-out episode, an interval of at least one step, and
    /// neither above its maximum.
    pub fn validate(&self) -> Result<(), TrainConfigError> {
        if self.every_steps == 0 {
            return Err(TrainConfigError::new(
                "evaluation.every_steps",
                "must be at least 1",
            ));
        }
        if self.episodes == 0 {
            return Err(TrainConfigError::new(
                "evaluation.episodes",
                "must be at least 1",
            ));
        }
        let maxima = [
            ("evaluation.episodes", self.episodes, MAX_EPISODES),
            (
                "evaluation.every_steps",
                self.every_steps,
                knotfly_agents::config::MAX_TOTAL_STEPS,
            ),
        ];
        for (field, value, max) in maxima {
            if value > max {
                return Err(TrainConfigError::new(
                    field,
                    format!("{value} is above the maximum {max}"),
                ));
            }
        }
        Ok(())
    }
}

/// Everything `train` is configured by: PPO, the evaluation schedule and the task's `[env]`
/// table `E`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default, bound = "E: EnvTable")]
pub struct TrainConfig<E> {
    pub ppo: PpoConfig,
    pub evaluation: EvaluationConfig,
    pub env: E,
}

/// A configuration value `train` cannot use (the PPO fields have their own
/// [`knotfly_agents::ConfigError`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config field `{field}`: {message}")]
pub struct TrainConfigError {
    pub field: &'static str,
    pub message: String,
}

impl TrainConfigError {
    pub fn new(field: &'static str, message: impl Into<String>) -> Self {
        Self {
            field,
            message: message.into(),
        }
    }
}

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Toml { path: PathBuf, message: String },
}

impl<E: EnvTable> TrainConfig<E> {
    /// The task defaults overridden by the TOML file at `path`: fields the file names replace the
    /// defaults, the others stay. Syntax errors, unknown fields and wrong types are reported with
    /// the file's line and column.
    pub fn from_file(defaults: &Self, path: &Path) -> Result<Self, ConfigFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_toml(defaults, &text).map_err(|message| ConfigFileError::Toml {
            path: path.into(),
            message,
        })
    }

    /// [`TrainConfig::from_file`] on a string.
    pub fn from_toml(defaults: &Self, text: &str) -> Result<Self, String> {
        // Deserialising the text alone finds every error with its position.
        toml::from_str::<Self>(text).map_err(|e| e.to_string())?;
        let overrides: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let mut merged = toml::Table::try_from(defaults).map_err(|e| e.to_string())?;
        merge(&mut merged, overrides);
        toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())
    }
}

/// Overlays `overrides` onto `base`, table by table.
fn merge(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Options {
        kind: String,
        weight: f64,
    }

    impl Default for Options {
        fn default() -> Self {
            Self {
                kind: "repair".into(),
                weight: 1.0,
            }
        }
    }

    fn defaults() -> TrainConfig<Options> {
        TrainConfig {
            ppo: PpoConfig {
                learning_rate: 1e-3,
                ..PpoConfig::default()
            },
            ..TrainConfig::default()
        }
    }

    #[test]
    fn toml_overrides_only_the_fields_it_names() {
        let defaults = defaults();
        let text = "[ppo]\nlearning_rate = 0.01\n[env]\nweight = 2.0\n";
        let cfg = TrainConfig::from_toml(&defaults, text).unwrap();
        assert_eq!(cfg.ppo.learning_rate, 0.01);
        assert_eq!(cfg.ppo.gamma, defaults.ppo.gamma);
        assert_eq!(cfg.evaluation, defaults.evaluation);
        assert_eq!((cfg.env.kind.as_str(), cfg.env.weight), ("repair", 2.0));
    }

    #[test]
    fn toml_errors_name_the_line() {
        let defaults = defaults();
        let err = TrainConfig::from_toml(&defaults, "[ppo]\nlearning_rate = 0.01\nbogus = 3\n")
            .unwrap_err();
        assert!(err.contains("line 3") && err.contains("bogus"), "{err}");
        let err = TrainConfig::from_toml(&defaults, "[ppo]\nnum_envs = \"four\"\n").unwrap_err();
        assert!(err.contains("line 2"), "{err}");
        let err = TrainConfig::from_toml(&defaults, "[env]\nkind = 3\n").unwrap_err();
        assert!(err.contains("line 2") && err.contains("kind"), "{err}");
    }

    #[test]
    fn a_task_without_options_refuses_any_env_key() {
        let defaults = TrainConfig::<NoEnvOptions>::default();
        assert!(TrainConfig::from_toml(&defaults, "[env]\n").is_ok());
        let err = TrainConfig::from_toml(&defaults, "[env]\nreplanner_episodes = \"repair\"\n")
            .unwrap_err();
        assert!(err.contains("unknown field `replanner_episodes`"), "{err}");
    }

    #[test]
    fn the_evaluation_schedule_is_checked_by_field() {
        let zero = EvaluationConfig {
            episodes: 0,
            ..EvaluationConfig::default()
        };
        assert_eq!(zero.validate().unwrap_err().field, "evaluation.episodes");
        let huge = EvaluationConfig {
            every_steps: u64::MAX,
            ..EvaluationConfig::default()
        };
        assert_eq!(huge.validate().unwrap_err().field, "evaluation.every_steps");
        assert!(EvaluationConfig::default().validate().is_ok());
    }
}
