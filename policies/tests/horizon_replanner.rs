//! The horizon decision's embedding API ([`HorizonReplanner`]): the shipped policy loads, dodges
//! with a plan that passes the plan-level check, refuses bad input with typed errors, and each
//! decision's loader refuses the other's checkpoint.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::planner::{check_plan_level, same_curve_on};
use knotfly_envs::replanner::{PlanOutcome, ReplanError, ReplannerPreset};
use knotfly_policies::{
    HorizonReplanner, HorizonReplannerError, Replanner, ReplannerError, pretrained,
};

/// A straight 40 m plan along x at 9.75 m/s, with the `default` preset's knot spacing.
fn straight_plan() -> Trajectory {
    let count = ReplannerPreset::Default.config().control_point_count(40.0);
    let spline =
        BSpline::straight_line(6, count, Point::new(0.0, 0.0), Point::new(40.0, 0.0)).unwrap();
    Trajectory::new(spline, 40.0 / 9.75).unwrap()
}

#[test]
fn the_shipped_policy_dodges_with_a_checked_plan() {
    let mut replanner = HorizonReplanner::default_policy().unwrap();
    let plan = straight_plan();
    let sensed = [Obstacle {
        center: Point::new(16.0, 0.3),
        radius: 0.3,
    }];
    match replanner.replan(&plan, 0.1, &sensed).unwrap() {
        PlanOutcome::Replanned { plan: new, replan } => {
            assert!(!replan.moved.is_empty());
            assert!(!replan.inserted_knots.is_empty());
            let cfg = replanner.config().clone();
            assert!(matches!(
                check_plan_level(&cfg, &plan, &new, 0.1, &sensed),
                Ok(Ok(_))
            ));
            let earliest = 0.1 + cfg.latency_budget_s / plan.duration();
            assert!(same_curve_on(&plan.spline, &new.spline, (0.1, earliest)).unwrap());
            assert_eq!(
                replanner.replan(&new, 0.1, &sensed).unwrap(),
                PlanOutcome::Clear
            );
        }
        other => panic!("expected a replan, got {other:?}"),
    }
    assert_eq!(
        replanner.replan(&plan, 0.1, &[]).unwrap(),
        PlanOutcome::Clear
    );
}

#[test]
fn bad_input_is_a_typed_error() {
    let mut replanner = HorizonReplanner::default_policy().unwrap();
    let plan = straight_plan();
    for u in [f64::NAN, -0.1, 1.5] {
        assert!(matches!(
            replanner.replan(&plan, u, &[]),
            Err(ReplanError::TimeOutOfRange { .. })
        ));
    }
    let bad = Obstacle {
        center: Point::new(f64::NAN, 0.0),
        radius: 0.3,
    };
    assert!(matches!(
        replanner.replan(&plan, 0.2, &[bad]),
        Err(ReplanError::Obstacle { index: 0, .. })
    ));
}

#[test]
fn each_loader_refuses_the_other_decision() {
    let err = Replanner::load(&pretrained::REPLANNER_HORIZON.dir()).unwrap_err();
    assert!(
        matches!(err, ReplannerError::HorizonDecision { .. }),
        "{err}"
    );
    let err = HorizonReplanner::load(&pretrained::REPLANNER_DEFAULT.dir()).unwrap_err();
    assert!(matches!(err, HorizonReplannerError::Policy { .. }), "{err}");
    assert!(err.to_string().contains("knot decision"), "{err}");
}
