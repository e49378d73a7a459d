//! The stack tracker's training references (docs/stack.md, "The stack tracker"): each episode
//! the shipped `crazyflie` replanner plans a crossing of a random room, as `eval replanner`
//! flies it with the stack's d_safe, and the tracker follows the plan as the replans change it,
//! from the run-up at cruise speed, in the stack's arena.

use super::flight::{Arena, StackFailure, StackFlight, StackWorld};
use crate::replanner::Relocation;
use crate::replanner::eval::{episode_forest, with_replanning};
use crate::tracker::crash_ranked_score;
use knotfly_envs::replanner::fly_with;
use knotfly_envs::tracker::{ReferenceSource, Schedule};

/// Crossings of the stack's world planned by `relocation`, as tracker references.
pub struct StackReferences {
    pub world: StackWorld,
    pub relocation: Relocation,
}

impl StackReferences {
    /// The schedule of the crossing drawn from `seed` (the forest `eval replanner` draws as
    /// flight 0 of run `seed`), or the reason it could not be planned.
    pub fn schedule(&self, seed: u64) -> Result<Schedule, String> {
        let planning = self.world.planning();
        let forest = episode_forest(&self.world.replanner, seed, 0);
        let (agent, _) = self
            .relocation
            .agent(&planning)
            .map_err(|e| e.to_string())?;
        let report = with_replanning(agent, seed, 0, |replanning| {
            fly_with(&planning, &forest, replanning)
        })
        .map_err(|e| e.to_string())?;
        let arena = Arena::of(&forest);
        let altitude = self.world.tracker.trajectory.altitude;
        let duration = report.initial.duration();
        let mut replans = Vec::new();
        for record in &report.replans {
            if let Some(plan) = &record.after {
                let reference = arena.reference(plan, altitude).map_err(|e| e.to_string())?;
                replans.push((record.u0 * duration, reference));
            }
        }
        Ok(Schedule {
            first: arena
                .reference(&report.initial, altitude)
                .map_err(|e| e.to_string())?,
            start: arena
                .start(&report.initial, altitude)
                .map_err(|e| e.to_string())?,
            arena: arena.size,
            replans,
        })
    }
}

impl ReferenceSource for StackReferences {
    fn draw(&self, seed: u64) -> Option<Schedule> {
        self.schedule(seed).ok()
    }
}

/// The stack tracker's held-out score (higher is better): `tracker_score`'s measure on stack
/// flights, −(1000 × flights that left the arena + the tracking RMS in cm over every step
/// flown, x and y averaged; [`crash_ranked_score`]).
pub fn stack_tracker_score(flights: &[StackFlight]) -> f64 {
    let left = flights
        .iter()
        .filter(|f| f.failure == Some(StackFailure::LeftArena))
        .count();
    let steps: usize = flights.iter().map(|f| f.path.len()).sum();
    let rms_cm = |axis: usize| {
        let sum: f64 = flights.iter().map(|f| f.sum_squares[axis]).sum();
        100.0 * (sum / steps.max(1) as f64).sqrt()
    };
    crash_ranked_score(left as u64, (rms_cm(0) + rms_cm(1)) / 2.0)
}
