//! The interface between a replan and whatever chooses its relocation ([`Relocator`]): the
//! learned policy or a baseline. [`replan`](fn@super::replan) asks it; [`super::fly`] passes it on.

use super::Decision;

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
}
