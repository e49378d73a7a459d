//! The horizon decision (docs/replanner.md, "The horizon decision"): its knots leave the curve
//! as it was, it moves only what the safety rule (3.33) lets move (polished or not), the zero
//! action is the origin and a flip passes a cluster on its other side, and its environment is a
//! pure function of the seed.

use knotfly_envs::Env;
use knotfly_envs::replanner::horizon::decision::{ACTION_DIM, FLIP_BELOW, observation_dim};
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

/// Every point `plan` moves is free and its support starts after u0 + δ; the plan before u0 + δ
/// and the duration are unchanged.
fn assert_moves_only_free_points(d: &HorizonDecision, plan: &knotfly_envs::bspline::Trajectory) {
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

#[test]
fn actions_move_only_what_the_safety_rule_lets_move() {
    let mut rng = StdRng::seed_from_u64(5);
    for d in decisions(16) {
        for _ in 0..4 {
            let action: Vec<f32> = (0..ACTION_DIM)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect();
            assert_moves_only_free_points(&d, &d.plan(&action).unwrap());
            let (decided, evaluation) = d.decide(&action).unwrap();
            assert_moves_only_free_points(&d, &decided);
            assert_eq!(evaluation, d.evaluate(&decided).unwrap());
        }
    }
}

#[test]
fn the_zero_action_is_the_origin_and_a_flip_takes_the_other_side() {
    let mut flipped = 0;
    for d in decisions(16) {
        let origin = d.plan(&[0.0; ACTION_DIM]).unwrap();
        // Anything at or above the threshold keeps the side of smaller shift.
        assert_eq!(d.plan(&[FLIP_BELOW; ACTION_DIM]).unwrap(), origin);
        assert_eq!(d.plan(&[f32::NAN; ACTION_DIM]).unwrap(), origin);
        assert!(!d.clusters.is_empty(), "the conflict's cluster gets a side");
        let [near, far] = d.clusters[0];
        assert!(near.shift.abs() <= far.shift.abs());
        assert!(near.shift * far.shift < 0.0, "the two sides of one cluster");
        // Flipping the first cluster moves the plan at its centre towards the other side.
        let mut action = [0.0; ACTION_DIM];
        action[0] = -1.0;
        let other = d.plan(&action).unwrap();
        let at = |plan: &knotfly_envs::bspline::Trajectory| {
            (plan.spline.point(near.at).unwrap() - d.base.spline.point(near.at).unwrap())
                .dot(&near.normal)
        };
        assert!(at(&origin) * near.shift.signum() > 0.0);
        if at(&other) * far.shift.signum() > 0.0 {
            flipped += 1;
        }
    }
    assert!(flipped >= 14, "{flipped} of 16 flips took the other side");
}

#[test]
fn the_polish_turns_rejected_origins_into_accepted_plans() {
    let cfg = ReplannerPreset::Default.config();
    let mut env = HorizonEnv::new(cfg, EpisodeKind::Repair, 3);
    let mut obs = vec![0.0; observation_dim()];
    let mut accepted = 0;
    for _ in 0..12 {
        env.reset(None, &mut obs).unwrap();
        let d = env.decision().unwrap();
        let origin = d.plan(&[0.0; ACTION_DIM]).unwrap();
        assert!(
            !d.evaluate(&origin).unwrap().is_feasible(),
            "a repair episode"
        );
        let (plan, evaluation) = d.decide(&[0.0; ACTION_DIM]).unwrap();
        assert_ne!(plan, origin);
        // Knowing the origin rejected skips its check and decides the same.
        let knowing = d.decide_knowing(&[0.0; ACTION_DIM], true).unwrap();
        assert_eq!(knowing, (plan.clone(), evaluation));
        if evaluation.is_feasible() {
            accepted += 1;
        }
    }
    assert!(
        accepted >= 8,
        "{accepted} of 12 rejected origins polished into accepted plans"
    );
}

#[test]
fn the_environment_is_a_function_of_its_seed() {
    let cfg = ReplannerPreset::Default.config();
    let episode = |seed: u64| {
        let mut env = HorizonEnv::new(cfg.clone(), EpisodeKind::Repair, 0);
        let mut obs = vec![0.0; observation_dim()];
        env.reset(Some(seed), &mut obs).unwrap();
        let step = env.step(&[-0.3; ACTION_DIM], &mut obs).unwrap();
        (obs, step.reward)
    };
    assert_eq!(episode(11), episode(11));
    assert_ne!(episode(11), episode(12));
}
