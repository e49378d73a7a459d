//! A relocator's candidates ([`Relocator::candidates`]): the replan checks each one exactly and
//! flies the best that passes by their ranking, stops at the stop margin, repairs the first by
//! Newton steps when none passes and it is asked to, and otherwise reports the first.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::{
    Candidates, Decision, Evaluation, Objective, Relocator, ReplanOutcome, ReplannerPreset, replan,
};

/// A straight 40 m plan along x at 9.75 m/s with the `default` preset's knot spacing, and an
/// obstacle whose inflated disc reaches a little over it 16 m ahead: small dodges pass.
fn conflict() -> (Trajectory, Vec<Obstacle>) {
    let count = ReplannerPreset::Default.config().control_point_count(40.0);
    let spline =
        BSpline::straight_line(6, count, Point::new(0.0, 0.0), Point::new(40.0, 0.0)).unwrap();
    let plan = Trajectory::new(spline, 40.0 / 9.75).unwrap();
    (plan, vec![Obstacle::new(16.0, 0.5, 0.3)])
}

/// Proposes fixed actions and records the exact check of each, as the replan will make it.
struct Recording {
    actions: Vec<Vec<f32>>,
    ranking: Objective,
    stop_margin: Option<f64>,
    newton_steps: usize,
    checks: Vec<Evaluation>,
}

impl Recording {
    fn new(actions: Vec<Vec<f32>>, ranking: Objective, stop_margin: Option<f64>) -> Self {
        Self {
            actions,
            ranking,
            stop_margin,
            newton_steps: 0,
            checks: Vec::new(),
        }
    }
}

impl Relocator for Recording {
    fn relocate(&mut self, _: &Decision, _: &[f32]) -> Vec<f32> {
        self.actions[0].clone()
    }

    fn candidates(&mut self, decision: &Decision, _: &[f32]) -> Candidates {
        self.checks = self
            .actions
            .iter()
            .map(|a| {
                let plan = decision.apply(&decision.displacements(a)).unwrap();
                decision.score_plan(&plan).unwrap()
            })
            .collect();
        Candidates {
            actions: self.actions.clone(),
            ranking: self.ranking,
            stop_margin: self.stop_margin,
            newton_steps: self.newton_steps,
        }
    }
}

/// Far beyond any limit, a zero action (the smooth push's plan) and small steps around it.
fn actions(dim: usize) -> Vec<Vec<f32>> {
    let mut actions = vec![vec![1.0; dim], vec![0.0; dim]];
    for k in 0..6 {
        let step = 0.03 * (k as f32 + 1.0);
        actions.push(
            (0..dim)
                .map(|i| if (i + k) % 3 == 0 { step } else { -step })
                .collect(),
        );
    }
    actions
}

fn run(relocator: &mut Recording) -> ReplanOutcome {
    let cfg = ReplannerPreset::Default.config();
    let (plan, sensed) = conflict();
    let mut observation = Vec::new();
    replan(&cfg, &plan, 0.1, &sensed, relocator, &mut observation).unwrap()
}

#[test]
fn the_best_passing_candidate_flies_by_its_ranking() {
    let dim = ReplannerPreset::Default.config().action_dim();
    for ranking in [Objective::Reward, Objective::Margin] {
        let mut relocator = Recording::new(actions(dim), ranking, None);
        let ReplanOutcome::Replanned { relocation, .. } = run(&mut relocator) else {
            panic!("small dodges pass");
        };
        let feasible: Vec<(usize, &Evaluation)> = relocator
            .checks
            .iter()
            .enumerate()
            .filter(|(_, e)| e.is_feasible())
            .collect();
        assert!(!relocator.checks[0].is_feasible(), "the first is too far");
        assert!(feasible.len() >= 2, "several candidates pass");
        let best = feasible
            .iter()
            .copied()
            .reduce(|a, b| {
                if ranking.score(b.1) > ranking.score(a.1) {
                    b
                } else {
                    a
                }
            })
            .unwrap();
        assert_eq!(relocation.action, relocator.actions[best.0], "{ranking:?}");
        assert_eq!(relocation.evaluation, *best.1);
        assert_eq!(relocation.candidates_checked, relocator.actions.len());
    }
    // The two rankings disagree here, or the test would not tell them apart.
    let chosen = |ranking| match run(&mut Recording::new(actions(dim), ranking, None)) {
        ReplanOutcome::Replanned { relocation, .. } => relocation.action,
        other => panic!("{other:?}"),
    };
    assert_ne!(chosen(Objective::Reward), chosen(Objective::Margin));
}

#[test]
fn checking_stops_at_the_first_candidate_with_the_stop_margin() {
    let dim = ReplannerPreset::Default.config().action_dim();
    let mut relocator = Recording::new(actions(dim), Objective::Reward, Some(f64::NEG_INFINITY));
    let ReplanOutcome::Replanned { relocation, .. } = run(&mut relocator) else {
        panic!("small dodges pass");
    };
    let first = relocator.checks.iter().position(Evaluation::is_feasible);
    assert_eq!(Some(relocation.candidates_checked - 1), first);
    assert_eq!(relocation.action, relocator.actions[first.unwrap()]);
}

#[test]
fn when_no_candidate_passes_the_first_is_reported() {
    let dim = ReplannerPreset::Default.config().action_dim();
    let far = vec![vec![1.0; dim], vec![-1.0; dim]];
    let mut relocator = Recording::new(far.clone(), Objective::Reward, None);
    match run(&mut relocator) {
        ReplanOutcome::NoFeasibleRelocation {
            relocation: Some(relocation),
            plan,
            ..
        } => {
            assert!(relocator.checks.iter().all(|e| !e.is_feasible()));
            assert_eq!(relocation.action, far[0]);
            assert_eq!(relocation.evaluation, relocator.checks[0]);
            assert_eq!(relocation.candidates_checked, 2);
            assert_eq!(plan, conflict().0, "the plan is returned unchanged");
        }
        other => panic!("expected no feasible relocation, got {other:?}"),
    }
}

#[test]
fn newton_steps_repair_a_rejected_candidate() {
    let dim = ReplannerPreset::Default.config().action_dim();
    // Into the obstacle (collision) and everything far back (too slow).
    for v in [0.2f32, 0.4, 0.6, -1.0] {
        let start = vec![v; dim];
        let mut plain = Recording::new(vec![start.clone()], Objective::Reward, None);
        assert!(
            matches!(run(&mut plain), ReplanOutcome::NoFeasibleRelocation { .. }),
            "{v}: the start itself is rejected"
        );
        let mut newton = Recording::new(vec![start.clone()], Objective::Reward, None);
        newton.newton_steps = 8;
        match run(&mut newton) {
            ReplanOutcome::Replanned { relocation, .. } => {
                assert!(relocation.evaluation.is_feasible());
                assert_eq!(
                    relocation.candidates_checked, 2,
                    "the start, then its repair"
                );
                assert_ne!(relocation.action, start);
            }
            other => panic!("{v}: the Newton steps should repair it, got {other:?}"),
        }
    }
}
