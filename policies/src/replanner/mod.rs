//! The replanner, ready to embed in a flight stack (docs/replanner.md, thesis Alg. 4).
//!
//! ```no_run
//! use knotfly_policies::Replanner;
//! # fn fly(plan: knotfly_envs::bspline::Trajectory, u_now: f64,
//! #        sensed: &[knotfly_envs::forest::Obstacle]) -> Result<(), Box<dyn std::error::Error>> {
//! let mut replanner = Replanner::default_policy()?; // or Replanner::load(dir), ::oracle(preset)
//! match replanner.replan(&plan, u_now, sensed)? {
//!     knotfly_envs::replanner::ReplanOutcome::Replanned { plan, relocation } => { /* fly it */ }
//!     other => { /* clear, or no feasible relocation: keep the plan */ }
//! }
//! # Ok(()) }
//! ```
//!
//! A [`Replanner`] is a preset's numbers plus anything that relocates control points (a
//! [`Relocator`]): a trained policy on the fast path ([`crate::FastPolicy`]), or one of the
//! baselines of [`baselines`] ([`Heuristic`], [`Oracle`]) — the same interface the closed-loop
//! flight and `eval` use, so they swap freely. Every call goes detect → insert → relocate →
//! check ([`fn@knotfly_envs::replanner::replan`]): a plan is returned as feasible only after a
//! direct check of the new spline accepted every constraint. The shipped policies are *repair*
//! policies ([`crate::checkpoint::CheckpointMeta::repair`]): the replan flies the action origin
//! (the smooth push) when the check accepts it and asks the policy only when it does not.

pub mod baselines;

pub use baselines::{Heuristic, Oracle, OracleConfig, OracleObjective, SmoothHeuristic};

use crate::checkpoint::CheckpointError;
use crate::fast_mlp::FastPolicy;
use crate::pretrained;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::{
    ConfigError, Preset, Relocator, ReplanError, ReplanOutcome, ReplannerConfig, UnknownPreset,
    observation, replan,
};
use std::path::{Path, PathBuf};

/// Why a replanner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ReplannerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: field `preset`: {source}")]
    Preset {
        path: PathBuf,
        source: UnknownPreset,
    },
    #[error(
        "{path}: the policy has observation/action dimensions {found:?}, the `{preset}` preset needs {expected:?}"
    )]
    Dimensions {
        path: PathBuf,
        preset: Preset,
        found: (usize, usize),
        expected: (usize, usize),
    },
    #[error("invalid replanner config: {0}")]
    Config(#[from] ConfigError),
}

/// A preset and a relocator, ready to replan.
pub struct Replanner {
    config: ReplannerConfig,
    relocator: Box<dyn Relocator + Send>,
    name: String,
    observation: Vec<f32>,
}

impl std::fmt::Debug for Replanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replanner")
            .field("name", &self.name)
            .field("preset", &self.config.preset)
            .finish_non_exhaustive()
    }
}

impl Replanner {
    /// Any relocator on a validated configuration; `name` is what reports call it.
    pub fn new(
        config: ReplannerConfig,
        relocator: impl Relocator + Send + 'static,
        name: &str,
    ) -> Result<Self, ReplannerError> {
        config.validate()?;
        Ok(Self {
            observation: vec![0.0; config.observation_dim()],
            config,
            relocator: Box::new(relocator),
            name: name.to_string(),
        })
    }

    /// The push-away baseline on a preset.
    pub fn heuristic(preset: Preset) -> Self {
        Self::baseline(preset, Box::new(Heuristic), "heuristic")
    }

    /// The search oracle on a preset (slow: thousands of constraint checks per replan).
    pub fn oracle(preset: Preset) -> Self {
        Self::baseline(preset, Box::new(Oracle::default()), "oracle")
    }

    fn baseline(preset: Preset, relocator: Box<dyn Relocator + Send>, name: &str) -> Self {
        let config = preset.config();
        Self {
            observation: vec![0.0; config.observation_dim()],
            config,
            relocator,
            name: name.into(),
        }
    }

    /// A trained policy on the fast inference path, with the preset it was trained on.
    pub fn from_policy(policy: FastPolicy, dir: &Path) -> Result<Self, ReplannerError> {
        let preset_name = policy.meta().preset.clone().unwrap_or_default();
        let preset: Preset = preset_name
            .parse()
            .map_err(|source| ReplannerError::Preset {
                path: dir.join("policy.json"),
                source,
            })?;
        let config = preset.config();
        // A repair policy also sees the repair block after the task's observation.
        let repair = if policy.meta().repair {
            observation::repair_dimension(config.action_dim())
        } else {
            0
        };
        let expected = (config.observation_dim() + repair, config.action_dim());
        let found = (policy.observation_dim(), policy.action_dim());
        if found != expected {
            return Err(ReplannerError::Dimensions {
                path: dir.join("policy.json"),
                preset,
                found,
                expected,
            });
        }
        Self::new(config, policy, &dir.display().to_string())
    }

    /// Loads the trained replanner in checkpoint directory `dir`.
    pub fn load(dir: &Path) -> Result<Self, ReplannerError> {
        Self::from_policy(FastPolicy::load(dir, "replanner")?, dir)
    }

    /// The shipped policy for the `default` preset (`policies/pretrained/replanner-default`).
    pub fn default_policy() -> Result<Self, ReplannerError> {
        Self::default_policy_for(Preset::Default)
    }

    /// The shipped policy for `preset`.
    pub fn default_policy_for(preset: Preset) -> Result<Self, ReplannerError> {
        let shipped = pretrained::replanner(preset);
        let policy = FastPolicy::new(&shipped.checkpoint()?);
        let mut replanner = Self::from_policy(policy, &shipped.dir())?;
        replanner.name = format!("default ({})", shipped.name);
        Ok(replanner)
    }

    pub fn config(&self) -> &ReplannerConfig {
        &self.config
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// One replan of `plan` at normalised time `u_now` against the obstacles sensed so far:
    /// [`ReplanOutcome::Clear`] when the remaining plan conflicts with none of them, a checked new
    /// plan, or the unchanged plan with the reason no feasible relocation was found. Invalid
    /// input (u_now outside [0, 1], a non-finite obstacle, a plan too degenerate to replan) is a
    /// typed [`ReplanError`]; nothing panics.
    pub fn replan(
        &mut self,
        plan: &Trajectory,
        u_now: f64,
        sensed: &[Obstacle],
    ) -> Result<ReplanOutcome, ReplanError> {
        replan(
            &self.config,
            plan,
            u_now,
            sensed,
            self.relocator.as_mut(),
            &mut self.observation,
        )
    }
}

impl Relocator for Replanner {
    fn relocate(
        &mut self,
        decision: &knotfly_envs::replanner::Decision,
        observation: &[f32],
    ) -> Vec<f32> {
        self.relocator.relocate(decision, observation)
    }

    fn repairs(&self) -> bool {
        self.relocator.repairs()
    }
}
