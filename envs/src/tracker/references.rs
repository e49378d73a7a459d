//! References drawn from somewhere other than [`super::trajectories`]' random splines: a
//! [`ReferenceSource`] gives each episode its whole schedule, the first reference, where the
//! vehicle starts, the box it may fly in and the replanned references that replace it on the
//! way ([`Schedule`]). The stack tracker trains on the stack's own crossings this way
//! (docs/stack.md, "The stack tracker"): each episode a replanner plans a forest crossing and
//! the vehicle follows the plan as the replanner changes it.

use super::dynamics::RigidBodyState;
use super::trajectories::TrackerTrajectory;

/// One episode's references.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// The reference the episode starts on.
    pub first: TrackerTrajectory,
    /// The vehicle's state at t = 0.
    pub start: RigidBodyState,
    /// The box 0 < x < `arena[0]`, 0 < y < `arena[1]` of this episode, metres (its height is
    /// the configuration's).
    pub arena: [f64; 2],
    /// (time s, reference): from the first step at or after each time, the episode follows that
    /// reference on the same clock. In time order.
    pub replans: Vec<(f64, TrackerTrajectory)>,
}

/// Where a [`super::TrackerEnv`] given one ([`super::TrackerEnv::with_references`]) draws each
/// episode's references. `draw` must be a function of `seed` alone, so that episodes stay a
/// function of the environment's seed.
pub trait ReferenceSource: Send + Sync {
    /// The schedule of the episode drawn from `seed`; `None` when none could be made (the
    /// environment then draws from the next seed of its stream).
    fn draw(&self, seed: u64) -> Option<Schedule>;
}
