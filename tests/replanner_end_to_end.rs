//! End to end across the crates: flights evaluated as `eval replanner` does, the JSON
//! summary, and every trace line re-checked from its own numbers alone (as another B-spline
//! library would): the knot vectors, the moved control points, local support, and the
//! constraints of accepted replans.

use knotfly::envs::bspline::{BSpline, Trajectory};
use knotfly::envs::replanner::constraints::{Tolerance, check_plan, plan_yaw};
use knotfly::envs::replanner::{Objective, fly};
use knotfly::envs::replanner::{Outcome, ReplannerPreset, Verdict};
use knotfly::policies::{FastPolicy, PolicySearch, SearchSettings, pretrained};
use knotfly_training::replanner::eval::{ReplannerAgent, episode_forest, evaluate_replanner};
use knotfly_training::replanner::report::{ReplannerSummary, trace_lines};
use serde_json::Value;

mod common;
use common::{limits, numbers, obstacles, points, spline};

/// The shipped `default` policy checking all `k` candidates and flying the best by `ranking`,
/// with `newton_steps` where none passes.
fn shipped_search(k: usize, ranking: Objective, newton_steps: usize) -> PolicySearch {
    let checkpoint = pretrained::replanner(ReplannerPreset::Default)
        .checkpoint()
        .unwrap();
    let settings = SearchSettings {
        candidates: k,
        ranking,
        stop_margin: None,
        newton_steps,
        ..SearchSettings::default()
    };
    PolicySearch::new(FastPolicy::new(&checkpoint), settings).unwrap()
}

#[test]
fn trace_lines_recheck_from_their_own_numbers() {
    recheck_traces(ReplannerPreset::Default, ReplannerAgent::Oracle, 12, 3);
}

#[test]
fn traces_of_policy_guided_search_recheck_too() {
    for (ranking, newton_steps) in [(Objective::Reward, 0), (Objective::Margin, 4)] {
        let search = shipped_search(16, ranking, newton_steps);
        recheck_traces(
            ReplannerPreset::Default,
            ReplannerAgent::Trained(&search),
            40,
            3,
        );
    }
}

/// The shipped `crazyflie` policy, as `eval replanner --preset crazyflie` flies it, in the room
/// at ρ = 1.2 on forests of the evaluation seed 2000.
#[test]
fn traces_of_the_crazyflie_policy_recheck() {
    let checkpoint = pretrained::replanner(ReplannerPreset::Crazyflie)
        .checkpoint()
        .unwrap();
    let search =
        PolicySearch::new(FastPolicy::new(&checkpoint), SearchSettings::default()).unwrap();
    recheck_traces(
        ReplannerPreset::Crazyflie,
        ReplannerAgent::Trained(&search),
        40,
        2000,
    );
}

/// Every trace line of `episodes` crossings of `preset` (forests of `seed`) flown by `agent`
/// re-checks from its own numbers.
fn recheck_traces(preset: ReplannerPreset, agent: ReplannerAgent<'_>, episodes: u64, seed: u64) {
    let cfg = preset.config();
    let flights = evaluate_replanner(&cfg, agent, episodes, seed).unwrap();
    let lines = trace_lines(&cfg, &flights);
    assert!(
        !lines.is_empty(),
        "{episodes} forests must need some replans"
    );
    let mut accepted = 0;
    for line in &lines {
        let v: Value = serde_json::from_str(line).unwrap();
        let degree = v["degree"].as_u64().unwrap() as usize;
        let duration = v["duration_s"].as_f64().unwrap();
        let before = spline(&v, "knots_before", "control_points_before");
        let limits = limits(&v);
        if v["verdict"] != "accepted" {
            assert!(v["knots_after"].is_null());
            continue;
        }
        accepted += 1;
        let u0 = v["u0"].as_f64().unwrap();
        let u_bar = v["u_bar"].as_f64().unwrap();
        let knots_after = numbers(&v["knots_after"]);
        // Exactly one knot, ū, was inserted.
        let mut expected = numbers(&v["knots_before"]);
        expected.push(u_bar);
        expected.sort_by(f64::total_cmp);
        assert_eq!(knots_after, expected);
        let after = BSpline::new(
            degree,
            knots_after.clone(),
            points(&v["control_points_after"]),
        )
        .unwrap();
        assert_eq!(after.len(), before.len() + 1);
        let moved: Vec<usize> = v["moved"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m.as_u64().unwrap() as usize)
            .collect();
        let lo = knots_after[moved[0]];
        let hi = knots_after[moved.last().unwrap() + degree + 1];
        // Safety rule (3.33): nothing before u0 + δ moved.
        assert!(lo >= u0 + limits.latency_budget_s / duration - 1e-12);
        // Outside the moved points' supports the plan is the old one (to insertion round-off).
        for k in 0..=1000 {
            let u = k as f64 / 1000.0;
            if u < lo || u >= hi {
                let (a, b) = (before.point(u).unwrap(), after.point(u).unwrap());
                assert!((a - b).norm() < 1e-9, "u = {u}: {a:?} vs {b:?}");
            }
        }
        // The accepted modification meets every constraint (3.40)–(3.45).
        let obstacles = obstacles(&v);
        let plan = Trajectory::new(after, duration).unwrap();
        let verdict = check_plan(
            &plan,
            (lo, hi),
            &obstacles,
            &limits,
            plan_yaw(&plan).unwrap(),
            4 * cfg.samples_per_span,
            Tolerance {
                clearance: 1e-3,
                limits: 0.01,
            },
        )
        .unwrap();
        assert_eq!(verdict, Verdict::Accepted);
    }
    assert!(accepted > 0);
}

#[test]
fn summary_json_has_the_spec_fields_and_adds_up() {
    let cfg = ReplannerPreset::Thesis.config();
    let flights = evaluate_replanner(&cfg, ReplannerAgent::Heuristic, 40, 1).unwrap();
    let summary = ReplannerSummary::new(&cfg, "heuristic", 1, &flights);
    let v: Value = serde_json::to_value(&summary).unwrap();
    for key in [
        "task",
        "policy",
        "preset",
        "density",
        "episodes",
        "seed",
        "success_rate",
        "failures",
        "replans",
        "latency_us",
        "mean_agility_cost",
        "forest_m_per_failure",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for key in [
        "collision",
        "no_feasible_action",
        "constraint_violation",
        "timeout",
    ] {
        assert!(v["failures"].get(key).is_some(), "missing failures.{key}");
    }
    for key in ["p50", "p99", "max"] {
        assert!(
            v["latency_us"].get(key).is_some(),
            "missing latency_us.{key}"
        );
    }
    let f = &summary.failures;
    let failed = f.collision + f.no_feasible_action + f.constraint_violation + f.timeout;
    let successes = (summary.success_rate * 40.0).round() as u64;
    assert_eq!(successes + failed, 40);
    // Forest metres per failure: the metres flown inside the square over the failures.
    let inside: f64 = flights.iter().map(|f| f.report.forest_length_m).sum();
    assert!(failed > 0, "the thesis heuristic fails some of 40 forests");
    assert!((v["forest_m_per_failure"].as_f64().unwrap() - inside / failed as f64).abs() < 1e-9);
    for f in &flights {
        // A flight that reaches the goal crosses the whole chord, dodging a little; a failed
        // one stops short of the exit.
        let (flown, chord) = (
            f.report.forest_length_m,
            (f.forest.exit - f.forest.entry).norm(),
        );
        if f.report.outcome == Outcome::Success {
            assert!(
                flown > chord - 0.01 && flown < 1.1 * chord,
                "{flown} vs {chord}"
            );
        } else {
            assert!(
                flown < 1.1 * chord && f.report.u_end < 1.0,
                "{flown} vs {chord}"
            );
        }
    }
    assert_eq!(
        summary.replans as usize,
        flights
            .iter()
            .map(|f| f.report.replans.len())
            .sum::<usize>()
    );
    assert!(
        summary.latency_us.p50 <= summary.latency_us.p99
            && summary.latency_us.p99 <= summary.latency_us.max
    );
}

#[test]
fn evaluation_does_not_depend_on_the_thread_count() {
    let cfg = ReplannerPreset::Default.config();
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| evaluate_replanner(&cfg, ReplannerAgent::Oracle, 8, 5).unwrap())
    };
    let (one, two) = (run(1), run(2));
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.report.outcome, b.report.outcome);
        assert_eq!(a.report.flown, b.report.flown);
    }
}

#[test]
fn policy_guided_search_is_deterministic_whatever_the_thread_count() {
    let cfg = ReplannerPreset::Default.config();
    let search = shipped_search(8, Objective::Reward, 2);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| evaluate_replanner(&cfg, ReplannerAgent::Trained(&search), 60, 5).unwrap())
    };
    let (one, two, again) = (run(1), run(2), run(2));
    let (mut searched, mut repaired) = (0, 0);
    for ((a, b), c) in one.iter().zip(&two).zip(&again) {
        assert_eq!(a.report.outcome, b.report.outcome);
        assert_eq!(a.report.flown, b.report.flown);
        assert_eq!(b.report.flown, c.report.flown);
        for (ra, rb) in a.report.replans.iter().zip(&b.report.replans) {
            assert_eq!(ra.action, rb.action);
            assert_eq!(ra.candidates_checked, rb.candidates_checked);
        }
        searched += a
            .report
            .replans
            .iter()
            .filter(|r| r.candidates_checked >= 8)
            .count();
        repaired += a
            .report
            .replans
            .iter()
            .filter(|r| r.candidates_checked == 9 && r.verdict == "accepted")
            .count();
    }
    assert!(searched > 0, "60 crossings ask the policy somewhere");
    assert!(
        repaired > 0,
        "Newton steps repair some decision of 60 crossings"
    );
}

#[test]
fn one_candidate_flies_exactly_as_the_policy_alone() {
    let cfg = ReplannerPreset::Default.config();
    let checkpoint = pretrained::replanner(ReplannerPreset::Default)
        .checkpoint()
        .unwrap();
    let search = shipped_search(1, Objective::Reward, 0);
    let flights = evaluate_replanner(&cfg, ReplannerAgent::Trained(&search), 40, 1).unwrap();
    let mut asked = 0;
    for f in &flights {
        assert_eq!(f.forest, episode_forest(&cfg, 1, f.episode));
        // The policy as a plain relocator, as every evaluation flew it before the search.
        let alone = fly(&cfg, &f.forest, &mut FastPolicy::new(&checkpoint)).unwrap();
        assert_eq!(f.report.outcome, alone.outcome);
        assert_eq!(f.report.flown, alone.flown);
        assert_eq!(f.report.replans.len(), alone.replans.len());
        for (a, b) in f.report.replans.iter().zip(&alone.replans) {
            assert_eq!((&a.action, &a.verdict), (&b.action, &b.verdict));
            assert!(a.candidates_checked <= 1);
            asked += a.candidates_checked;
        }
    }
    assert!(asked > 0, "40 crossings ask the policy somewhere");
}
