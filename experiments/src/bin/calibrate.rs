//! Calibration of the replanner presets in the forest crossing (docs/replanner.md,
//! "Calibration"): flight success and forest metres per failure of several relocators as the
//! values a preset may change vary.
//!
//!     cargo run --release -p knotfly-experiments --bin calibrate -- grid PRESET AGENTS FLIGHTS SEED RANGES JERKS RELOCATED DENSITIES [RHO [BOUND]]
//!     cargo run --release -p knotfly-experiments --bin calibrate -- run-out PRESET AGENTS FLIGHTS SEED EXTRAS
//!     cargo run --release -p knotfly-experiments --bin calibrate -- failures PRESET FLIGHTS SEED
//!
//! Lists are comma-separated. AGENTS are `smooth` (the smooth push), `heuristic`, `oracle` and
//! `margin` (the margin oracle); RANGES are sensor ranges (m), JERKS jerk limits (m/s³),
//! RELOCATED relocated control points, DENSITIES control points per metre, BOUND the action
//! bound (m; not a value a preset may change: it shows what the search space caps). The run-up follows
//! the range and the run-out the density, as in the presets (`ReplannerConfig::fit_run_lengths`:
//! range + 1 m and (p + 1) / k + 1 m on `thesis` and `default`, + 0.25 m on `crazyflie`).
//! `run-out` lengthens the preset's run-out by each of EXTRAS metres; `failures` lists where the
//! oracle's failing decisions happen.

use knotfly_envs::replanner::{Outcome, ReplannerConfig, ReplannerPreset};
use knotfly_training::replanner::eval::{EvaluatedFlight, ReplannerAgent, evaluate_replanner};
use knotfly_training::replanner::report::ReplannerSummary;

/// An agent's flights (a simulation error ends the program).
fn flights_of(
    cfg: &ReplannerConfig,
    agent: ReplannerAgent,
    flights: u64,
    seed: u64,
) -> Vec<EvaluatedFlight> {
    match evaluate_replanner(cfg, agent, flights, seed) {
        Ok(r) => r,
        Err(e) => fail(1, &format!("simulation failed: {e}")),
    }
}

fn fail(code: i32, message: &str) -> ! {
    eprintln!("calibrate: {message}");
    std::process::exit(code)
}

fn agent(name: &str) -> ReplannerAgent<'static> {
    match name {
        "smooth" => ReplannerAgent::SmoothHeuristic,
        "heuristic" => ReplannerAgent::Heuristic,
        "oracle" => ReplannerAgent::Oracle,
        "margin" => ReplannerAgent::MarginOracle,
        other => fail(
            2,
            &format!("unknown agent `{other}` (smooth | heuristic | oracle | margin)"),
        ),
    }
}

fn list<T: std::str::FromStr>(args: &[String], at: usize, what: &str) -> Vec<T> {
    let Some(text) = args.get(at) else {
        fail(2, &format!("missing {what}"))
    };
    text.split(',')
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| fail(2, &format!("{what}: `{v}` is not a number")))
        })
        .collect()
}

fn one<T: std::str::FromStr>(args: &[String], at: usize, what: &str) -> T {
    let values = list(args, at, what);
    values
        .into_iter()
        .next()
        .unwrap_or_else(|| fail(2, &format!("missing {what}")))
}

fn preset(args: &[String]) -> ReplannerConfig {
    let name = args.get(2).map(String::as_str).unwrap_or("");
    name.parse::<ReplannerPreset>()
        .unwrap_or_else(|e| fail(2, &e.to_string()))
        .config()
}

/// One row: the setting, then each agent's success and forest metres per failure.
fn row(label: &str, cfg: &ReplannerConfig, agents: &[String], flights: u64, seed: u64) {
    if let Err(e) = cfg.validate() {
        fail(2, &e.to_string());
    }
    let mut cells = vec![label.to_string()];
    for name in agents {
        let s = ReplannerSummary::new(
            cfg,
            name,
            seed,
            &flights_of(cfg, agent(name), flights, seed),
        );
        let per_failure = s
            .forest_m_per_failure
            .map_or("no failure".to_string(), |m| format!("{m:.0}"));
        cells.push(format!("{:.1} %", 100.0 * s.success_rate));
        cells.push(per_failure);
    }
    println!("| {} |", cells.join(" | "));
}

fn header(first: &str, agents: &[String]) {
    let mut cells = vec![first.to_string()];
    for a in agents {
        cells.push(format!("{a} success"));
        cells.push(format!("{a} m/failure"));
    }
    println!("| {} |", cells.join(" | "));
    println!("|{}", "---|".repeat(cells.len()));
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str).unwrap_or("") {
        "grid" => grid(&args),
        "run-out" => run_out(&args),
        "failures" => failures(&args),
        other => fail(
            2,
            &format!("unknown mode `{other}` (grid | run-out | failures)"),
        ),
    }
}

fn grid(args: &[String]) {
    let base = preset(args);
    let agents: Vec<String> = list(args, 3, "AGENTS");
    let flights: u64 = one(args, 4, "FLIGHTS");
    let seed: u64 = one(args, 5, "SEED");
    let ranges: Vec<f64> = list(args, 6, "RANGES");
    let jerks: Vec<f64> = list(args, 7, "JERKS");
    let relocated: Vec<usize> = list(args, 8, "RELOCATED");
    let densities: Vec<f64> = list(args, 9, "DENSITIES");
    let rho: f64 = args
        .get(10)
        .map_or(base.forest.density, |_| one(args, 10, "RHO"));
    let bound: f64 = args
        .get(11)
        .map_or(base.action_bound, |_| one(args, 11, "BOUND"));
    header("range, j_max, m, points/m", &agents);
    for &k in &densities {
        for &range in &ranges {
            for &j_max in &jerks {
                for &m in &relocated {
                    let mut cfg = base.clone();
                    cfg.sensor.range = range;
                    cfg.j_max = j_max;
                    cfg.relocated_points = m;
                    cfg.control_points_per_metre = k;
                    cfg.forest.density = rho;
                    cfg.action_bound = bound;
                    cfg.fit_run_lengths();
                    let label = format!("{range} m, {j_max}, {m}, {k}");
                    row(&label, &cfg, &agents, flights, seed);
                }
            }
        }
    }
}

fn run_out(args: &[String]) {
    let base = preset(args);
    let agents: Vec<String> = list(args, 3, "AGENTS");
    let flights: u64 = one(args, 4, "FLIGHTS");
    let seed: u64 = one(args, 5, "SEED");
    let extras: Vec<f64> = list(args, 6, "EXTRAS");
    header("run-out (m)", &agents);
    for extra in extras {
        let mut cfg = base.clone();
        cfg.forest.run_out += extra;
        row(
            &format!("{}", cfg.forest.run_out),
            &cfg,
            &agents,
            flights,
            seed,
        );
    }
}

/// Where the oracle's failing decisions happen: how far into the square the vehicle was, how far
/// ahead ū was, and the verdict.
fn failures(args: &[String]) {
    let cfg = preset(args);
    let flights: u64 = one(args, 3, "FLIGHTS");
    let seed: u64 = one(args, 4, "SEED");
    let results = flights_of(&cfg, ReplannerAgent::Oracle, flights, seed);
    println!(
        "| flight | outcome | replans before | verdict | m into the square | ū − t (s) | sensed obstacles |"
    );
    println!("|---|---|---|---|---|---|---|");
    for flight in &results {
        let Outcome::Failure(reason) = flight.report.outcome else {
            continue;
        };
        let Some(last) = flight.report.replans.last() else {
            println!(
                "| {} | {} | 0 | | {:.1} | | |",
                flight.episode,
                reason.name(),
                flight.report.forest_length_m
            );
            continue;
        };
        let duration = last.before.duration();
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.2} | {} |",
            flight.episode,
            reason.name(),
            flight.report.replans.len() - 1,
            last.verdict,
            flight.report.forest_length_m,
            (last.u_bar - last.u0) * duration,
            last.sensed.len()
        );
    }
}
