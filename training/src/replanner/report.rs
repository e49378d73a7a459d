//! What `eval replanner` reports: the summary object of docs/cli.md, "JSON summaries" (printed as a table, written as JSON)
//! and the per-replan trace lines.

use super::eval::EvaluatedFlight;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::replanner::{FailureReason, Outcome, ReplanRecord, ReplannerConfig};
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt::Write as _;

/// Failure counts by reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Failures {
    pub collision: u64,
    pub no_feasible_action: u64,
    pub constraint_violation: u64,
    pub timeout: u64,
}

/// Replan latency percentiles, microseconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Latency {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Latency {
    /// "p50 / p99 / max µs".
    pub fn microseconds(&self) -> String {
        format!("{:.1} / {:.1} / {:.1} µs", self.p50, self.p99, self.max)
    }

    /// The percentiles of sorted latencies (0 when empty).
    pub fn of(sorted: &[f64]) -> Self {
        Self {
            p50: percentile(sorted, 0.50),
            p99: percentile(sorted, 0.99),
            max: sorted.last().copied().unwrap_or(0.0),
        }
    }
}

/// The replanner summary object (docs/cli.md, "JSON summaries").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplannerSummary {
    pub task: &'static str,
    pub policy: String,
    pub preset: String,
    pub density: f64,
    pub episodes: u64,
    pub seed: u64,
    /// Successful flights / episodes.
    pub success_rate: f64,
    pub failures: Failures,
    /// Replans over all flights (accepted or not).
    pub replans: u64,
    pub latency_us: Latency,
    /// The same over the replans that asked the relocator (a repair policy is asked only where
    /// the action origin fails its check; a baseline on every replan).
    pub latency_relocator_us: Latency,
    /// K, the candidates a trained policy proposes per replan (`null` for a baseline).
    pub candidates: Option<usize>,
    /// How the passing candidate is chosen: `first` (the first that passes), `reward` or
    /// `margin` (the best of those checked; `null` for a baseline).
    pub candidate_ranking: Option<&'static str>,
    /// Mean agility cost (3.39) of the accepted modifications; 0 when there were none.
    pub mean_agility_cost: f64,
    /// Path length flown inside the forest's square over all flights (each failed one up to where
    /// it failed), metres.
    pub forest_m: f64,
    /// `forest_m` over the number of failed flights: a failure rate that does not depend on the
    /// chord's length. `null` in the JSON when no flight failed.
    pub forest_m_per_failure: Option<f64>,
    /// A sampling planner's searches (`--policy cl-rrt`); absent from the JSON otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sampling: Option<Sampling>,
}

/// What a sampling planner's searches took, over the replans that searched.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sampling {
    /// Replans that searched.
    pub searches: u64,
    /// Of them, those that found a trajectory whose plan passed the check.
    pub feasible: u64,
    /// Samples drawn per search, mean.
    pub mean_samples: f64,
    /// Samples to the first feasible trajectory (over the searches that found one): mean, p50,
    /// p99.
    pub first_feasible_samples: Spread,
    /// Wall time to it, milliseconds: mean, p50, p99.
    pub first_feasible_ms: Spread,
}

/// A mean and two percentiles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
}

impl Spread {
    /// Of `values` (sorted here; all 0 when empty).
    pub fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let mean = if values.is_empty() {
            0.0
        } else {
            values.iter().sum::<f64>() / values.len() as f64
        };
        Self {
            mean,
            p50: percentile(&values, 0.5),
            p99: percentile(&values, 0.99),
        }
    }
}

impl Sampling {
    /// Over the replans of `flights` that a sampling planner searched; `None` when none did.
    pub fn of(flights: &[EvaluatedFlight]) -> Option<Self> {
        let searches: Vec<_> = flights
            .iter()
            .flat_map(|f| &f.report.replans)
            .filter_map(|r| r.search)
            .collect();
        if searches.is_empty() {
            return None;
        }
        let found: Vec<_> = searches
            .iter()
            .filter_map(|s| Some((s.first_feasible_samples?, s.first_feasible_us?)))
            .collect();
        Some(Self {
            searches: searches.len() as u64,
            feasible: found.len() as u64,
            mean_samples: searches.iter().map(|s| s.samples as f64).sum::<f64>()
                / searches.len() as f64,
            first_feasible_samples: Spread::of(found.iter().map(|f| f.0 as f64).collect()),
            first_feasible_ms: Spread::of(found.iter().map(|f| f.1 * 1e-3).collect()),
        })
    }
}

impl ReplannerSummary {
    pub fn new(
        cfg: &ReplannerConfig,
        policy: &str,
        seed: u64,
        flights: &[EvaluatedFlight],
    ) -> Self {
        let mut failures = Failures::default();
        let mut successes = 0u64;
        for f in flights {
            match f.report.outcome {
                Outcome::Success => successes += 1,
                Outcome::Failure(FailureReason::Collision) => failures.collision += 1,
                Outcome::Failure(FailureReason::NoFeasibleAction) => {
                    failures.no_feasible_action += 1
                }
                Outcome::Failure(FailureReason::ConstraintViolation) => {
                    failures.constraint_violation += 1
                }
                Outcome::Failure(FailureReason::Timeout) => failures.timeout += 1,
            }
        }
        let records = flights.iter().flat_map(|f| &f.report.replans);
        let mut latencies: Vec<f64> = records.clone().map(|r| r.latency_us).collect();
        latencies.sort_by(f64::total_cmp);
        let mut asked: Vec<f64> = records
            .clone()
            .filter(|r| r.candidates_checked > 0)
            .map(|r| r.latency_us)
            .collect();
        asked.sort_by(f64::total_cmp);
        let costs: Vec<f64> = records.filter_map(|r| r.agility_cost).collect();
        let episodes = flights.len() as u64;
        let forest_m: f64 = flights.iter().map(|f| f.report.forest_length_m).sum();
        let failed = episodes - successes;
        Self {
            task: "replanner",
            policy: policy.to_string(),
            preset: cfg.preset.name().to_string(),
            density: cfg.forest.density,
            episodes,
            seed,
            success_rate: if episodes > 0 {
                successes as f64 / episodes as f64
            } else {
                0.0
            },
            failures,
            replans: latencies.len() as u64,
            latency_us: Latency::of(&latencies),
            latency_relocator_us: Latency::of(&asked),
            candidates: None,
            candidate_ranking: None,
            mean_agility_cost: if costs.is_empty() {
                0.0
            } else {
                costs.iter().sum::<f64>() / costs.len() as f64
            },
            forest_m,
            forest_m_per_failure: (failed > 0).then(|| forest_m / failed as f64),
            sampling: Sampling::of(flights),
        }
    }

    /// A table for people.
    pub fn table(&self) -> String {
        let f = &self.failures;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "replanner · policy {} · preset {} · ρ = {} obstacles/m² · {} flights · seed {}",
            self.policy, self.preset, self.density, self.episodes, self.seed
        );
        if let (Some(k), Some(ranking)) = (self.candidates, self.candidate_ranking) {
            let _ = writeln!(s, "  candidates per replan K = {k}, chosen by {ranking}");
        }
        let rows = [
            (
                "success rate",
                format!("{:.1} %", 100.0 * self.success_rate),
            ),
            ("collision", f.collision.to_string()),
            ("no feasible action", f.no_feasible_action.to_string()),
            ("constraint violation", f.constraint_violation.to_string()),
            ("timeout", f.timeout.to_string()),
            ("replans", self.replans.to_string()),
            (
                "replan latency p50 / p99 / max",
                self.latency_us.microseconds(),
            ),
            (
                "  … asking the relocator",
                self.latency_relocator_us.microseconds(),
            ),
            (
                "mean agility cost",
                format!("{:.4}", self.mean_agility_cost),
            ),
            ("forest flown", format!("{:.0} m", self.forest_m)),
            (
                "forest metres per failure",
                match self.forest_m_per_failure {
                    Some(m) => format!("{m:.0} m"),
                    None => "no failure".into(),
                },
            ),
        ];
        for (k, v) in rows {
            let _ = writeln!(s, "  {k:<32} {v}");
        }
        if let Some(g) = &self.sampling {
            let (n, t) = (&g.first_feasible_samples, &g.first_feasible_ms);
            let rows = [
                (
                    "searches, feasible",
                    format!("{}, {}", g.searches, g.feasible),
                ),
                ("samples per search, mean", format!("{:.1}", g.mean_samples)),
                (
                    "samples to first feasible",
                    format!("mean {:.1} · p50 {:.0} · p99 {:.0}", n.mean, n.p50, n.p99),
                ),
                (
                    "time to first feasible",
                    format!(
                        "mean {:.2} · p50 {:.2} · p99 {:.2} ms",
                        t.mean, t.p50, t.p99
                    ),
                ),
            ];
            for (k, v) in rows {
                let _ = writeln!(s, "  {k:<32} {v}");
            }
        }
        s
    }
}

/// Nearest-rank percentile of sorted values (0 when empty).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// The trace lines (`--trace`, docs/cli.md "Traces"): one JSON object per replan.
pub fn trace_lines(cfg: &ReplannerConfig, flights: &[EvaluatedFlight]) -> Vec<String> {
    replan_lines(
        cfg,
        flights
            .iter()
            .map(|f| (f.episode, f.report.replans.as_slice())),
    )
}

/// The trace lines of each episode's replans.
pub fn replan_lines<'a>(
    cfg: &ReplannerConfig,
    flights: impl IntoIterator<Item = (u64, &'a [ReplanRecord])>,
) -> Vec<String> {
    let limits = cfg.limits();
    let limits = json!({
        "v_min": limits.v_min,
        "v_max": limits.v_max,
        "a_max": limits.a_max,
        "j_max": limits.j_max,
        "tilt_max_deg": cfg.tilt_max_deg,
        "clearance": limits.clearance,
        "latency_budget_s": limits.latency_budget_s,
    });
    let mut lines = Vec::new();
    for (episode, replans) in flights {
        for r in replans {
            let (knots_after, points_after) = match &r.after {
                Some(t) => (json!(t.spline.knots()), points_json(t)),
                None => (Value::Null, Value::Null),
            };
            let line = json!({
                "episode": episode,
                "degree": r.before.spline.degree(),
                "duration_s": r.before.duration(),
                "knots_before": r.before.spline.knots(),
                "control_points_before": points_json(&r.before),
                "knots_after": knots_after,
                "control_points_after": points_after,
                "u0": r.u0,
                // A plan-level replan writes every knot it inserted.
                "u_bar": match &r.plan_level_knots {
                    Some(knots) => json!(knots),
                    None if r.u_bar.is_finite() => json!(r.u_bar),
                    None => Value::Null,
                },
                "moved": r.moved,
                "action": r.action,
                "candidates_checked": r.candidates_checked,
                "obstacles": r.sensed.iter().map(|o| [o.center.x, o.center.y, o.radius]).collect::<Vec<_>>(),
                "limits": limits,
                "verdict": r.verdict,
                // A sampling planner's search (`--policy cl-rrt`), else null.
                "search": r.search.map(|g| json!({
                    "samples": g.samples,
                    "nodes": g.nodes,
                    "first_feasible_samples": g.first_feasible_samples,
                    "first_feasible_us": g.first_feasible_us,
                })),
            });
            lines.push(line.to_string());
        }
    }
    lines
}

fn points_json(t: &Trajectory) -> Value {
    json!(
        t.spline
            .control_points()
            .iter()
            .map(|p| [p.x, p.y])
            .collect::<Vec<_>>()
    )
}
