//! What `eval stack` reports: the summary object (docs/cli.md, "JSON summaries"), printed as a
//! table and written as JSON.

use super::flight::{StackFailure, StackFlight, StackWorld};
use crate::replanner::report::{Failures, Latency, ReplannerSummary, percentile};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Percentiles of the flown minimum clearance over the flights, metres.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClearanceSpread {
    pub min: f64,
    pub p1: f64,
    pub p5: f64,
    pub p50: f64,
}

/// The stack summary object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StackSummary {
    pub task: &'static str,
    pub replanner: String,
    pub controller: String,
    pub preset: String,
    pub density: f64,
    pub episodes: u64,
    pub seed: u64,
    pub error_budget_m: f64,
    /// Flights whose flown path reached the goal clear of every inflated obstacle.
    pub success_rate: f64,
    /// The same forests flown as `eval replanner` flies them (the plan is the flown path), with
    /// the same d_safe (the budget added).
    pub planned_success_rate: f64,
    /// Failure counts by reason: `eval replanner`'s keys, `flown_collision`, `left_arena`.
    pub failures: BTreeMap<&'static str, u64>,
    pub planned_failures: Failures,
    /// Forest metres flown per failed flight (`null` when none failed).
    pub forest_m_per_failure: Option<f64>,
    /// Each flight's smallest distance between the vehicle's disc and an obstacle's edge.
    pub min_clearance_m: ClearanceSpread,
    /// RMS of the flown position's error from the plan along x and y over every step, metres.
    pub tracking_rms_m: [f64; 2],
    /// The largest distance between the flown and the planned position, metres.
    pub max_position_error_m: f64,
    pub replans: u64,
    pub replan_latency_us: Latency,
    pub command_latency_us: Latency,
}

impl StackSummary {
    pub fn new(
        world: &StackWorld,
        names: (&str, &str),
        seed: u64,
        flights: &[StackFlight],
        planned: &ReplannerSummary,
    ) -> Self {
        let episodes = flights.len() as u64;
        let mut failures: BTreeMap<&'static str, u64> =
            StackFailure::ALL.iter().map(|f| (f.name(), 0)).collect();
        for reason in flights.iter().filter_map(|f| f.failure) {
            *failures.entry(reason.name()).or_default() += 1;
        }
        let failed = flights.iter().filter(|f| !f.success()).count();
        let forest_m: f64 = flights.iter().map(|f| f.forest_length_m).sum();
        let mut clearances: Vec<f64> = flights.iter().map(|f| f.min_clearance_m).collect();
        clearances.sort_by(f64::total_cmp);
        let steps: usize = flights.iter().map(|f| f.path.len()).sum();
        let rms = |axis: usize| {
            let sum: f64 = flights.iter().map(|f| f.sum_squares[axis]).sum();
            (sum / steps.max(1) as f64).sqrt()
        };
        let mut replan_us: Vec<f64> = flights
            .iter()
            .flat_map(|f| f.replans.iter().map(|r| r.latency_us))
            .collect();
        replan_us.sort_by(f64::total_cmp);
        let mut command_us: Vec<f64> = flights
            .iter()
            .flat_map(|f| f.command_us.iter().copied())
            .collect();
        command_us.sort_by(f64::total_cmp);
        Self {
            task: "stack",
            replanner: names.0.to_string(),
            controller: names.1.to_string(),
            preset: world.replanner.preset.name().to_string(),
            density: world.replanner.forest.density,
            episodes,
            seed,
            error_budget_m: world.error_budget_m,
            success_rate: (episodes as usize - failed) as f64 / episodes.max(1) as f64,
            planned_success_rate: planned.success_rate,
            failures,
            planned_failures: planned.failures.clone(),
            forest_m_per_failure: (failed > 0).then(|| forest_m / failed as f64),
            min_clearance_m: ClearanceSpread {
                min: clearances.first().copied().unwrap_or(f64::INFINITY),
                p1: percentile(&clearances, 0.01),
                p5: percentile(&clearances, 0.05),
                p50: percentile(&clearances, 0.50),
            },
            tracking_rms_m: [rms(0), rms(1)],
            max_position_error_m: flights
                .iter()
                .map(|f| f.max_position_error_m)
                .fold(0.0, f64::max),
            replans: replan_us.len() as u64,
            replan_latency_us: Latency::of(&replan_us),
            command_latency_us: Latency::of(&command_us),
        }
    }

    /// A table for people.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "stack · replanner {} · controller {} · preset {} · ρ = {} obstacles/m² · {} flights · seed {} · error budget {} m",
            self.replanner,
            self.controller,
            self.preset,
            self.density,
            self.episodes,
            self.seed,
            self.error_budget_m
        );
        let c = &self.min_clearance_m;
        let mut rows = vec![
            (
                "flown success rate".to_string(),
                format!("{:.1} %", 100.0 * self.success_rate),
            ),
            (
                "planned-only success rate".to_string(),
                format!("{:.1} %", 100.0 * self.planned_success_rate),
            ),
        ];
        rows.extend(
            self.failures
                .iter()
                .map(|(k, v)| (k.replace('_', " "), v.to_string())),
        );
        rows.extend([
            (
                "flown min clearance min / p1 / p5 / p50".into(),
                format!(
                    "{:.1} / {:.1} / {:.1} / {:.1} cm",
                    100.0 * c.min,
                    100.0 * c.p1,
                    100.0 * c.p5,
                    100.0 * c.p50
                ),
            ),
            (
                "tracking RMS x / y".into(),
                format!(
                    "{:.2} / {:.2} cm",
                    100.0 * self.tracking_rms_m[0],
                    100.0 * self.tracking_rms_m[1]
                ),
            ),
            (
                "largest position error".into(),
                format!("{:.2} cm", 100.0 * self.max_position_error_m),
            ),
            ("replans".into(), self.replans.to_string()),
            (
                "replan latency p50 / p99 / max".into(),
                self.replan_latency_us.microseconds(),
            ),
            (
                "command latency p50 / p99 / max".into(),
                self.command_latency_us.microseconds(),
            ),
            (
                "forest metres per failure".into(),
                match self.forest_m_per_failure {
                    Some(m) => format!("{m:.0} m"),
                    None => "no failure".into(),
                },
            ),
        ]);
        for (k, v) in rows {
            let _ = writeln!(s, "  {k:<40} {v}");
        }
        s
    }
}
