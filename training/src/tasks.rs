//! The tasks `train` and `eval` know, with each task's tuned training defaults.
//!
//! A training configuration ([`TrainConfig`]) is the PPO hyper-parameters plus how often and on
//! how many held-out episodes to evaluate during training. A TOML file (`--config`) overrides
//! the task's defaults field by field:
//!
//! ```toml
//! [ppo]
//! learning_rate = 1e-3
//! num_envs = 8
//! [evaluation]
//! every_steps = 20000
//! episodes = 100
//! ```

use clap::ValueEnum;
use knotfly_agents::PpoConfig;
use knotfly_envs::forest::ForestConfig;
use knotfly_envs::replanner::{DecisionKind, EpisodeKind, Preset};
use knotfly_policies::checkpoint::RESIDUAL_BASES;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use crate::values::MAX_EPISODES;

/// A trainable task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Task {
    /// Gymnasium's Pendulum-v1: the sanity task for continuous actions.
    Pendulum,
    /// Gymnasium's CartPole-v1: the sanity task for discrete actions (categorical PPO).
    Cartpole,
    /// Relocate the new control point after knot insertion (thesis ch. 3).
    Replanner,
    /// Command roll and pitch to a Crazyflie following a random trajectory (thesis ch. 4).
    Tracker,
}

impl Task {
    pub fn name(self) -> &'static str {
        match self {
            Task::Pendulum => "pendulum",
            Task::Cartpole => "cartpole",
            Task::Replanner => "replanner",
            Task::Tracker => "tracker",
        }
    }

    /// The sanity task this is, if it is one.
    pub fn sanity(self) -> Option<crate::sanity::SanityTask> {
        match self {
            Task::Pendulum => Some(crate::sanity::SanityTask::Pendulum),
            Task::Cartpole => Some(crate::sanity::SanityTask::CartPole),
            Task::Replanner | Task::Tracker => None,
        }
    }

    /// Whether the task has world presets.
    pub fn has_presets(self) -> bool {
        matches!(self, Task::Replanner | Task::Tracker)
    }

    /// The shipped defaults for this task on `preset` (the replanner's length, and the
    /// tracker's residual base ([`tracker_residual_base`]), learning rate and length, are the
    /// preset's). How they were chosen
    /// is in docs/training.md ("Task defaults").
    pub fn default_config(self, preset: Preset) -> TrainConfig {
        let evaluation = EvaluationConfig::default();
        let (ppo, evaluation) = match self {
            Task::Pendulum => (
                PpoConfig {
                    total_steps: 200_000,
                    num_envs: 8,
                    num_steps: 256,
                    num_minibatches: 8,
                    learning_rate: 1e-3,
                    gamma: 0.95,
                    ..PpoConfig::default()
                },
                evaluation,
            ),
            // RL Zoo's CartPole-v1 PPO (8 envs, n_steps 32, batch 256, 20 epochs, γ 0.98,
            // λ 0.8, lr 1e-3 annealed, clip 0.2, no entropy bonus, no normalisation).
            Task::Cartpole => (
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
            Task::Replanner => (
                PpoConfig {
                    // Length is the one setting that kept paying on `default`: 102,400 /
                    // 307,200 / 1,228,800 steps fly 67.2 / 72.4 / 75.0 % of the crossings
                    // (NdArray; docs/experiments.md); a repair episode costs about 1 ms to draw,
                    // so this is ≈ 40 min on 2 cores. `thesis`, where almost no conflict has a
                    // feasible relocation, keeps 307,200 (≈ 1 min).
                    total_steps: match preset {
                        Preset::Thesis => 307_200,
                        Preset::Default => 1_228_800,
                    },
                    num_envs: 32,
                    num_steps: 64,
                    num_minibatches: 4,
                    // σ = e⁻² ≈ 0.14 of the 0.5 m action bound (≈ 7 cm): in the forest crossing a
                    // repair needs decimetres, and e⁻⁴ (≈ 1 cm, the first world's choice) explores
                    // too little (docs/experiments.md).
                    log_std_init: -2.0,
                    ..PpoConfig::default()
                },
                evaluation,
            ),
            Task::Tracker => (
                PpoConfig {
                    // On `default` the residual corrects the MPC, already close to its floor:
                    // small steps for longer learn more (lr 1e-3 / 3e-4 / 1e-4 / 5e-5 compared in
                    // docs/experiments.md). `thesis` keeps the settings `tracker-thesis` was
                    // trained with.
                    total_steps: match preset {
                        Preset::Thesis => 2_000_000,
                        Preset::Default => 3_000_000,
                    },
                    learning_rate: match preset {
                        Preset::Thesis => 3e-4,
                        Preset::Default => 5e-5,
                    },
                    num_envs: 16,
                    num_steps: 256,
                    num_minibatches: 8,
                    // σ = e⁻¹ of the residual bound (≈ 2°): exploration around the base that
                    // rarely throws the vehicle out of the box.
                    log_std_init: -1.0,
                    ..PpoConfig::default()
                },
                EvaluationConfig {
                    every_steps: 200_000,
                    episodes: 50,
                    ..evaluation
                },
            ),
        };
        let env = match self {
            Task::Tracker => EnvOptions {
                tracker_residual_bound: knotfly_policies::tracker::residual::RESIDUAL_BOUND,
                tracker_residual_base: tracker_residual_base(preset).into(),
                ..EnvOptions::default()
            },
            Task::Replanner => EnvOptions {
                replanner_episodes: EpisodeKind::Repair,
                ..EnvOptions::default()
            },
            Task::Pendulum | Task::Cartpole => EnvOptions::default(),
        };
        TrainConfig {
            ppo,
            evaluation,
            env,
        }
    }
}

/// The controller `train tracker`'s residual policy corrects on `preset`: on `thesis` the
/// attitude-model LQR (the shipped `tracker-thesis`), on `default` the constrained MPC, the best
/// classical controller there (docs/tracker.md, "The trained tracker").
pub fn tracker_residual_base(preset: Preset) -> &'static str {
    match preset {
        Preset::Thesis => knotfly_policies::checkpoint::ATTITUDE_LQR_BASE,
        Preset::Default => knotfly_policies::checkpoint::MPC_BASE,
    }
}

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

/// The thesis's reward for leaving the tracker's box.
pub const THESIS_TERMINATION_REWARD: f64 = -100.0;

/// Task options that shape the training environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvOptions {
    /// Replanner episodes: `repair` (the replanner task's default: one decision among those
    /// whose action origin the check rejects, for a policy asked only there; docs/replanner.md,
    /// "Trained policies") or `one_decision` (the thesis: any first decision, a policy asked at every
    /// replan).
    pub replanner_episodes: EpisodeKind,
    /// Tracker: the reward of the step that leaves the box (the thesis's −100, the default). A
    /// *direct* policy learns to crash under it (docs/tracker.md, "The trained tracker": a poor tracker earns ≈ −4 per
    /// step, so crashing is the cheapest way out); −1000 helps there. The residual policy trains
    /// under the thesis's value.
    pub tracker_termination_reward: f64,
    /// Tracker: 0 trains the thesis's policy, which commands roll and pitch itself; a positive
    /// value trains a residual policy whose action corrects a classical baseline by up to this
    /// many radians (docs/tracker.md, "The trained tracker"; `train tracker` uses 0.1).
    pub tracker_residual_bound: f64,
    /// Tracker: the baseline a residual policy corrects, one of
    /// [`knotfly_policies::checkpoint::RESIDUAL_BASES`] (`train tracker` uses `lqr-attitude`).
    pub tracker_residual_base: String,
    /// Replanner: the forest crossing's lengths for training, each replacing the preset's
    /// (`[env.replanner_forest]`; docs/replanner.md, "World"). `eval` flies the preset's world.
    pub replanner_forest: ForestOverrides,
    /// Replanner: the decision trained (`knot` or `horizon`; docs/replanner.md, "The horizon
    /// decision"), replacing the preset's; `--decision` sets it too.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replanner_decision: Option<DecisionKind>,
}

/// Forest-crossing lengths that replace the preset's (metres); a field left out keeps it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForestOverrides {
    /// The square's side.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side: Option<f64>,
    /// The shortest chord through the square.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_chord: Option<f64>,
    /// The start's distance from the square.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_up: Option<f64>,
    /// The goal's distance beyond the chord's exit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_out: Option<f64>,
}

impl ForestOverrides {
    /// `forest` with these fields replaced.
    pub fn apply(&self, forest: &mut ForestConfig) {
        let fields = [
            (self.side, &mut forest.side),
            (self.min_chord, &mut forest.min_chord),
            (self.run_up, &mut forest.run_up),
            (self.run_out, &mut forest.run_out),
        ];
        for (value, slot) in fields {
            if let Some(v) = value {
                *slot = v;
            }
        }
    }
}

impl Default for EnvOptions {
    fn default() -> Self {
        Self {
            replanner_episodes: EpisodeKind::OneDecision,
            tracker_termination_reward: THESIS_TERMINATION_REWARD,
            tracker_residual_bound: 0.0,
            tracker_residual_base: knotfly_policies::checkpoint::ATTITUDE_LQR_BASE.into(),
            replanner_forest: ForestOverrides::default(),
            replanner_decision: None,
        }
    }
}

/// Everything `train` is configured by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub ppo: PpoConfig,
    pub evaluation: EvaluationConfig,
    pub env: EnvOptions,
}

/// A configuration value `train` cannot use (the PPO fields have their own
/// [`knotfly_agents::ConfigError`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config field `{field}`: {message}")]
pub struct TrainConfigError {
    pub field: &'static str,
    pub message: String,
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

impl TrainConfig {
    /// Checks the evaluation and environment options: at least one held-out episode, an
    /// evaluation interval of at least one step, a finite non-negative shaping coefficient.
    pub fn validate(&self) -> Result<(), TrainConfigError> {
        let bad = |field: &'static str, message: String| Err(TrainConfigError { field, message });
        if self.evaluation.every_steps == 0 {
            return bad("evaluation.every_steps", "must be at least 1".into());
        }
        if self.evaluation.episodes == 0 {
            return bad("evaluation.episodes", "must be at least 1".into());
        }
        let maxima = [
            (
                "evaluation.episodes",
                self.evaluation.episodes,
                MAX_EPISODES,
            ),
            (
                "evaluation.every_steps",
                self.evaluation.every_steps,
                knotfly_agents::config::MAX_TOTAL_STEPS,
            ),
        ];
        for (field, value, max) in maxima {
            if value > max {
                return bad(field, format!("{value} is above the maximum {max}"));
            }
        }
        let bound = self.env.tracker_residual_bound;
        if !(bound.is_finite() && (0.0..=1.0).contains(&bound)) {
            return bad(
                "env.tracker_residual_bound",
                format!("{bound} must be in [0, 1] radians"),
            );
        }
        let base = &self.env.tracker_residual_base;
        if !RESIDUAL_BASES.contains(&base.as_str()) {
            return bad(
                "env.tracker_residual_base",
                format!("`{base}`: expected one of {RESIDUAL_BASES:?}"),
            );
        }
        let termination = self.env.tracker_termination_reward;
        if !(termination.is_finite() && termination <= 0.0) {
            return bad(
                "env.tracker_termination_reward",
                format!("{termination} must be finite and at most 0"),
            );
        }
        Ok(())
    }

    /// The task defaults overridden by the TOML file at `path`: fields the file names replace the
    /// defaults, the others stay. Syntax errors, unknown fields and wrong types are reported with
    /// the file's line and column.
    pub fn from_file(defaults: &TrainConfig, path: &Path) -> Result<TrainConfig, ConfigFileError> {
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
    pub fn from_toml(defaults: &TrainConfig, text: &str) -> Result<TrainConfig, String> {
        // Deserialising the text alone finds every error with its position.
        toml::from_str::<TrainConfig>(text).map_err(|e| e.to_string())?;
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

    #[test]
    fn toml_overrides_only_the_fields_it_names() {
        let defaults = Task::Pendulum.default_config(Preset::Default);
        let cfg = TrainConfig::from_toml(&defaults, "[ppo]\nlearning_rate = 0.01\n").unwrap();
        assert_eq!(cfg.ppo.learning_rate, 0.01);
        assert_eq!(cfg.ppo.gamma, defaults.ppo.gamma);
        assert_eq!(cfg.evaluation, defaults.evaluation);
    }

    #[test]
    fn toml_sets_the_replanner_episode_kind() {
        let defaults = Task::Replanner.default_config(Preset::Default);
        assert_eq!(defaults.env.replanner_episodes, EpisodeKind::Repair);
        let text = "[env]\nreplanner_episodes = \"one_decision\"\n";
        let cfg = TrainConfig::from_toml(&defaults, text).unwrap();
        assert_eq!(cfg.env.replanner_episodes, EpisodeKind::OneDecision);
        let unknown = TrainConfig::from_toml(&defaults, "[env]\nreplanner_episodes = \"flight\"\n");
        assert!(unknown.is_err_and(|e| e.contains("flight")));
    }

    #[test]
    fn toml_errors_name_the_line() {
        let defaults = TrainConfig::default();
        let err = TrainConfig::from_toml(&defaults, "[ppo]\nlearning_rate = 0.01\nbogus = 3\n")
            .unwrap_err();
        assert!(err.contains("line 3") && err.contains("bogus"), "{err}");
        let err = TrainConfig::from_toml(&defaults, "[ppo]\nnum_envs = \"four\"\n").unwrap_err();
        assert!(err.contains("line 2"), "{err}");
    }
}
