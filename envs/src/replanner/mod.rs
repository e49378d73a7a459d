//! The replanner task (thesis ch. 3, docs/replanner.md): the world's numbers ([`presets`]), conflict
//! detection ([`conflict`]), one replanning decision ([`decision`]), the policy's view of it
//! ([`observation`]), the scoring of a relocation ([`score`]), what chooses a relocation
//! ([`relocator`]), one replan as a flight stack runs it ([`mod@replan`]), plan-level replanning
//! ([`planner`]), the one-decision
//! training environment ([`mod@env`]) and the closed-loop forest flight ([`flight`]).

pub mod conflict;
pub mod constraints;
pub mod decision;
pub mod env;
pub mod flight;
pub mod horizon;
pub mod observation;
pub mod planner;
pub mod presets;
pub mod relocator;
pub mod replan;
pub mod score;

pub use decision::{
    Decision, DecisionError, Evaluation, MAX_RELOCATED, Sensitivities, VehicleFrame, Verdict,
};
pub use env::{EpisodeKind, ReplannerEnv};
pub use flight::{
    FailureReason, FlightReport, Knowledge, Outcome, ReplanRecord, Replanning, fly, fly_planner,
    fly_with,
};
pub use planner::{PlanOutcome, PlanReplan, PlanRequest, PlanSearch, Planner, replan_with};
pub use presets::{
    ActionOrigin, AgilityWeights, ConfigError, DecisionKind, ReplannerConfig, ReplannerPreset,
    UnknownPreset,
};
pub use relocator::{Candidates, Objective, Relocator};
pub use replan::{MAX_PLAN_DURATION_S, Rejection, Relocation, ReplanError, ReplanOutcome, replan};

use serde::{Deserialize, Serialize};

/// The constraint set (3.40)–(3.45) and the safety rule's budget (3.33).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    pub v_min: f64,
    pub v_max: f64,
    pub a_max: f64,
    pub j_max: f64,
    /// Radians.
    pub tilt_max: f64,
    /// r_vehicle + d_safe, metres.
    pub clearance: f64,
    /// δ, seconds.
    pub latency_budget_s: f64,
}

impl Limits {
    /// ā = min(a_max, g tan tilt_max): the acceleration bound that holds the tilt too, since the
    /// roll and the pitch are each at most the total tilt atan(‖a‖/g) (the tilt limit of
    /// (3.40)–(3.45)).
    pub fn acceleration_bound(&self) -> f64 {
        self.a_max
            .min(crate::flatness::GRAVITY * self.tilt_max.tan())
    }
}
