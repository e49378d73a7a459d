//! The horizon decision (docs/replanner.md, "The horizon decision"): its knots leave the curve
//! as it was, it moves only what the safety rule (3.33) lets move, and its environment is a
//! pure function of the seed.

use knotfly_envs::Env;
use knotfly_envs::replanner::horizon::decision::{STATIONS, observation_dim};
use knotfly_envs::replanner::horizon::{HorizonDecision, HorizonEnv};
use knotfly_envs::replanner::planner::{changed_points, inserted_knots, same_curve_on};
use knotfly_envs::replanner::{EpisodeKind, ReplannerPreset};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Decisions of `default` crossings, first conflicts and repair episodes alike.
fn decisions(count: usize) -> Vec<HorizonDecision> {
    let cfg = ReplannerPreset::Default.config();
    let mut obs = vec![0.0; observation_dim()];
    let mut out = Vec::new();
    for (seed, kind) in [(1, EpisodeKind::OneDecision), (2, EpisodeKind::Repair)] {
        let mut env = HorizonEnv::new(cfg.clone(), kind, seed);
        for _ in 0..count / 2 {
            env.reset(None, &mut obs).unwrap();
            out.push(env.decision().unwrap().clone());
        }
    }
    out
}

#[test]
fn inserted_knots_leave_the_curve_and_its_derivatives_unchanged() {
    for d in decisions(16) {
        let knots = inserted_knots(&d.before.spline, &d.base.spline);
        assert!(!knots.is_empty(), "at least the conflict group's knot");
        assert!(
            changed_points(&d.before.spline, &d.base.spline)
                .unwrap()
                .is_empty()
        );
        assert!(same_curve_on(&d.before.spline, &d.base.spline, (0.0, 1.0)).unwrap());
        for i in 0..=200 {
            let u = i as f64 / 200.0;
            let mut a = [knotfly_envs::Point::zeros(); 4];
            let mut b = a;
            d.before.state_at(u, &mut a).unwrap();
            d.base.state_at(u, &mut b).unwrap();
            for k in 0..4 {
                let scale = 1.0 + a[k].norm();
                assert!(
                    (a[k] - b[k]).norm() <= 1e-8 * scale,
                    "derivative {k} at u = {u}"
                );
            }
        }
    }
}

#[test]
fn actions_move_only_what_the_safety_rule_lets_move() {
    let mut rng = StdRng::seed_from_u64(5);
    for d in decisions(16) {
        for _ in 0..8 {
            let action: Vec<f32> = (0..STATIONS)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect();
            let plan = d.plan(&action).unwrap();
            assert_eq!(plan.duration(), d.before.duration());
            assert!(same_curve_on(&d.before.spline, &plan.spline, (d.u0, d.earliest)).unwrap());
            let knots = plan.spline.knots();
            let moved = changed_points(&d.before.spline, &plan.spline).unwrap();
            assert!(!moved.is_empty());
            for i in moved {
                assert!(d.free.contains(&i), "point {i} is not free");
                assert!(
                    knots[i] >= d.earliest,
                    "point {i}'s support starts before u0 + δ"
                );
            }
        }
    }
}

#[test]
fn the_environment_is_a_function_of_its_seed() {
    let cfg = ReplannerPreset::Default.config();
    let episode = |seed: u64| {
        let mut env = HorizonEnv::new(cfg.clone(), EpisodeKind::Repair, 0);
        let mut obs = vec![0.0; observation_dim()];
        env.reset(Some(seed), &mut obs).unwrap();
        let step = env.step(&[0.3; STATIONS], &mut obs).unwrap();
        (obs, step.reward)
    };
    assert_eq!(episode(11), episode(11));
    assert_ne!(episode(11), episode(12));
}
