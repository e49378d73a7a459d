//! The interface between a replan and whatever chooses its relocation ([`Relocator`]): the
//! learned policy or a baseline. [`replan`](fn@super::replan) asks it; [`super::fly`] passes it on.
//!
//! A relocator proposes one action, or several ([`Relocator::candidates`]): the replan checks
//! each one exactly ([`super::Decision::score_plan`]) and flies the best that passes by the
//! candidates' [`Objective`]; where none passes, it may take Newton steps toward the feasible
//! set from the first (policy-guided search, docs/replanner.md).

use super::{Decision, Evaluation};

/// Anything that chooses a relocation for a decision: the learned policy or a baseline.
pub trait Relocator {
    /// The action (vehicle frame, components in [−1, 1]; larger values are clipped) for a decision
    /// and its observation ([`super::observation::write`]).
    fn relocate(&mut self, decision: &Decision, observation: &[f32]) -> Vec<f32>;

    /// Whether this is a *repair* relocator ([`super::EpisodeKind::Repair`]): a replan then
    /// flies the action origin when the check accepts it and asks the relocator only when the
    /// check rejects it.
    fn repairs(&self) -> bool {
        false
    }

    /// The actions a replan checks for this decision, in order, and how it picks among those
    /// that pass. By default one: [`Relocator::relocate`]'s.
    fn candidates(&mut self, decision: &Decision, observation: &[f32]) -> Candidates {
        Candidates::one(self.relocate(decision, observation))
    }
}

/// What a search maximises among feasible relocations: the oracle's objective, and how a
/// replan ranks a relocator's [`Candidates`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The reward (3.39): −agility cost. The best any policy could score.
    #[default]
    Reward,
    /// The safety margin ([`Evaluation::safety_margin`]), ties broken by the agility cost: the
    /// relocation farthest inside the feasible set.
    Margin,
}

impl Objective {
    /// The score of a feasible relocation (higher is better).
    pub fn score(self, evaluation: &Evaluation) -> f64 {
        match self {
            Objective::Reward => -evaluation.agility_cost,
            Objective::Margin => evaluation.safety_margin() - 1e-3 * evaluation.agility_cost,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Objective::Reward => "reward",
            Objective::Margin => "margin",
        }
    }
}

/// The actions a relocator proposes for one decision ([`Relocator::candidates`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    /// Checked in this order; the first is the relocator's own choice, which a replan reports
    /// when none passes.
    pub actions: Vec<Vec<f32>>,
    /// Which passing candidate flies: the one with the highest [`Objective::score`] (the first
    /// of equals).
    pub ranking: Objective,
    /// Stop checking at the first passing candidate whose [`Evaluation::safety_margin`] is at
    /// least this (`None`: check them all).
    pub stop_margin: Option<f64>,
    /// Where none passes: up to this many Newton steps toward the feasible set from the first
    /// ([`Decision::newton_repair`]), and the result checked as one more candidate (0: none).
    pub newton_steps: usize,
}

impl Candidates {
    /// One action, nothing to rank.
    pub fn one(action: Vec<f32>) -> Self {
        Self {
            actions: vec![action],
            ranking: Objective::Reward,
            stop_margin: None,
            newton_steps: 0,
        }
    }
}
