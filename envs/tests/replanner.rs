//! The replanner world (docs/replanner.md): the one-decision environment, the decision's fast scoring path
//! against a direct check of the new spline, the safety rule (3.33), local support of the
//! relocation (3.29), and the closed-loop flight.

use knotfly_envs::bspline::Point;
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::constraints::{Tolerance, check_plan};
use knotfly_envs::replanner::decision::choose_moved;
use knotfly_envs::replanner::flight::{Event, Flight, initial_plan};
use knotfly_envs::replanner::{
    ActionOrigin, Decision, DecisionError, EpisodeKind, Evaluation, MAX_RELOCATED, Outcome,
    Relocator, ReplannerConfig, ReplannerEnv, ReplannerPreset, Verdict, fly, observation,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A solvable configuration (long sensor, several points) so that both feasible and infeasible
/// relocations occur.
fn roomy() -> ReplannerConfig {
    let mut cfg = ReplannerConfig::thesis();
    cfg.sensor.range = 10.0;
    cfg.forest.run_up = 11.0;
    cfg.j_max = 200.0;
    cfg.relocated_points = 2;
    cfg
}

fn decision_for(cfg: &ReplannerConfig, seed: u64) -> Decision {
    let mut env = ReplannerEnv::new(cfg.clone(), 0);
    let mut obs = vec![0.0; cfg.observation_dim()];
    env.reset(Some(seed), &mut obs).unwrap();
    env.decision().unwrap().clone()
}

#[test]
fn env_is_deterministic_for_a_seed() {
    let cfg = roomy();
    let run = |seed| {
        let mut env = ReplannerEnv::new(cfg.clone(), 99);
        let mut obs = vec![0.0; cfg.observation_dim()];
        env.reset(Some(seed), &mut obs).unwrap();
        let first = obs.clone();
        let action = vec![0.3f32; cfg.action_dim()];
        let step = env.step(&action, &mut obs).unwrap();
        (first, step.reward, step.terminated)
    };
    let (a, ra, ta) = run(5);
    let (b, rb, tb) = run(5);
    assert_eq!(a, b);
    assert_eq!(ra.to_bits(), rb.to_bits());
    assert!(ta && tb, "one decision per episode: the step terminates");
    let (c, _, _) = run(6);
    assert_ne!(a, c, "different seeds give different scenarios");
    assert!(a.iter().all(|x| x.is_finite()));
}

#[test]
fn env_continues_its_own_stream_without_a_seed() {
    let cfg = roomy();
    let mut env = ReplannerEnv::new(cfg.clone(), 3);
    let mut first = vec![0.0; cfg.observation_dim()];
    let mut second = first.clone();
    env.reset(None, &mut first).unwrap();
    env.reset(None, &mut second).unwrap();
    assert_ne!(first, second);
    let mut again = ReplannerEnv::new(cfg.clone(), 3);
    let mut replay = vec![0.0; cfg.observation_dim()];
    again.reset(None, &mut replay).unwrap();
    assert_eq!(
        first, replay,
        "the env's RNG is its own, seeded at construction"
    );
}

#[test]
fn fast_scoring_and_the_scoring_of_the_new_spline_agree_with_a_direct_check() {
    let cfg = roomy();
    let mut rng = StdRng::seed_from_u64(11);
    let mut seen = std::collections::HashSet::new();
    let (mut certified, mut tightest) = (0, 0.0f64);
    for seed in 0..40 {
        let d = decision_for(&cfg, seed);
        // Random actions of several sizes, and a lateral sweep (the same sideways push on every
        // moved point), which is where feasible relocations live.
        let random = [0.0f32, 0.002, 0.005, 0.01, 0.03, 0.1, 0.4].map(|scale| {
            (0..cfg.action_dim())
                .map(|_| scale * rng.random_range(-1.0f32..1.0))
                .collect::<Vec<f32>>()
        });
        let lateral = (-40..=40).map(|k| {
            (0..cfg.action_dim())
                .map(|c| if c % 2 == 1 { k as f32 * 0.005 } else { 0.0 })
                .collect::<Vec<f32>>()
        });
        for action in random.into_iter().chain(lateral) {
            let disp = d.displacements(&action);
            let fast = d.evaluate(&disp);
            let plan = d.apply(&disp).unwrap();
            let direct = check_plan(
                &plan,
                d.modified_interval(),
                &d.sensed,
                &d.limits,
                d.yaw,
                cfg.samples_per_span,
                Tolerance::EXACT,
            )
            .unwrap();
            assert_eq!(fast.verdict, direct, "seed {seed}, action {action:?}");
            // The scoring `replan` returns plans on: the new spline's own polynomials.
            let scored = d.score_plan(&plan).unwrap();
            assert_eq!(scored.verdict, direct, "seed {seed}, action {action:?}");
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
            // An accepted plan's check is complete: the same cost and violation, and, where the
            // Bézier hulls prove a span, its bounds as margins, never above the sampled ones. A
            // rejected one stops at its first broken constraint.
            if scored.is_feasible() {
                assert!(close(scored.agility_cost, fast.agility_cost), "seed {seed}");
                assert_eq!(scored.violation, 0.0);
                let at_most = |a: f64, b: f64| a <= b + 1e-9 * (1.0 + b.abs());
                assert!(at_most(scored.clearance_margin, fast.clearance_margin));
                assert!(at_most(scored.limits_margin, fast.limits_margin));
                certified += 1;
                tightest = tightest.max(fast.limits_margin - scored.limits_margin);
            } else {
                assert!(scored.violation > 0.0 && scored.violation <= fast.violation + 1e-9);
            }
            seen.insert(fast.verdict);
        }
        assert_eq!(
            d.score_plan(&d.before).unwrap_err(),
            DecisionError::OtherKnots,
            "the plan before the insertion has other knots"
        );
    }
    assert!(
        seen.contains(&Verdict::Accepted) && seen.len() >= 2,
        "verdicts seen: {seen:?}"
    );
    // Proofs stood for samples (margins below the sampled ones), and their bounds stay close to
    // the samples (0.103 of the normalised slack at most here).
    assert!(
        certified > 0 && tightest > 1e-6 && tightest < 0.15,
        "{certified} feasible, limits margins up to {tightest} below the sampled"
    );
}

#[test]
fn the_thesis_action_is_the_relocation_itself_from_a_zero_origin() {
    // The thesis's own action (ActionOrigin::Zero): a zero action leaves the new control points
    // where knot insertion put them, and a component of ±1 moves a point by the action bound.
    let mut cfg = roomy();
    cfg.action_origin = ActionOrigin::Zero;
    let d = decision_for(&cfg, 7);
    let still = vec![0.0f32; cfg.action_dim()];
    assert!(d.displacements(&still).iter().all(|v| v.norm() == 0.0));
    assert_eq!(
        d.apply(&d.displacements(&still)).unwrap().spline,
        d.inserted.spline
    );
    let mut push = still.clone();
    push[1] = 1.0;
    let moved = d.displacements(&push);
    assert!((moved[0].norm() - d.action_bound()).abs() < 1e-12);
    assert!(moved[1..].iter().all(|v| v.norm() == 0.0));
    // The shipped origin (the smooth push) is not zero on the same decision.
    let smooth = decision_for(&roomy(), 7);
    assert!(smooth.action_origin().iter().any(|v| v.norm() > 0.0));
}

#[test]
fn insertion_keeps_the_plan_and_relocation_stays_local() {
    let cfg = roomy();
    for seed in 0..20 {
        let d = decision_for(&cfg, seed);
        assert_eq!(d.inserted.spline.len(), d.before.spline.len() + 1);
        assert!(d.inserted.spline.knots().contains(&d.u_bar));
        let disp = d.displacements(&vec![0.5; cfg.action_dim()]);
        let after = d.apply(&disp).unwrap();
        let (lo, hi) = d.modified_interval();
        for k in 0..=2000 {
            let u = k as f64 / 2000.0;
            let before = d.before.spline.point(u).unwrap();
            let inserted = d.inserted.spline.point(u).unwrap();
            assert!((before - inserted).norm() <= 1e-9 * before.norm().max(1.0));
            if u < lo || u >= hi {
                assert_eq!(
                    after.spline.point(u).unwrap(),
                    inserted,
                    "u = {u} outside [{lo}, {hi})"
                );
            }
        }
    }
}

#[test]
fn moved_points_obey_the_safety_rule_and_violations_are_rejected() {
    let cfg = roomy();
    for seed in 0..20 {
        let d = decision_for(&cfg, seed);
        let earliest = d.u0 + cfg.latency_budget_s / d.before.duration();
        for &i in &d.moved {
            assert!(
                d.inserted.spline.knots()[i] >= earliest,
                "seed {seed}: P{i} breaks (3.33)"
            );
        }
        // The control point just before the first safe one has its support starting too early.
        let early = d.moved[0] - 1;
        let knots = d.inserted.spline.knots();
        if knots[early] < earliest && early > 0 {
            let r = Decision::with_moved(&d.before, d.u0, &d.sensed, &[0], &cfg, vec![early]);
            assert!(
                matches!(r, Err(DecisionError::SafetyRule { index, .. }) if index == early),
                "seed {seed}: {r:?}"
            );
        }
        // The goal's control points never move.
        let last = d.inserted.spline.len() - 1;
        let r = Decision::with_moved(&d.before, d.u0, &d.sensed, &[0], &cfg, vec![last]);
        assert!(matches!(r, Err(DecisionError::NotMovable { .. })));
    }
}

#[test]
fn near_the_goal_every_point_the_safety_rule_allows_moves() {
    let cfg = roomy();
    let d = decision_for(&cfg, 0);
    let spline = &d.inserted.spline;
    let (n, knots) = (spline.len() - 1, spline.knots());
    // With room, exactly the configured count moves.
    let earliest = d.u0 + cfg.latency_budget_s / d.before.duration();
    let room = choose_moved(spline, d.u_bar, earliest, MAX_RELOCATED).unwrap();
    assert_eq!(room.len(), MAX_RELOCATED);
    // Near the goal only P_{n−2} and P_{n−1} obey (3.33) (P_n, the goal, never moves): both move.
    let late = choose_moved(spline, 1.0 - 1e-3, knots[n - 2], MAX_RELOCATED).unwrap();
    assert_eq!(late, vec![n - 2, n - 1]);
    assert!(matches!(
        choose_moved(spline, 1.0 - 1e-3, knots[n] + 1e-9, 3),
        Err(DecisionError::NoSafeControlPoint)
    ));
    // The observation keeps its layout: the missing point's slots are zero and the other
    // obstacles stay in their own slots.
    let fewer = Decision::with_moved(&d.before, d.u0, &d.sensed, &[0], &cfg, vec![d.moved[0]]);
    let fewer = fewer.unwrap();
    let (mut full_obs, mut fewer_obs) = (
        vec![1.0; cfg.observation_dim()],
        vec![1.0; cfg.observation_dim()],
    );
    observation::write(&d, &cfg, &mut full_obs);
    observation::write(&fewer, &cfg, &mut fewer_obs);
    let points = 9 + 3 * cfg.relocated_points;
    assert_eq!(fewer_obs[9..12], full_obs[9..12]);
    assert!(fewer_obs[12..points].iter().all(|&x| x == 0.0));
    assert_eq!(fewer_obs[points..], full_obs[points..]);
}

#[test]
fn the_plan_before_u0_plus_delta_never_changes() {
    let cfg = roomy();
    for seed in 0..20 {
        let d = decision_for(&cfg, seed);
        let after = d
            .apply(&d.displacements(&vec![1.0; cfg.action_dim()]))
            .unwrap();
        let earliest = d.u0 + cfg.latency_budget_s / d.before.duration();
        for k in 0..=200 {
            let u = earliest * k as f64 / 200.0;
            assert_eq!(
                after.spline.point(u).unwrap(),
                d.inserted.spline.point(u).unwrap()
            );
        }
    }
}

struct Zero;
impl Relocator for Zero {
    fn relocate(&mut self, d: &Decision, _: &[f32]) -> Vec<f32> {
        vec![0.0; 2 * d.moved.len()]
    }
}

#[test]
fn flights_are_deterministic_and_a_do_nothing_policy_fails_on_a_blocked_line() {
    let cfg = roomy();
    let mut rng = StdRng::seed_from_u64(2);
    let forest = cfg.sample_forest(&mut rng);
    let a = fly(&cfg, &forest, &mut Zero).unwrap();
    let b = fly(&cfg, &forest, &mut Zero).unwrap();
    assert_eq!(a.outcome, b.outcome);
    assert_eq!(a.flown, b.flown);
    // An obstacle dead on the straight line: doing nothing cannot succeed.
    let mut blocked = forest.clone();
    blocked.obstacles = vec![Obstacle {
        center: blocked.start + (blocked.goal - blocked.start) * 0.5,
        radius: 0.3,
    }];
    let r = fly(&cfg, &blocked, &mut Zero).unwrap();
    assert_ne!(r.outcome, Outcome::Success);
    // With no obstacles at all the straight plan is flown to the goal.
    blocked.obstacles.clear();
    let r = fly(&cfg, &blocked, &mut Zero).unwrap();
    assert_eq!(r.outcome, Outcome::Success);
    assert!(r.replans.is_empty());
}

#[test]
fn an_unseen_obstacle_on_the_path_is_a_collision() {
    // Sensor range 0: nothing is ever sensed, so the vehicle flies into the obstacle.
    let mut cfg = roomy();
    cfg.sensor.range = 1e-9;
    let mut rng = StdRng::seed_from_u64(4);
    let mut forest = cfg.sample_forest(&mut rng);
    // The line passes 0.1 m from the disc's edge: inside the inflated disc (3.40), but the disc
    // never reaches the vehicle, so even a zero-range sensor never sees it.
    let dir = (forest.goal - forest.start).normalize();
    let side = Point::new(-dir.y, dir.x);
    forest.obstacles = vec![Obstacle {
        center: forest.start + (forest.goal - forest.start) * 0.5 + side * 0.4,
        radius: 0.3,
    }];
    let r = fly(&cfg, &forest, &mut Zero).unwrap();
    assert!(r.replans.is_empty());
    assert_eq!(
        r.outcome,
        Outcome::Failure(knotfly_envs::replanner::FailureReason::Collision)
    );
}

#[test]
fn the_sensor_reveals_the_obstacle_ahead_before_the_flight_reaches_it() {
    let cfg = roomy();
    let mut rng = StdRng::seed_from_u64(8);
    let mut forest = cfg.sample_forest(&mut rng);
    let dir = (forest.goal - forest.start).normalize();
    forest.obstacles = vec![Obstacle {
        center: forest.start + dir * 14.0,
        radius: 0.2,
    }];
    let mut flight = Flight::new(&cfg, &forest).unwrap();
    match flight.next_event().unwrap() {
        Event::Conflict { group, sensed, .. } => {
            assert_eq!(group, vec![0]);
            let p = flight.plan.spline.point(flight.u).unwrap();
            let distance = (p - sensed[0].center).norm();
            // First seen when the disc's edge enters the 10 m range (5 cm steps at 9.75 m/s).
            assert!(
                distance <= 10.0 + 0.2 && distance > 10.0 + 0.2 - 0.06,
                "{distance}"
            );
        }
        Event::Goal => panic!("the obstacle on the line must conflict"),
    }
}

#[test]
fn bad_inputs_give_errors() {
    let cfg = roomy();
    let mut env = ReplannerEnv::new(cfg.clone(), 0);
    let mut obs = vec![0.0; cfg.observation_dim()];
    assert_eq!(
        env.step(&vec![0.0; cfg.action_dim()], &mut obs),
        Err(EnvError::NotReset)
    );
    let mut short = vec![0.0; 3];
    assert!(matches!(
        env.reset(Some(1), &mut short),
        Err(EnvError::Dimension { .. })
    ));
    env.reset(Some(1), &mut obs).unwrap();
    assert!(matches!(
        env.step(&[0.0], &mut obs),
        Err(EnvError::Dimension { .. })
    ));
    // Non-finite actions are treated as zero, never propagated.
    let step = env
        .step(&vec![f32::NAN; cfg.action_dim()], &mut obs)
        .unwrap();
    assert!(step.reward.is_finite());

    let d = decision_for(&cfg, 1);
    let nan_obstacle = [Obstacle::new(f64::NAN, 0.0, 0.2)];
    assert!(matches!(
        Decision::new(&d.before, d.u0, &nan_obstacle, &[0], &cfg),
        Err(DecisionError::NonFinite { .. })
    ));
    assert!(Decision::new(&d.before, f64::NAN, &d.sensed, &[0], &cfg).is_err());
    assert!(Decision::new(&d.before, 2.0, &d.sensed, &[0], &cfg).is_err());
    assert!(matches!(
        Decision::new(&d.before, d.u0, &d.sensed, &[], &cfg),
        Err(DecisionError::NoConflict)
    ));
    // Too late: the obstacle is behind every control point the safety rule lets move.
    let late = Decision::new(
        &d.before,
        0.999,
        &[Obstacle {
            center: d.before.spline.point(1.0).unwrap() + Point::new(0.0, 0.0),
            radius: 0.2,
        }],
        &[0],
        &cfg,
    );
    assert!(
        matches!(late, Err(DecisionError::NoSafeControlPoint)),
        "{late:?}"
    );
    let mut bad = cfg.clone();
    bad.sensor.range = -1.0;
    assert_eq!(bad.validate().unwrap_err().field, "sensor.range");
}

/// Conflict detection skips the samples its speed bound shows cannot be inside a disc; it must
/// find exactly what a test of every sample finds, on the same grid.
#[test]
fn conflict_detection_finds_what_testing_every_sample_finds() {
    use knotfly_envs::bspline::{SplineEvaluator, Trajectory};
    use knotfly_envs::replanner::conflict::{
        conflict_group, conflicts, first_conflict_group, span_samples,
    };
    use knotfly_envs::replanner::flight::CONFLICT_GROUP_RADIUS;
    let every_sample = |plan: &Trajectory, u0: f64, obstacles: &[Obstacle], clearance: f64| {
        let per_span = ReplannerConfig::default_preset().samples_per_span;
        let mut curve = SplineEvaluator::new(&plan.spline);
        let mut found: Vec<(usize, f64)> = Vec::new();
        for (_, a, b) in plan.spline.spans().filter(|&(_, _, b)| b >= u0) {
            let a = a.max(u0);
            let count = span_samples(plan, a, b, per_span);
            let h = (b - a) / count as f64;
            for s in 0..=count {
                let u = (a + h * s as f64).min(1.0);
                let p = curve.point(u).unwrap();
                for (i, o) in obstacles.iter().enumerate() {
                    let inside = (p - o.center).norm() < o.radius + clearance;
                    if inside && !found.iter().any(|&(j, _)| j == i) {
                        found.push((i, u));
                    }
                }
            }
        }
        found.sort_by(|x, y| x.1.total_cmp(&y.1));
        found
    };
    let cfg = ReplannerConfig::default_preset();
    let mut rng = StdRng::seed_from_u64(5);
    let (mut hits, mut groups_of_several) = (0, 0);
    for seed in 0..30 {
        // Denser forests on odd seeds, so that some conflicts group several obstacles.
        let mut cfg = cfg.clone();
        cfg.forest.density *= 1.0 + 3.0 * (seed % 2) as f64;
        let forest = cfg.sample_forest(&mut StdRng::seed_from_u64(seed));
        let plan = Flight::new(&cfg, &forest).unwrap().plan;
        let u0 = rng.random_range(0.0..0.5);
        let found = conflicts(
            &plan,
            u0,
            &forest.obstacles,
            cfg.clearance(),
            cfg.samples_per_span,
        )
        .unwrap();
        let expected = every_sample(&plan, u0, &forest.obstacles, cfg.clearance());
        assert_eq!(found, expected, "forest {seed}");
        hits += found.len();
        // The replan's narrowed scan finds the same group as the full one.
        let group = conflict_group(
            &plan,
            u0,
            &forest.obstacles,
            cfg.clearance(),
            cfg.samples_per_span,
            CONFLICT_GROUP_RADIUS,
        )
        .unwrap();
        let expected_group =
            first_conflict_group(&expected, &forest.obstacles, CONFLICT_GROUP_RADIUS);
        assert_eq!(group, expected_group, "forest {seed}");
        groups_of_several += usize::from(group.len() > 1);
    }
    assert!(
        hits > 10,
        "the forests must put obstacles on the plans ({hits} found)"
    );
    assert!(
        groups_of_several > 0,
        "some conflicts must group several obstacles"
    );
}

/// `sensitivities` on every sample scores as `evaluate` does (up to rounding), and its gradients
/// are the scores' own: central differences (1 µm) of `evaluate`, or on every 4th sample of
/// `sensitivities`' own scores, agree with them at random relocations around the action origin,
/// feasible and infeasible.
#[test]
fn sensitivities_are_the_gradients_of_the_scores() {
    let cfg = roomy();
    let mut rng = StdRng::seed_from_u64(17);
    let (mut moving, mut infeasible) = ([0; 3], 0);
    for seed in 0..40 {
        let d = decision_for(&cfg, seed);
        let action: Vec<f32> = (0..cfg.action_dim())
            .map(|_| rng.random_range(-0.1..0.1))
            .collect();
        let at = d.displacements(&action);
        let s = d.sensitivities(&at, 1).unwrap();
        // The relocated spline's own polynomials: `evaluate`'s scores up to rounding.
        let scores = |e: Evaluation| [e.clearance_margin, e.limits_margin, e.violation];
        let fast = d.evaluate(&at);
        assert_eq!(s.verdict, fast.verdict, "seed {seed}");
        for (a, b) in s.scores.into_iter().zip(scores(fast)) {
            assert!(
                (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                "seed {seed}: {a} against {b}"
            );
        }
        infeasible += usize::from(!fast.is_feasible());
        let every: &dyn Fn(&[Point]) -> [f64; 3] = &|v| scores(d.evaluate(v));
        let fourth: &dyn Fn(&[Point]) -> [f64; 3] = &|v| d.sensitivities(v, 4).unwrap().scores;
        for (stride, score) in [(1, every), (4, fourth)] {
            let s = d.sensitivities(&at, stride).unwrap();
            let h = 1e-6;
            for j in 0..d.moved.len() {
                for axis in [Point::x(), Point::y()] {
                    let nudged = |sign: f64| {
                        let mut v = at.clone();
                        v[j] += axis * (sign * h);
                        score(&v)
                    };
                    let (up, down) = (nudged(1.0), nudged(-1.0));
                    for k in 0..3 {
                        let difference = (up[k] - down[k]) / (2.0 * h);
                        let gradient = s.gradients[j][k].dot(&axis);
                        assert!(
                            (difference - gradient).abs() <= 1e-4 * (1.0 + gradient.abs()),
                            "seed {seed}, stride {stride}, point {j}, score {k}: {gradient} against {difference}"
                        );
                        moving[k] += usize::from(gradient.abs() > 1e-3);
                    }
                }
            }
        }
    }
    // Every score moves somewhere, so the comparison is not of zeros.
    assert!(
        moving.iter().all(|&n| n >= 20) && infeasible >= 5,
        "non-zero gradients per score {moving:?}, {infeasible} infeasible"
    );
}

/// Repair episodes are the one-decision episodes whose action origin the check rejects, and
/// their observation is the usual one followed by the repair block of that origin.
#[test]
fn repair_episodes_are_the_decisions_whose_origin_is_rejected() {
    let cfg = roomy();
    let dim = EpisodeKind::Repair.observation_dim(&cfg);
    assert_eq!(
        dim,
        cfg.observation_dim() + observation::repair_dimension(cfg.action_dim())
    );
    let mut env = ReplannerEnv::with_episodes(cfg.clone(), EpisodeKind::Repair, 5);
    assert_eq!(env.spec().observation_dim, dim);
    let mut obs = vec![0.0; dim];
    for _ in 0..20 {
        env.reset(None, &mut obs).unwrap();
        let d = env.decision().unwrap().clone();
        let origin = d.score_plan(&d.apply(d.action_origin()).unwrap()).unwrap();
        assert!(!origin.is_feasible());
        let mut expected = vec![0.0; dim];
        let (base, block) = expected.split_at_mut(cfg.observation_dim());
        observation::write(&d, &cfg, base);
        observation::write_repair(&d, block).unwrap();
        assert_eq!(obs, expected);
        // Rejected, so the block says so, with a positive excess.
        let at = cfg.observation_dim();
        assert_eq!(obs[at + 3], 0.0);
        assert!(obs[at + 2] > 0.0 || obs[at] < 0.0 || obs[at + 1] < 0.0);
        let step = env.step(&vec![0.0; cfg.action_dim()], &mut obs).unwrap();
        assert!(step.terminated && step.reward <= cfg.infeasible_reward);
    }
}

// The forest crossing (docs/replanner.md, "World").

fn crossings(cfg: &ReplannerConfig, count: u64) -> Vec<knotfly_envs::forest::Forest> {
    (0..count)
        .map(|seed| cfg.sample_forest(&mut StdRng::seed_from_u64(seed)))
        .collect()
}

#[test]
fn nothing_is_within_the_sensor_range_of_the_start() {
    for preset in ReplannerPreset::ALL {
        let cfg = preset.config();
        for forest in crossings(&cfg, 300) {
            for o in &forest.obstacles {
                let gap = (o.center - forest.start).norm() - o.radius;
                assert!(
                    gap > cfg.sensor.range,
                    "{preset}: an obstacle {gap} m from the start"
                );
            }
            // And the flight senses nothing on its first tick.
            let mut flight = Flight::new(&cfg, &forest).unwrap();
            assert!(flight.sensed().is_empty());
            let _ = flight.next_event().unwrap();
            let first = flight.u * flight.plan.duration();
            assert!(first > 0.0 || forest.obstacles.is_empty());
        }
    }
}

#[test]
fn the_last_control_points_act_outside_the_square() {
    for preset in ReplannerPreset::ALL {
        let cfg = preset.config();
        for forest in crossings(&cfg, 300) {
            let plan = initial_plan(&cfg, &forest).unwrap();
            let spline = &plan.spline;
            let (p, n) = (spline.degree(), spline.len() - 1);
            // N_{n−p}, …, N_n are non-zero only on [u_{n−p}, 1].
            let from = spline.knots()[n - p];
            for k in 0..=200 {
                let u = from + (1.0 - from) * k as f64 / 200.0;
                let point = spline.point(u).unwrap();
                assert!(
                    forest.distance_to_square(point) > 0.0,
                    "{preset}: u {u} inside"
                );
            }
            for q in &spline.control_points()[n - p..] {
                assert!(forest.distance_to_square(*q) > 0.0);
            }
            // The plan is the crossing: start and goal at cruise speed, the chord on it.
            assert_eq!(spline.point(0.0).unwrap(), forest.start);
            assert!((spline.point(1.0).unwrap() - forest.goal).norm() < 1e-9);
        }
    }
}

#[test]
fn chords_are_at_least_the_minimum_and_shared_by_the_presets() {
    let (thesis, default) = (
        ReplannerPreset::Thesis.config(),
        ReplannerPreset::Default.config(),
    );
    assert_ne!(thesis.forest.run_up, default.forest.run_up);
    for (a, b) in crossings(&thesis, 300)
        .into_iter()
        .zip(crossings(&default, 300))
    {
        assert!((a.exit - a.entry).norm() >= thesis.forest.min_chord);
        assert_eq!(a.obstacles, b.obstacles);
        assert_eq!((a.entry, a.exit), (b.entry, b.exit));
    }
}

#[test]
fn crossings_are_deterministic_whatever_the_thread_count() {
    use rayon::prelude::*;
    let cfg = ReplannerPreset::Default.config();
    let draw = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            (0..64u64)
                .into_par_iter()
                .map(|seed| cfg.sample_forest(&mut StdRng::seed_from_u64(seed)))
                .collect::<Vec<_>>()
        })
    };
    let one = draw(1);
    assert_eq!(one, draw(2));
    assert_eq!(one, draw(3));
    assert_ne!(one[0], one[1]);
}

#[test]
fn bad_world_parameters_are_refused_by_name() {
    let refused = |edit: fn(&mut ReplannerConfig)| {
        let mut cfg = ReplannerPreset::Default.config();
        edit(&mut cfg);
        cfg.validate().unwrap_err().field
    };
    assert_eq!(refused(|c| c.forest.run_up = -1.0), "forest.run_up");
    assert_eq!(
        refused(|c| c.forest.run_up = c.sensor.range),
        "forest.run_up"
    );
    assert_eq!(refused(|c| c.forest.min_chord = 30.0), "forest.min_chord");
    assert_eq!(refused(|c| c.forest.run_out = 1.0), "forest.run_out");
    assert_eq!(refused(|c| c.forest.side = f64::NAN), "forest.side");
    assert_eq!(
        refused(|c| c.control_points_per_metre = 0.0),
        "control_points_per_metre"
    );
}
