//! Policy-guided search at serving (SPEC §13; docs/replanner.md, "Policy-guided search"): a
//! trained policy proposes its mean action and K − 1 samples of its own Gaussian, the replan
//! checks each one exactly ([`knotfly_envs::replanner::Decision::score_plan`]) and flies the
//! best that passes ([`Candidates`]). The policy's distribution is where it learned feasible
//! relocations lie, so a handful of exact checks recovers part of what the search oracle finds
//! with about a thousand. Where none passes, Newton steps on the constraint excess from the
//! policy's mean recover most of the rest ([`SearchSettings::newton_steps`]).
//!
//! The samples are deterministic: replan r of a [`PolicySearch`] draws them from the stream
//! `derive(seed, r)` ([`knotfly_envs::seeding::derive`]), r counting the replans that asked the
//! policy since the search was made or [`PolicySearch::reseed`]ed. `eval replanner` gives each
//! flight its own seed, derived from the run seed and the episode, so a result does not depend on
//! the thread count. With K = 1 the search is the policy alone, exactly.

use crate::FastPolicy;
use knotfly_envs::replanner::{Candidates, Decision, Objective, Relocator};
use knotfly_envs::seeding::derive;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

/// The most candidates one replan may check.
pub const MAX_CANDIDATES: usize = 64;

/// The most Newton steps one replan may take ([`SearchSettings::newton_steps`]).
pub const MAX_NEWTON_STEPS: usize = 32;

/// Candidates per replan that `eval replanner` and [`crate::Replanner`] use unless told
/// otherwise, the first that passes flown (docs/replanner.md, "Policy-guided search": the
/// highest success within the latency rule).
pub const DEFAULT_CANDIDATES: usize = 8;

/// How a trained policy's candidates are drawn and chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSettings {
    /// K: the policy's mean and K − 1 samples of its Gaussian, 1..=[`MAX_CANDIDATES`].
    pub candidates: usize,
    /// Which passing candidate flies.
    pub ranking: Objective,
    /// Stop checking at the first passing candidate with at least this safety margin
    /// ([`knotfly_envs::replanner::Evaluation::safety_margin`]); `None` checks all K.
    pub stop_margin: Option<f64>,
    /// The samples' standard deviation in units of the policy's own σ (1: its Gaussian).
    pub spread: f32,
    /// Where no candidate passes: up to this many Newton steps toward the feasible set from the
    /// policy's mean ([`knotfly_envs::replanner::Decision::newton_repair`]), the result checked
    /// as one more candidate; 0..=[`MAX_NEWTON_STEPS`].
    pub newton_steps: usize,
    /// The seed of the samples' streams.
    pub seed: u64,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            candidates: DEFAULT_CANDIDATES,
            ranking: Objective::Reward,
            // The first candidate that passes flies.
            stop_margin: Some(0.0),
            spread: 1.0,
            newton_steps: 0,
            seed: 0,
        }
    }
}

/// Settings a search refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SearchError {
    #[error("candidates = {0}: a replan checks 1..={MAX_CANDIDATES} candidates")]
    Candidates(usize),
    #[error("stop margin = {0}: it must be finite")]
    StopMargin(f64),
    #[error("spread = {0}: it must be finite and positive")]
    Spread(f32),
    #[error("newton steps = {0}: a replan takes 0..={MAX_NEWTON_STEPS}")]
    NewtonSteps(usize),
    #[error(
        "candidates = {0}: sampling needs a Gaussian policy with a state-independent σ, this one has discrete actions or gSDE's state-dependent σ"
    )]
    NotGaussian(usize),
}

impl SearchSettings {
    /// The settings with `k` candidates.
    pub fn with_candidates(self, k: usize) -> Self {
        Self {
            candidates: k,
            ..self
        }
    }

    pub fn validate(&self) -> Result<(), SearchError> {
        if !(1..=MAX_CANDIDATES).contains(&self.candidates) {
            return Err(SearchError::Candidates(self.candidates));
        }
        if let Some(m) = self.stop_margin.filter(|m| !m.is_finite()) {
            return Err(SearchError::StopMargin(m));
        }
        if !(self.spread.is_finite() && self.spread > 0.0) {
            return Err(SearchError::Spread(self.spread));
        }
        if self.newton_steps > MAX_NEWTON_STEPS {
            return Err(SearchError::NewtonSteps(self.newton_steps));
        }
        Ok(())
    }
}

/// A trained policy that proposes K candidates per replan.
#[derive(Debug, Clone)]
pub struct PolicySearch {
    policy: FastPolicy,
    settings: SearchSettings,
    /// Replans that asked the policy since the last (re)seed: the index of the next stream.
    replans: u64,
}

impl PolicySearch {
    pub fn new(policy: FastPolicy, settings: SearchSettings) -> Result<Self, SearchError> {
        settings.validate()?;
        if settings.candidates > 1 && policy.action_std().len() != policy.action_dim() {
            return Err(SearchError::NotGaussian(settings.candidates));
        }
        Ok(Self {
            policy,
            settings,
            replans: 0,
        })
    }

    pub fn settings(&self) -> &SearchSettings {
        &self.settings
    }

    pub fn policy(&self) -> &FastPolicy {
        &self.policy
    }

    /// Starts the sample streams again from `seed` (a new flight).
    pub fn reseed(&mut self, seed: u64) {
        self.settings.seed = seed;
        self.replans = 0;
    }
}

impl Relocator for PolicySearch {
    fn relocate(&mut self, decision: &Decision, observation: &[f32]) -> Vec<f32> {
        self.policy.relocate(decision, observation)
    }

    fn repairs(&self) -> bool {
        self.policy.repairs()
    }

    /// The mean first, then K − 1 draws of N(mean, (spread·σ)²) clipped to the action's bounds.
    fn candidates(&mut self, decision: &Decision, observation: &[f32]) -> Candidates {
        let mean = self.policy.relocate(decision, observation);
        let s = self.settings;
        let mut actions = Vec::with_capacity(s.candidates);
        if s.candidates > 1 {
            let mut rng = StdRng::seed_from_u64(derive(s.seed, self.replans));
            let std = self.policy.action_std();
            let (low, high) = self.policy.action_bounds();
            for _ in 1..s.candidates {
                let sample = (0..mean.len())
                    .map(|i| {
                        let z: f32 = StandardNormal.sample(&mut rng);
                        (mean[i] + s.spread * std[i] * z).clamp(low[i], high[i])
                    })
                    .collect();
                actions.push(sample);
            }
        }
        self.replans += 1;
        actions.insert(0, mean);
        Candidates {
            actions,
            ranking: s.ranking,
            stop_margin: s.stop_margin,
            newton_steps: s.newton_steps,
        }
    }
}
