//! A trained horizon-decision policy served in flight ([`HorizonPolicy`]): at each conflict it
//! sets up the horizon decision (`knotfly_envs::replanner::horizon::HorizonDecision`), observes
//! it, chooses the clusters' sides on the fast inference path, and proposes the plan of that
//! action (the sides' plan, polished where the exact check rejects it). A *repair* policy
//! (trained on repair episodes) proposes the decision's origin, and its own plan as the
//! [`Planner::fallback`] that the replan asks for only where the exact check rejects the
//! origin, as it was trained: the replan's own check is the only one the origin gets.

use crate::checkpoint::CheckpointError;
use crate::{CheckpointMeta, FastPolicy, pretrained};
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::horizon::HorizonDecision;
use knotfly_envs::replanner::horizon::decision::{ACTION_DIM, observation_dim};
use knotfly_envs::replanner::{
    ConfigError, DecisionKind, PlanOutcome, PlanRequest, Planner, ReplanError, ReplannerConfig,
    ReplannerPreset, UnknownPreset, replan_with,
};
use std::path::{Path, PathBuf};

/// Why a checkpoint cannot serve the horizon decision.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HorizonPolicyError {
    #[error(
        "the checkpoint acts in the {found} decision, not the horizon decision (train it with `--decision horizon`)"
    )]
    WrongDecision { found: String },
    #[error("the checkpoint's {what} has {found} components; the horizon decision has {expected}")]
    Dimension {
        what: &'static str,
        expected: usize,
        found: usize,
    },
}

/// The decision a checkpoint was trained for (the knot decision where it does not say).
pub fn checkpoint_decision(meta: &CheckpointMeta) -> Result<DecisionKind, String> {
    match meta.decision.as_deref() {
        None => Ok(DecisionKind::Knot),
        Some(name) => DecisionKind::from_name(name).ok_or_else(|| name.to_string()),
    }
}

/// A horizon-decision policy as a [`Planner`] (module docs).
#[derive(Debug, Clone)]
pub struct HorizonPolicy {
    policy: FastPolicy,
    observation: Vec<f32>,
    action: Vec<f32>,
    /// The decision whose origin the last [`Planner::plans`] proposed, for its fallback.
    pending: Option<HorizonDecision>,
}

impl HorizonPolicy {
    /// Serves `policy`, which must have been trained in the horizon decision.
    pub fn new(policy: FastPolicy) -> Result<Self, HorizonPolicyError> {
        let meta = policy.meta();
        if meta.decision.as_deref() != Some(DecisionKind::Horizon.name()) {
            return Err(HorizonPolicyError::WrongDecision {
                found: meta
                    .decision
                    .clone()
                    .unwrap_or_else(|| DecisionKind::Knot.name().into()),
            });
        }
        let dims = [
            ("observation", observation_dim(), policy.observation_dim()),
            ("action", ACTION_DIM, policy.action_dim()),
        ];
        for (what, expected, found) in dims {
            if expected != found {
                return Err(HorizonPolicyError::Dimension {
                    what,
                    expected,
                    found,
                });
            }
        }
        Ok(Self {
            policy,
            observation: vec![0.0; observation_dim()],
            action: vec![0.0; ACTION_DIM],
            pending: None,
        })
    }

    pub fn policy(&self) -> &FastPolicy {
        &self.policy
    }

    /// Whether the policy acts only where the decision's origin fails.
    pub fn repairs(&self) -> bool {
        self.policy.meta().repair
    }

    /// The policy's plan for `decision` (its mean action); `origin_rejected` when the exact
    /// check has already rejected the origin, so that an action that flips no side goes
    /// straight to the polish.
    fn propose(&mut self, decision: &HorizonDecision, origin_rejected: bool) -> Option<Trajectory> {
        decision.observe(&mut self.observation).ok()?;
        self.policy
            .act_into(&self.observation, &mut self.action)
            .ok()?;
        decision
            .decide_knowing(&self.action, origin_rejected)
            .ok()
            .map(|(plan, _)| plan)
    }
}

impl Planner for HorizonPolicy {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        self.pending = None;
        let Ok(decision) = HorizonDecision::new(request) else {
            return Vec::new();
        };
        if !self.repairs() {
            return self.propose(&decision, false).into_iter().collect();
        }
        let origin = decision.plan(&[0.0; ACTION_DIM]);
        self.pending = Some(decision);
        origin.into_iter().collect()
    }

    fn fallback(&mut self, _request: &PlanRequest<'_>) -> Vec<Trajectory> {
        match self.pending.take() {
            Some(decision) => self.propose(&decision, true).into_iter().collect(),
            None => Vec::new(),
        }
    }
}

/// A horizon-decision policy with the preset it was trained on, ready to replan: the embedding
/// API of the horizon decision, as [`super::Replanner`] is the knot decision's.
#[derive(Debug, Clone)]
pub struct HorizonReplanner {
    config: ReplannerConfig,
    planner: HorizonPolicy,
    name: String,
}

/// Why a horizon replanner could not be built.
#[derive(Debug, thiserror::Error)]
pub enum HorizonReplannerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: field `preset`: {source}")]
    ReplannerPreset {
        path: PathBuf,
        source: UnknownPreset,
    },
    #[error("{path}: {source}")]
    Policy {
        path: PathBuf,
        source: HorizonPolicyError,
    },
    #[error("no horizon-decision policy is shipped for preset `{0}` (it keeps the knot decision)")]
    NotShipped(&'static str),
    #[error("invalid replanner config: {0}")]
    Config(#[from] ConfigError),
}

impl HorizonReplanner {
    /// A trained horizon-decision policy on the fast inference path, with its preset's world
    /// (the horizon decision). `dir` names the checkpoint in errors and reports.
    pub fn from_policy(policy: FastPolicy, dir: &Path) -> Result<Self, HorizonReplannerError> {
        let path = dir.join("policy.json");
        let preset: ReplannerPreset = policy
            .meta()
            .preset
            .clone()
            .unwrap_or_default()
            .parse()
            .map_err(|source| HorizonReplannerError::ReplannerPreset {
                path: path.clone(),
                source,
            })?;
        let config = ReplannerConfig {
            decision: DecisionKind::Horizon,
            ..preset.config()
        };
        config.validate()?;
        let planner = HorizonPolicy::new(policy)
            .map_err(|source| HorizonReplannerError::Policy { path, source })?;
        Ok(Self {
            config,
            planner,
            name: dir.display().to_string(),
        })
    }

    /// Loads the trained horizon-decision policy in checkpoint directory `dir`.
    pub fn load(dir: &Path) -> Result<Self, HorizonReplannerError> {
        Self::from_policy(FastPolicy::load(dir, "replanner")?, dir)
    }

    /// The shipped horizon-decision policy (`policies/pretrained/replanner-horizon`, `default`
    /// preset).
    pub fn default_policy() -> Result<Self, HorizonReplannerError> {
        let shipped = pretrained::replanner_horizon(ReplannerPreset::Default).ok_or(
            HorizonReplannerError::NotShipped(ReplannerPreset::Default.name()),
        )?;
        let mut replanner =
            Self::from_policy(FastPolicy::new(&shipped.checkpoint()?), &shipped.dir())?;
        replanner.name = format!("horizon decision ({})", shipped.name);
        Ok(replanner)
    }

    pub fn config(&self) -> &ReplannerConfig {
        &self.config
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The policy as a plan-level planner.
    pub fn planner(&self) -> &HorizonPolicy {
        &self.planner
    }

    /// One replan of `plan` at normalised time `u_now` against the obstacles sensed so far
    /// ([`replan_with`]): [`PlanOutcome::Clear`], a new plan that passed the plan-level check,
    /// or the unchanged plan with the reason. Invalid input is a typed [`ReplanError`]; nothing
    /// panics.
    pub fn replan(
        &mut self,
        plan: &Trajectory,
        u_now: f64,
        sensed: &[Obstacle],
    ) -> Result<PlanOutcome, ReplanError> {
        replan_with(&self.config, plan, u_now, sensed, &mut self.planner)
    }
}
