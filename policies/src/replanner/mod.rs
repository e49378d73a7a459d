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
//! direct check of the new spline accepted every constraint. A trained policy proposes
//! [`DEFAULT_CANDIDATES`] candidates per replan, its mean and samples of its Gaussian, and the
//! best that passes the check flies ([`search`], policy-guided search;
//! [`Replanner::with_search`] sets K, 1 for the policy alone). The shipped policies are *repair*
//! policies ([`crate::checkpoint::CheckpointMeta::repair`]): the replan flies the action origin
//! (the smooth push) when the check accepts it and asks the policy only when it does not.
//!
//! Beyond the knot decision, [`Horizon`] optimises every control point of the sensed horizon,
//! [`Ceiling`] plans a whole crossing knowing every obstacle, and [`ClRrt`] grows closed-loop
//! RRT* over the sensed obstacles (the thesis's comparison); all three are plan-level
//! [`knotfly_envs::replanner::Planner`]s, called through
//! [`fn@knotfly_envs::replanner::replan_with`], whose plan-level check accepts a plan before it
//! is returned (docs/replanner.md, "Planning past the knot decision's cap").

pub mod baselines;
pub mod ceiling;
pub mod cl_rrt;
pub mod horizon;
pub mod learned_horizon;
pub mod search;

pub use baselines::{Heuristic, Oracle, OracleConfig, OracleObjective, SmoothHeuristic};
pub use ceiling::Ceiling;
pub use cl_rrt::{ClRrt, ClRrtError, ClRrtSettings};
pub use horizon::{Horizon, HorizonError, HorizonSettings};
pub use learned_horizon::{
    HorizonPolicy, HorizonPolicyError, HorizonReplanner, HorizonReplannerError, checkpoint_decision,
};
pub use search::{DEFAULT_CANDIDATES, MAX_CANDIDATES, PolicySearch, SearchError, SearchSettings};

use crate::checkpoint::CheckpointError;
use crate::fast_mlp::FastPolicy;
use crate::pretrained;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::{
    ConfigError, DecisionKind, Relocator, ReplanError, ReplanOutcome, ReplannerConfig,
    ReplannerPreset, UnknownPreset, observation, replan,
};
use std::path::{Path, PathBuf};

/// Why a replanner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ReplannerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: field `preset`: {source}")]
    ReplannerPreset {
        path: PathBuf,
        source: UnknownPreset,
    },
    #[error(
        "{path}: the policy has observation/action dimensions {found:?}, the `{preset}` preset needs {expected:?}"
    )]
    Dimensions {
        path: PathBuf,
        preset: ReplannerPreset,
        found: (usize, usize),
        expected: (usize, usize),
    },
    #[error("invalid replanner config: {0}")]
    Config(#[from] ConfigError),
    #[error("policy-guided search: {0}")]
    Search(#[from] SearchError),
    #[error("`{name}` is no trained policy: only a policy proposes candidates to search")]
    SearchNeedsPolicy { name: String },
    #[error("{path}: the policy acts in the horizon decision: load it with `HorizonReplanner`")]
    HorizonDecision { path: PathBuf },
}

/// A preset and a relocator, ready to replan.
pub struct Replanner {
    config: ReplannerConfig,
    relocator: Relocating,
    name: String,
    observation: Vec<f32>,
}

/// Who relocates: a trained policy with its search, or anything else.
enum Relocating {
    Policy(Box<PolicySearch>),
    Other(Box<dyn Relocator + Send>),
}

impl Relocating {
    fn as_dyn(&mut self) -> &mut dyn Relocator {
        match self {
            Relocating::Policy(search) => search.as_mut(),
            Relocating::Other(relocator) => relocator.as_mut(),
        }
    }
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
        Ok(Self::with_relocating(
            config,
            Relocating::Other(Box::new(relocator)),
            name,
        ))
    }

    /// The knot decision's replanner: `config` in the knot decision, whatever its preset's.
    fn with_relocating(config: ReplannerConfig, relocator: Relocating, name: &str) -> Self {
        let config = config.with_decision(DecisionKind::Knot);
        Self {
            observation: vec![0.0; config.observation_dim()],
            config,
            relocator,
            name: name.into(),
        }
    }

    /// The push-away baseline on a preset.
    pub fn heuristic(preset: ReplannerPreset) -> Self {
        Self::baseline(preset, Box::new(Heuristic), "heuristic")
    }

    /// The search oracle on a preset (slow: thousands of constraint checks per replan).
    pub fn oracle(preset: ReplannerPreset) -> Self {
        Self::baseline(preset, Box::new(Oracle::default()), "oracle")
    }

    fn baseline(preset: ReplannerPreset, relocator: Box<dyn Relocator + Send>, name: &str) -> Self {
        Self::with_relocating(preset.config(), Relocating::Other(relocator), name)
    }

    /// A trained policy on the fast inference path, with the preset it was trained on, searching
    /// [`DEFAULT_CANDIDATES`] candidates per replan ([`Replanner::with_search`]).
    pub fn from_policy(policy: FastPolicy, dir: &Path) -> Result<Self, ReplannerError> {
        if policy.meta().decision.as_deref() == Some(DecisionKind::Horizon.name()) {
            return Err(ReplannerError::HorizonDecision {
                path: dir.join("policy.json"),
            });
        }
        let preset_name = policy.meta().preset.clone().unwrap_or_default();
        let preset: ReplannerPreset =
            preset_name
                .parse()
                .map_err(|source| ReplannerError::ReplannerPreset {
                    path: dir.join("policy.json"),
                    source,
                })?;
        let config = preset.config().with_decision(DecisionKind::Knot);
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
        config.validate()?;
        let search = PolicySearch::new(policy, SearchSettings::default())?;
        Ok(Self::with_relocating(
            config,
            Relocating::Policy(Box::new(search)),
            &dir.display().to_string(),
        ))
    }

    /// The same policy searching as `settings` say (K = 1: the policy's mean action alone).
    /// Refused for a baseline, and for K outside 1..=[`MAX_CANDIDATES`].
    pub fn with_search(mut self, settings: SearchSettings) -> Result<Self, ReplannerError> {
        let Relocating::Policy(search) = self.relocator else {
            return Err(ReplannerError::SearchNeedsPolicy { name: self.name });
        };
        let policy = search.policy().clone();
        self.relocator = Relocating::Policy(Box::new(PolicySearch::new(policy, settings)?));
        Ok(self)
    }

    /// [`Replanner::with_search`] with `k` candidates and the other settings as they are.
    pub fn with_candidates(self, k: usize) -> Result<Self, ReplannerError> {
        let settings = self.search().copied().unwrap_or_default();
        self.with_search(settings.with_candidates(k))
    }

    /// The same relocator with its replans held `budget_m` metres farther from every obstacle
    /// than the preset's d_safe (the tracking error budget of docs/stack.md). A negative or
    /// non-finite budget is a typed error.
    pub fn with_error_budget(mut self, budget_m: f64) -> Result<Self, ReplannerError> {
        if !(budget_m.is_finite() && budget_m >= 0.0) {
            return Err(ReplannerError::Config(ConfigError {
                field: "error_budget",
                value: budget_m,
                requirement: "must be finite and at least 0".into(),
            }));
        }
        self.config.safety_margin += budget_m;
        self.config.validate()?;
        Ok(self)
    }

    /// A policy's search settings (`None` for a baseline).
    pub fn search(&self) -> Option<&SearchSettings> {
        match &self.relocator {
            Relocating::Policy(search) => Some(search.settings()),
            Relocating::Other(_) => None,
        }
    }

    /// Starts the candidates' sample streams again from `seed` (for instance at each new
    /// flight): the same seed and the same calls give the same plans. Nothing for a baseline.
    pub fn reseed(&mut self, seed: u64) {
        if let Relocating::Policy(search) = &mut self.relocator {
            search.reseed(seed);
        }
    }

    /// Loads the trained replanner in checkpoint directory `dir`.
    pub fn load(dir: &Path) -> Result<Self, ReplannerError> {
        Self::from_policy(FastPolicy::load(dir, "replanner")?, dir)
    }

    /// The shipped policy for the `default` preset (`policies/pretrained/replanner-default`).
    pub fn default_policy() -> Result<Self, ReplannerError> {
        Self::default_policy_for(ReplannerPreset::Default)
    }

    /// The shipped policy for `preset`.
    pub fn default_policy_for(preset: ReplannerPreset) -> Result<Self, ReplannerError> {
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
            self.relocator.as_dyn(),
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
        self.relocator.as_dyn().relocate(decision, observation)
    }

    fn repairs(&self) -> bool {
        match &self.relocator {
            Relocating::Policy(search) => search.repairs(),
            Relocating::Other(relocator) => relocator.repairs(),
        }
    }

    fn candidates(
        &mut self,
        decision: &knotfly_envs::replanner::Decision,
        observation: &[f32],
    ) -> knotfly_envs::replanner::Candidates {
        self.relocator.as_dyn().candidates(decision, observation)
    }
}
