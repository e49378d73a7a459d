//! Calibration of the replanner presets (README, "Calibration"): oracle flight success as the
//! thesis's open choices (control-point count) and the three values the `default` preset may
//! change (sensor range, jerk limit, relocated control points) vary.
//!
//!     cargo run --release --example calibrate -- <count|default|grid|focus|four|relocated|failures|world> [flights] [seed]
//!
//! `relocated` compares m = 3 … 8 relocated control points for every non-learned relocator;
//! `failures` lists when the oracle's failing conflicts were seen (README, "Why 99 % is out of
//! reach"); `world` measures how much of the gap the forest's start and goal zones explain.

use knotfly_envs::replanner::{MAX_RELOCATED, Outcome, ReplannerConfig};
use knotfly_training::evaluate::{EvaluatedFlight, ReplannerAgent, evaluate_replanner};
use knotfly_training::report::ReplannerSummary;

/// The oracle's flights (a simulation error ends the program).
fn oracle_flights(cfg: &ReplannerConfig, flights: u64, seed: u64) -> Vec<EvaluatedFlight> {
    flights_of(cfg, ReplannerAgent::Oracle, flights, seed)
}

/// An agent's flights (a simulation error ends the program).
fn flights_of(
    cfg: &ReplannerConfig,
    agent: ReplannerAgent,
    flights: u64,
    seed: u64,
) -> Vec<EvaluatedFlight> {
    match evaluate_replanner(cfg, agent, flights, seed) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("calibrate: simulation failed: {e}");
            std::process::exit(1);
        }
    }
}

fn run(cfg: &ReplannerConfig, flights: u64, seed: u64) -> ReplannerSummary {
    ReplannerSummary::new(cfg, "oracle", seed, &oracle_flights(cfg, flights, seed))
}

fn row(label: &str, s: &ReplannerSummary) {
    let f = &s.failures;
    println!(
        "| {label} | {:.1} % | {} | {} | {} | {} | {:.3} |",
        100.0 * s.success_rate,
        f.collision,
        f.no_feasible_action,
        f.constraint_violation,
        f.timeout,
        s.mean_agility_cost
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map(String::as_str).unwrap_or("count");
    let flights = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let seed = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    println!(
        "| setting | oracle success | collision | no feasible | violation | timeout | mean cost |"
    );
    println!("|---|---|---|---|---|---|---|");
    match mode {
        "count" => {
            for density in [0.05, 0.1] {
                for count in [8, 10, 12, 14, 16, 20, 24, 32] {
                    let mut cfg = ReplannerConfig::thesis();
                    cfg.control_points = count;
                    cfg.forest.density = density;
                    row(
                        &format!("thesis, ρ {density}, {count} control points"),
                        &run(&cfg, flights, seed),
                    );
                }
            }
        }
        "default" => {
            for range in [4.0, 6.0, 8.0, 10.0] {
                for j_max in [50.0, 100.0, 200.0] {
                    for m in [1, 2, 3] {
                        let mut cfg = ReplannerConfig::thesis();
                        cfg.sensor.range = range;
                        cfg.j_max = j_max;
                        cfg.relocated_points = m;
                        row(
                            &format!("range {range} m, j_max {j_max}, m = {m}"),
                            &run(&cfg, flights, seed),
                        );
                    }
                }
            }
        }
        "grid" => {
            let counts: Vec<usize> = args
                .get(4)
                .map(|s| s.split(',').filter_map(|c| c.parse().ok()).collect())
                .unwrap_or_else(|| vec![10, 12, 16]);
            for count in counts {
                for range in [4.0, 6.0, 8.0, 10.0] {
                    for j_max in [50.0, 100.0, 200.0] {
                        for m in [1, 2, 3] {
                            let mut cfg = ReplannerConfig::thesis();
                            cfg.control_points = count;
                            cfg.sensor.range = range;
                            cfg.j_max = j_max;
                            cfg.relocated_points = m;
                            let label =
                                format!("{count} points, range {range} m, j_max {j_max}, m = {m}");
                            row(&label, &run(&cfg, flights, seed));
                        }
                    }
                }
            }
        }
        "focus" => {
            for count in [12, 14, 16, 20, 24] {
                for (range, j_max, m) in [
                    (10.0, 200.0, 3),
                    (8.0, 100.0, 3),
                    (10.0, 200.0, 1),
                    (6.0, 200.0, 3),
                ] {
                    let mut cfg = ReplannerConfig::thesis();
                    cfg.control_points = count;
                    cfg.sensor.range = range;
                    cfg.j_max = j_max;
                    cfg.relocated_points = m;
                    let label = format!("{count} points, range {range} m, j_max {j_max}, m = {m}");
                    row(&label, &run(&cfg, flights, seed));
                }
            }
        }
        "four" => {
            // Four relocated points against the shipped three, at the shipped and at higher jerk
            // limits and sensor ranges.
            for (range, j_max) in [(10.0, 200.0), (10.0, 500.0), (15.0, 200.0)] {
                for m in [3, 4] {
                    let mut cfg = ReplannerConfig::default_preset();
                    cfg.sensor.range = range;
                    cfg.j_max = j_max;
                    cfg.relocated_points = m;
                    let label = format!("default, range {range} m, j_max {j_max}, m = {m}");
                    row(&label, &run(&cfg, flights, seed));
                }
            }
        }
        "relocated" => relocated(flights, seed),
        "failures" => failures(flights, seed),
        "world" => {
            for (start_view, keep_clear) in [(4.0, 1.5), (10.0, 1.5), (10.0, 3.0), (10.0, 5.0)] {
                let mut cfg = ReplannerConfig::default_preset();
                cfg.forest.start_view.range = start_view;
                cfg.forest.keep_clear = keep_clear;
                let label = format!(
                    "default, obstacle-free start sector {start_view} m, start/goal keep-clear {keep_clear} m"
                );
                row(&label, &run(&cfg, flights, seed));
            }
        }
        other => {
            eprintln!(
                "calibrate: unknown mode `{other}` (count | default | grid | focus | four | relocated | failures | world)"
            );
            std::process::exit(2);
        }
    }
}

/// The `default` preset with m = 3 … [`MAX_RELOCATED`] relocated control points: the oracle,
/// the margin oracle, the smooth push and the SPEC heuristic on the same forests.
fn relocated(flights: u64, seed: u64) {
    for m in 3..=MAX_RELOCATED {
        let mut cfg = ReplannerConfig::default_preset();
        cfg.relocated_points = m;
        for agent in [
            ReplannerAgent::Oracle,
            ReplannerAgent::MarginOracle,
            ReplannerAgent::SmoothHeuristic,
            ReplannerAgent::Heuristic,
        ] {
            let name = agent.name();
            let summary =
                ReplannerSummary::new(&cfg, name, seed, &flights_of(&cfg, agent, flights, seed));
            row(&format!("default, m = {m}, {name}"), &summary);
        }
    }
}

/// Where the `default` oracle's failing decisions happen: how long after the start the conflict
/// was seen, how far ahead ū was, and how long before the goal.
fn failures(flights: u64, seed: u64) {
    let cfg = ReplannerConfig::default_preset();
    let results = oracle_flights(&cfg, flights, seed);
    println!("| flight | replans before | verdict | seen at t (s) | ū − t (s) | T − ū (s) |");
    println!("|---|---|---|---|---|---|");
    let (mut at_start, mut near_goal, mut other) = (0, 0, 0);
    for flight in &results {
        if flight.report.outcome == Outcome::Success {
            continue;
        }
        let Some(last) = flight.report.replans.last() else {
            continue;
        };
        let duration = last.before.duration();
        let (seen, ahead) = (last.u0 * duration, (last.u_bar - last.u0) * duration);
        let before_goal = (1.0 - last.u_bar) * duration;
        println!(
            "| {} | {} | {} | {seen:.2} | {ahead:.2} | {before_goal:.2} |",
            flight.episode,
            flight.report.replans.len() - 1,
            last.verdict
        );
        // Seen before the first sensing step: the obstacle was inside the sensor's range
        // already at the start. Within 0.5 s of the goal: the clamped end leaves no room.
        if seen < cfg.latency_budget_s {
            at_start += 1;
        } else if before_goal < 0.5 {
            near_goal += 1;
        } else {
            other += 1;
        }
    }
    println!(
        "failures: {at_start} seen at the start, {near_goal} with ū within 0.5 s of the goal, {other} others"
    );
}
