//! End to end across the crates for plan-level replanning (docs/replanner.md, "Horizon
//! optimizer", "Whole-forest ceiling" and "CL-RRT*"): every trace line re-checked from its own numbers with
//! an implementation other than the one that made it, a wall with one gap, and determinism.

use knotfly::envs::bspline::Point;
use knotfly::envs::flatness::GRAVITY;
use knotfly::envs::forest::{Forest, Obstacle};
use knotfly::envs::replanner::flight::initial_plan;
use knotfly::envs::replanner::{
    FailureReason, Outcome, PlanOutcome, ReplanOutcome, ReplannerPreset, replan, replan_with,
};
use knotfly::policies::replanner::{Ceiling, ClRrt, Horizon, Oracle};
use knotfly_training::replanner::eval::{ReplannerAgent, evaluate_replanner};
use knotfly_training::replanner::report::trace_lines;
use serde_json::Value;

mod common;
use common::{limits, numbers, obstacles, spline};

/// The re-check docs/cli.md "Traces" describes, from `knots_before`, `control_points_before`,
/// `knots_after`, `control_points_after`, `duration_s`, `u0`, `obstacles` and `limits` alone, by
/// pointwise basis-function evaluation (A2.3, [`BSpline::derivatives`]; the replan's check
/// evaluates span polynomials): the plan equals the previous one on [u0, u0 + δ/T], and from
/// there to its end every 2 ms sample keeps the clearance (within 1 mm) and the speed band,
/// ‖a‖, ‖j‖ and the total tilt atan(‖a‖/g), which bounds the roll and the pitch (within 1 %).
fn recheck_line(v: &Value) {
    let duration = v["duration_s"].as_f64().unwrap();
    let before = spline(v, "knots_before", "control_points_before");
    let after = spline(v, "knots_after", "control_points_after");
    let limits = limits(v);
    let obstacles = obstacles(v);
    let u0 = v["u0"].as_f64().unwrap();
    let safe = (u0 + limits.latency_budget_s / duration).min(1.0);
    for k in 0..=200 {
        let u = u0 + (safe - u0) * k as f64 / 200.0;
        let (a, b) = (before.point(u).unwrap(), after.point(u).unwrap());
        assert!(
            (a - b).norm() < 1e-8,
            "u = {u}: the plan before u0 + δ changed"
        );
    }
    let steps = ((1.0 - safe) * duration / 0.002).ceil() as usize;
    let mut d = [Point::zeros(); 4];
    for k in 0..=steps {
        let u = safe + (1.0 - safe) * k as f64 / steps as f64;
        after.derivatives(u.min(1.0), &mut d).unwrap();
        let (pos, vel, acc, jerk) = (
            d[0],
            d[1] / duration,
            d[2] / duration.powi(2),
            d[3] / duration.powi(3),
        );
        for o in &obstacles {
            assert!(
                (pos - o.center).norm() >= o.radius + limits.clearance - 1e-3,
                "u = {u}: collision with {o:?}"
            );
        }
        let speed = vel.norm();
        assert!(
            speed >= 0.99 * limits.v_min && speed <= 1.01 * limits.v_max,
            "u = {u}: speed {speed}"
        );
        assert!(
            acc.norm() <= 1.01 * limits.a_max,
            "u = {u}: ‖a‖ = {}",
            acc.norm()
        );
        assert!(
            jerk.norm() <= 1.01 * limits.j_max,
            "u = {u}: ‖j‖ = {}",
            jerk.norm()
        );
        assert!(
            (acc.norm() / GRAVITY).atan() <= 1.01 * limits.tilt_max,
            "u = {u}: tilt"
        );
    }
    // The knots it inserted are the new knots, and `moved` names control points of the new plan.
    let mut knots = numbers(&v["knots_before"]);
    knots.extend(numbers(&v["u_bar"]));
    knots.sort_by(f64::total_cmp);
    assert_eq!(knots, numbers(&v["knots_after"]));
    assert!(v["action"].as_array().unwrap().is_empty());
    let moved = v["moved"].as_array().unwrap();
    assert!(!moved.is_empty());
    assert!(
        moved
            .iter()
            .all(|m| (m.as_u64().unwrap() as usize) < after.len())
    );
}

#[test]
fn horizon_ceiling_and_cl_rrt_traces_recheck_from_their_own_numbers() {
    let cfg = ReplannerPreset::Default.config();
    recheck_traces(&cfg, ReplannerAgent::Horizon(Horizon::default()), 30, 3);
    recheck_traces(&cfg, ReplannerAgent::Ceiling(Ceiling::default()), 8, 3);
    recheck_traces(&cfg, ReplannerAgent::ClRrt(&ClRrt::default()), 30, 3);
}

/// Every accepted replan of `horizon` in the first world of the recorded evaluations (`default`,
/// ρ 0.1, seed 1, 500 crossings) re-checks from its trace line.
#[test]
fn every_horizon_replan_of_a_recorded_evaluation_rechecks() {
    let cfg = ReplannerPreset::Default.config();
    let accepted = recheck_traces(&cfg, ReplannerAgent::Horizon(Horizon::default()), 500, 1);
    assert!(
        accepted > 500,
        "{accepted} accepted replans in 500 crossings"
    );
}

/// Every accepted replan of `cl-rrt` in the first world of its recorded table (`default`, ρ 0.1,
/// seed 1, 500 crossings, the first feasible trajectory) re-checks from its trace line.
#[test]
fn every_cl_rrt_replan_of_a_recorded_evaluation_rechecks() {
    let cfg = ReplannerPreset::Default.config();
    let accepted = recheck_traces(&cfg, ReplannerAgent::ClRrt(&ClRrt::default()), 500, 1);
    assert!(
        accepted > 500,
        "{accepted} accepted replans in 500 crossings"
    );
}

/// Every accepted replan of the shipped horizon-decision policy on `default`, ρ 0.1, seed 1 (500
/// crossings, as its evaluation flies them) re-checks from its trace line.
#[test]
fn every_learned_horizon_replan_of_an_evaluation_rechecks() {
    let cfg = knotfly::envs::replanner::ReplannerConfig {
        decision: knotfly::envs::replanner::DecisionKind::Horizon,
        ..ReplannerPreset::Default.config()
    };
    let replanner = knotfly::policies::HorizonReplanner::default_policy().unwrap();
    let accepted = recheck_traces(&cfg, ReplannerAgent::Learned(replanner.planner()), 500, 1);
    assert!(
        accepted > 500,
        "{accepted} accepted replans in 500 crossings"
    );
}

/// Flies `episodes` crossings of run `seed` with `agent`, re-checks every accepted trace line
/// ([`recheck_line`]) and returns how many there were; no flight collides or breaks a limit.
fn recheck_traces(
    cfg: &knotfly::envs::replanner::ReplannerConfig,
    agent: ReplannerAgent<'_>,
    episodes: u64,
    seed: u64,
) -> u64 {
    let flights = evaluate_replanner(cfg, agent, episodes, seed).unwrap();
    let mut accepted = 0;
    for line in trace_lines(cfg, &flights) {
        let v: Value = serde_json::from_str(&line).unwrap();
        assert!(
            v["u_bar"].is_array(),
            "a plan-level line writes u_bar as an array"
        );
        // A sampling planner's line says what its search drew; an accepted one, when it found
        // the plan it flies.
        let search = &v["search"];
        assert_eq!(search.is_null(), agent.name() != "cl-rrt", "{search}");
        if let Some(samples) = search["samples"].as_u64() {
            let first = search["first_feasible_samples"].as_u64();
            assert_eq!(first.is_some(), v["verdict"] == "accepted", "{search}");
            assert!(first.is_none_or(|f| (1..=samples).contains(&f)), "{search}");
        }
        if v["verdict"] == "accepted" {
            recheck_line(&v);
            accepted += 1;
        } else {
            assert!(v["knots_after"].is_null());
        }
    }
    assert!(
        accepted >= episodes / 2,
        "{}: {accepted} accepted replans",
        agent.name()
    );
    for f in &flights {
        assert!(!matches!(
            f.report.outcome,
            Outcome::Failure(FailureReason::Collision | FailureReason::ConstraintViolation)
        ));
    }
    accepted
}

/// A wall of obstacles across the whole square, 8 m into it, with one gap 3.4 m to the left of
/// the straight plan (obstacles 0.6 m apart, radius 0.3 m: no vehicle passes between two).
fn wall_with_a_gap() -> Forest {
    let obstacles = (0..28)
        .map(|k| 2.0 + 0.6 * k as f64)
        .filter(|y| !(12.5..=14.5).contains(y))
        .map(|y| Obstacle::new(8.0, y, 0.3))
        .collect();
    Forest {
        side: 20.0,
        obstacles,
        start: Point::new(-21.0, 10.0),
        entry: Point::new(0.0, 10.0),
        exit: Point::new(20.0, 10.0),
        goal: Point::new(35.0, 10.0),
    }
}

#[test]
fn horizon_finds_the_gap_in_a_wall_where_the_knot_decision_has_no_feasible_action() {
    let cfg = ReplannerPreset::Default.config();
    let forest = wall_with_a_gap();
    // The whole wall known, 16 m ahead of the vehicle on its straight initial plan.
    let plan = initial_plan(&cfg, &forest).unwrap();
    let length = (forest.goal - forest.start).norm();
    let u0 = (forest.entry.x - forest.start.x + 8.0 - 16.0) / length;
    let wall = &forest.obstacles;
    let mut scratch = Vec::new();
    let knot = replan(&cfg, &plan, u0, wall, &mut Oracle::default(), &mut scratch).unwrap();
    assert!(
        matches!(knot, ReplanOutcome::NoFeasibleRelocation { .. }),
        "the knot decision threads no gap 3.4 m aside: {knot:?}"
    );
    let horizon = replan_with(&cfg, &plan, u0, wall, &mut Horizon::default()).unwrap();
    let PlanOutcome::Replanned { plan: through, .. } = horizon else {
        panic!("horizon found no plan: {horizon:?}");
    };
    assert_crosses_the_gap(&through);
}

#[test]
fn cl_rrt_finds_the_gap_in_a_wall() {
    let cfg = ReplannerPreset::Default.config();
    let forest = wall_with_a_gap();
    let plan = initial_plan(&cfg, &forest).unwrap();
    let length = (forest.goal - forest.start).norm();
    let u0 = (forest.entry.x - forest.start.x + 8.0 - 16.0) / length;
    let outcome = replan_with(&cfg, &plan, u0, &forest.obstacles, &mut ClRrt::default()).unwrap();
    let PlanOutcome::Replanned { plan: through, .. } = outcome else {
        panic!("cl-rrt found no plan: {outcome:?}");
    };
    assert_crosses_the_gap(&through);
}

/// Where `plan` crosses the wall of [`wall_with_a_gap`], it is between the gap's discs.
fn assert_crosses_the_gap(plan: &knotfly::envs::bspline::Trajectory) {
    let crossing = (0..=4000)
        .map(|k| plan.spline.point(k as f64 / 4000.0).unwrap())
        .find(|p| (p.x - 8.0).abs() < 0.01)
        .expect("the new plan crosses x = 8");
    assert!(
        crossing.y > 12.2 && crossing.y < 14.6,
        "crossed the wall at y = {}",
        crossing.y
    );
}

#[test]
fn horizon_ceiling_and_cl_rrt_are_deterministic_whatever_the_thread_count() {
    let cfg = ReplannerPreset::Default.config();
    let cl_rrt = ClRrt::default();
    for (agent, episodes) in [
        (ReplannerAgent::Horizon(Horizon::default()), 24),
        (ReplannerAgent::Ceiling(Ceiling::default()), 6),
        (ReplannerAgent::ClRrt(&cl_rrt), 12),
    ] {
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| evaluate_replanner(&cfg, agent, episodes, 7).unwrap())
        };
        let (one, two, again) = (run(1), run(2), run(2));
        for ((a, b), c) in one.iter().zip(&two).zip(&again) {
            assert_eq!(a.report.outcome, b.report.outcome);
            assert_eq!(a.report.flown, b.report.flown);
            assert_eq!(b.report.flown, c.report.flown);
            assert_eq!(a.report.replans.len(), b.report.replans.len());
            let samples = |f: &knotfly_training::replanner::eval::EvaluatedFlight| {
                let searches = f.report.replans.iter().map(|r| r.search.map(|s| s.samples));
                searches.collect::<Vec<_>>()
            };
            assert_eq!(samples(a), samples(b));
        }
    }
}
