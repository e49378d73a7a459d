//! The replanner baselines (docs/replanner.md): the oracle is a real search (it matches or beats a fine
//! grid over the action), every relocation it calls feasible passes an independent check of the
//! new spline, the heuristic pushes away from the obstacle, and the smooth push moves the curve
//! at ū by as much with less jerk.

use knotfly_envs::bspline::{Point, Trajectory};
use knotfly_envs::env::Env;
use knotfly_envs::replanner::constraints::{Tolerance, check_plan};
use knotfly_envs::replanner::{
    Decision, MAX_RELOCATED, Relocator, ReplannerConfig, ReplannerEnv, Verdict,
};
use knotfly_policies::{Heuristic, Oracle, OracleConfig, OracleObjective, SmoothHeuristic};

fn config(relocated: usize) -> ReplannerConfig {
    let mut cfg = ReplannerConfig::thesis();
    cfg.sensor.range = 10.0;
    cfg.forest.run_up = 11.0;
    cfg.j_max = 200.0;
    cfg.relocated_points = relocated;
    cfg
}

fn decisions(cfg: &ReplannerConfig, count: u64) -> Vec<Decision> {
    let mut env = ReplannerEnv::new(cfg.clone(), 0);
    let mut obs = vec![0.0; cfg.observation_dim()];
    (0..count)
        .map(|seed| {
            env.reset(Some(seed), &mut obs).unwrap();
            env.decision().unwrap().clone()
        })
        .collect()
}

fn score(d: &Decision, action: &[f32]) -> f64 {
    let e = d.evaluate(&d.displacements(action));
    if e.is_feasible() {
        -e.agility_cost
    } else {
        f64::NEG_INFINITY
    }
}

#[test]
fn oracle_matches_a_fine_grid_search() {
    let cfg = config(1);
    let mut feasible = 0;
    for d in decisions(&cfg, 40) {
        // 41 × 41 grid over [−0.3, 0.3]² of the action (4.5 cm steps of the 3 m bound), where
        // every feasible relocation of these scenarios lies (larger moves break the jerk limit).
        let n = 20;
        let mut best_grid = f64::NEG_INFINITY;
        for i in -n..=n {
            for j in -n..=n {
                let a = [0.3 * i as f32 / n as f32, 0.3 * j as f32 / n as f32];
                best_grid = best_grid.max(score(&d, &a));
            }
        }
        let (action, evaluation) = Oracle::default().search(&d);
        let oracle = score(&d, &action);
        assert_eq!(oracle, evaluation.reward(f64::NEG_INFINITY));
        if best_grid.is_finite() {
            feasible += 1;
            assert!(
                oracle.is_finite(),
                "grid found a feasible relocation, the oracle did not"
            );
            assert!(
                oracle >= best_grid - 1e-3,
                "oracle {oracle} vs grid {best_grid}"
            );
        }
    }
    assert!(
        feasible >= 3,
        "too few solvable decisions ({feasible}) for the test to mean much"
    );
}

#[test]
fn oracle_feasible_means_the_new_spline_passes_an_independent_check() {
    for m in [1, 3] {
        let cfg = config(m);
        let mut accepted = 0;
        for d in decisions(&cfg, 30) {
            let (action, evaluation) = Oracle::default().search(&d);
            let disp = d.displacements(&action);
            let plan = d.apply(&disp).unwrap();
            let check = |per_span: usize, tol: Tolerance| {
                let interval = d.modified_interval();
                check_plan(&plan, interval, &d.sensed, &d.limits, d.yaw, per_span, tol).unwrap()
            };
            // The oracle ends on the boundary of the feasible set (clearance margin ≈ 0), where
            // the fast path and the direct evaluation differ by round-off: allow 1e-9.
            let round_off = Tolerance {
                clearance: 1e-9,
                limits: 1e-9,
            };
            if evaluation.is_feasible() {
                accepted += 1;
                assert_eq!(check(cfg.samples_per_span, round_off), Verdict::Accepted);
                // Four times denser, with a 1 mm / 1 % slack for what falls between samples.
                let between = Tolerance {
                    clearance: 1e-3,
                    limits: 0.01,
                };
                assert_eq!(check(4 * cfg.samples_per_span, between), Verdict::Accepted);
            }
        }
        assert!(accepted > 0, "m = {m}: no feasible relocation found at all");
    }
}

#[test]
fn oracle_is_deterministic_and_never_worse_than_the_heuristic() {
    let cfg = config(2);
    for d in decisions(&cfg, 10) {
        let (a, _) = Oracle::default().search(&d);
        let (b, _) = Oracle::default().search(&d);
        assert_eq!(a, b);
        let h = Heuristic.relocate(&d, &[]);
        assert!(score(&d, &a) >= score(&d, &h));
    }
}

/// The smallest margin the margin objective maximises, uncapped.
fn smallest_margin(d: &Decision, action: &[f32]) -> f64 {
    let e = d.evaluate(&d.displacements(action));
    use knotfly_envs::replanner::decision::{SAFE_CLEARANCE_M, SAFE_LIMITS_SLACK};
    (e.clearance_margin / SAFE_CLEARANCE_M).min(e.limits_margin / SAFE_LIMITS_SLACK)
}

#[test]
fn margin_oracle_moves_deeper_into_the_feasible_set() {
    let cfg = config(3);
    let margin_oracle = || {
        Oracle::new(OracleConfig {
            objective: OracleObjective::Margin,
            ..OracleConfig::default()
        })
    };
    let (mut solved, mut deeper) = (0, 0);
    for d in decisions(&cfg, 30) {
        let (reward_action, reward_eval) = Oracle::default().search(&d);
        let (margin_action, margin_eval) = margin_oracle().search(&d);
        // Its feasibility claim is the evaluation of the action it returns.
        let check = d.evaluate(&d.displacements(&margin_action));
        assert_eq!(check.is_feasible(), margin_eval.is_feasible());
        if !reward_eval.is_feasible() {
            continue;
        }
        solved += 1;
        assert!(
            margin_eval.is_feasible(),
            "the reward oracle found a feasible relocation, the margin oracle did not"
        );
        let (m_reward, m_margin) = (
            smallest_margin(&d, &reward_action),
            smallest_margin(&d, &margin_action),
        );
        // Both searches are local: the margin search may stop short of the reward oracle's
        // margin only where that margin is already past the cap of 1.
        assert!(
            m_margin >= m_reward.min(1.0) - 1e-3,
            "margin {m_margin} < reward oracle's {m_reward}"
        );
        if m_margin > m_reward + 0.05 {
            deeper += 1;
        }
        // The reward oracle is the one that maximises the reward.
        assert!(score(&d, &reward_action) >= score(&d, &margin_action) - 1e-9);
    }
    assert!(solved >= 5, "too few solvable decisions ({solved})");
    assert!(deeper * 2 >= solved, "{deeper} of {solved} moved deeper");
}

#[test]
fn heuristic_pushes_the_curve_away_from_the_obstacle() {
    let cfg = config(1);
    for d in decisions(&cfg, 20) {
        let before = d.inserted.spline.point(d.u_bar).unwrap();
        let v = d.push_away();
        if v.norm() == 0.0 {
            continue; // already clear at ū
        }
        let after = d.apply(&[v]).unwrap().spline.point(d.u_bar).unwrap();
        let gain = (after - d.target).norm() - (before - d.target).norm();
        assert!(gain > 0.0, "the curve at ū moved toward the obstacle");
        // It moves the curve at ū by the missing clearance (+2 cm), up to the push's direction.
        let needed = d.target_radius + d.limits.clearance + 0.02 - (before - d.target).norm();
        assert!(((after - before).norm() - needed).abs() < 1e-9);
    }
}

/// ∫ ‖jerk‖² dt of `plan` over the normalised interval (a, b), by the midpoint rule on 4,000
/// points.
fn squared_jerk(plan: &Trajectory, (a, b): (f64, f64)) -> f64 {
    let n = 4000;
    let h = (b - a) / n as f64;
    let mut state = [Point::zeros(); 4];
    (0..n)
        .map(|k| {
            plan.state_at(a + h * (k as f64 + 0.5), &mut state).unwrap();
            state[3].norm_squared() * h * plan.duration()
        })
        .sum()
}

#[test]
fn smooth_push_moves_the_curve_at_u_bar_as_far_with_less_jerk() {
    // The default's three points, and the most a decision moves (each size has its own KKT).
    for relocated in [3, MAX_RELOCATED] {
        smooth_push_is_the_least_jerk_push(&config(relocated));
    }
}

fn smooth_push_is_the_least_jerk_push(cfg: &ReplannerConfig) {
    let mut pushed = 0;
    for d in decisions(cfg, 30) {
        let push = d.push_away();
        if push.norm() == 0.0 || d.moved.len() < 2 {
            continue; // already clear at ū, or one point left to move
        }
        pushed += 1;
        let smooth = d.smooth_push().unwrap();
        let uniform = vec![push; d.moved.len()];
        // Every point moves along the push-away's direction.
        for v in &smooth {
            assert!((v.x * push.y - v.y * push.x).abs() < 1e-9 * push.norm().max(1.0));
        }
        let (smooth_plan, uniform_plan) = (d.apply(&smooth).unwrap(), d.apply(&uniform).unwrap());
        let at = |plan: &Trajectory| plan.spline.point(d.u_bar).unwrap();
        assert!((at(&smooth_plan) - at(&uniform_plan)).norm() < 1e-9);
        let interval = d.modified_interval();
        let (js, ju) = (
            squared_jerk(&smooth_plan, interval),
            squared_jerk(&uniform_plan, interval),
        );
        assert!(js <= ju * (1.0 + 1e-3), "smooth {js} > uniform {ju}");
        // And it is the least-jerk such push: shifting displacement between two moved points
        // while keeping the curve at ū where it is only adds jerk.
        let n = push / push.norm();
        let (b0, b1) = (d.basis_at_u_bar(0), d.basis_at_u_bar(1));
        for step in [-0.02, 0.02] {
            let mut shifted = smooth.clone();
            shifted[0] += n * (step * b1);
            shifted[1] -= n * (step * b0);
            let plan = d.apply(&shifted).unwrap();
            assert!((at(&plan) - at(&smooth_plan)).norm() < 1e-9);
            let jp = squared_jerk(&plan, interval);
            assert!(js <= jp * (1.0 + 1e-6), "smooth {js} > shifted {jp}");
        }
        // It is the smooth heuristic's relocation (within the action's f32 rounding).
        let a = SmoothHeuristic.relocate(&d, &[]);
        for (x, y) in d.displacements(&a).iter().zip(&smooth) {
            assert!((x - y).norm() < 1e-6);
        }
    }
    assert!(
        pushed >= 10,
        "m = {}: too few decisions need a push ({pushed})",
        cfg.relocated_points
    );
}
