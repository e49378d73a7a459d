//! The embedding API: the shipped default policies load; `Replanner::replan` never
//! panics and never returns a plan that an independent, denser check rejects, for random splines,
//! times and obstacles (on the vehicle, behind it, on the plan, none); non-finite input is a
//! typed error; `Tracker::command` builds its observation exactly as the training environment
//! does.

use knotfly_envs::bspline::{BSpline, Point, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::constraints::{Tolerance, check_plan, plan_yaw};
use knotfly_envs::replanner::flight::{CLEARANCE_TOLERANCE, LIMITS_TOLERANCE};
use knotfly_envs::replanner::{ReplanError, ReplanOutcome, ReplannerPreset, Verdict};
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerPreset};
use knotfly_envs::{Env, FrameStack};
use knotfly_policies::replanner::{DEFAULT_CANDIDATES, SearchError};
use knotfly_policies::tracker::{
    AttitudeLqr, ControllerError, ControllerInput, ResidualTrackerEnv, TrackerController,
    TrainedTracker, residual,
};
use knotfly_policies::{
    FastPolicy, FlatnessController, Replanner, ReplannerError, SearchSettings, Tracker, pretrained,
};
use proptest::prelude::*;

#[test]
fn default_policies_load() {
    let replanner = Replanner::default_policy().unwrap();
    assert_eq!(replanner.config().preset, ReplannerPreset::Default);
    let thesis = Replanner::default_policy_for(ReplannerPreset::Thesis).unwrap();
    assert_eq!(thesis.config().preset, ReplannerPreset::Thesis);
    let crazyflie = Replanner::default_policy_for(ReplannerPreset::Crazyflie).unwrap();
    assert_eq!(crazyflie.config().preset, ReplannerPreset::Crazyflie);
    let tracker = Tracker::default_policy().unwrap();
    assert_eq!(tracker.name(), "ppo");
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::REPLANNER_THESIS,
        pretrained::REPLANNER_CRAZYFLIE,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_STACK,
        pretrained::TRACKER_THESIS,
    ] {
        assert!(
            shipped.dir().join("TRAINED.md").is_file(),
            "{}",
            shipped.name
        );
        // The compiled-in copy is the file in the source tree.
        let on_disk = Replanner::load(&shipped.dir()).map(|_| ());
        let tracker_on_disk = Tracker::load(&shipped.dir()).map(|_| ());
        assert!(
            on_disk.is_ok() || tracker_on_disk.is_ok(),
            "{}",
            shipped.name
        );
    }
}

#[test]
fn a_checkpoint_of_the_wrong_task_is_refused() {
    let dir = pretrained::TRACKER_THESIS.dir();
    let err = Replanner::load(&dir).unwrap_err().to_string();
    assert!(
        err.contains("policy.json") && err.contains("tracker"),
        "{err}"
    );
    let err = Tracker::load(&pretrained::REPLANNER_DEFAULT.dir())
        .unwrap_err()
        .to_string();
    assert!(err.contains("replanner"), "{err}");
}

/// A straight 40 m plan along x at 9.75 m/s, with the `default` preset's knot spacing.
fn straight_plan() -> Trajectory {
    let count = ReplannerPreset::Default.config().control_point_count(40.0);
    let spline =
        BSpline::straight_line(6, count, Point::new(0.0, 0.0), Point::new(40.0, 0.0)).unwrap();
    Trajectory::new(spline, 40.0 / 9.75).unwrap()
}

#[test]
fn an_obstacle_ahead_is_dodged_with_a_checked_plan() {
    let plan = straight_plan();
    // Its inflated disc reaches 5 cm over the plan: a small dodge is enough.
    let sensed = [Obstacle {
        center: Point::new(16.0, 0.5),
        radius: 0.3,
    }];
    let mut replanner = Replanner::heuristic(ReplannerPreset::Default);
    match replanner.replan(&plan, 0.1, &sensed).unwrap() {
        ReplanOutcome::Replanned {
            plan: new,
            relocation,
        } => {
            let m = ReplannerPreset::Default.config().relocated_points;
            assert_eq!(relocation.moved.len(), m);
            assert!(relocation.evaluation.clearance_margin >= 0.0);
            assert!(relocation.evaluation.limits_margin >= 0.0);
            assert!(relocation.inserted_knot > 0.1);
            // Flying the new plan, the obstacle is clear: the next call finds no conflict.
            assert_eq!(
                replanner.replan(&new, 0.1, &sensed).unwrap(),
                ReplanOutcome::Clear
            );
        }
        other => panic!("expected a replan, got {other:?}"),
    }
    assert_eq!(
        replanner.replan(&plan, 0.1, &[]).unwrap(),
        ReplanOutcome::Clear
    );
}

#[test]
fn candidate_counts_outside_the_search_are_typed_errors() {
    let replanner = Replanner::default_policy().unwrap();
    assert_eq!(
        replanner.search().map(|s| s.candidates),
        Some(DEFAULT_CANDIDATES)
    );
    for k in [0, 65] {
        let err = Replanner::default_policy()
            .unwrap()
            .with_candidates(k)
            .unwrap_err();
        assert!(
            matches!(err, ReplannerError::Search(SearchError::Candidates(got)) if got == k),
            "{err}"
        );
        assert!(err.to_string().contains("1..=64"), "{err}");
    }
    let nan_stop = SearchSettings {
        stop_margin: Some(f64::NAN),
        ..SearchSettings::default()
    };
    assert!(matches!(
        replanner.with_search(nan_stop),
        Err(ReplannerError::Search(SearchError::StopMargin(_)))
    ));
    let err = Replanner::heuristic(ReplannerPreset::Default)
        .with_candidates(4)
        .unwrap_err();
    assert!(
        matches!(err, ReplannerError::SearchNeedsPolicy { .. }),
        "{err}"
    );
    let searching = Replanner::default_policy()
        .unwrap()
        .with_candidates(32)
        .unwrap();
    assert_eq!(searching.search().map(|s| s.candidates), Some(32));
}

#[test]
fn non_finite_input_is_a_typed_error() {
    let plan = straight_plan();
    let mut replanner = Replanner::default_policy().unwrap();
    for u in [f64::NAN, f64::INFINITY, -0.1, 1.5] {
        assert!(matches!(
            replanner.replan(&plan, u, &[]),
            Err(ReplanError::TimeOutOfRange { .. })
        ));
    }
    let ok = Obstacle {
        center: Point::new(8.0, 0.0),
        radius: 0.3,
    };
    for bad in [
        Obstacle {
            center: Point::new(f64::NAN, 0.0),
            radius: 0.3,
        },
        Obstacle {
            center: Point::new(8.0, f64::INFINITY),
            radius: 0.3,
        },
        Obstacle {
            center: Point::new(8.0, 0.0),
            radius: -1.0,
        },
        Obstacle {
            center: Point::new(8.0, 0.0),
            radius: f64::NAN,
        },
    ] {
        let err = replanner.replan(&plan, 0.2, &[ok, bad]).unwrap_err();
        assert!(
            matches!(err, ReplanError::Obstacle { index: 1, .. }),
            "{err}"
        );
    }
    // A non-finite control point never becomes a plan in the first place.
    assert!(BSpline::clamped_uniform(6, vec![Point::new(f64::NAN, 0.0); 8]).is_err());
}

/// Random plans, half of them like the presets' (a near-straight degree-6 plan at cruise speed,
/// which a dodge can keep feasible), half anything: a forward random walk of control points,
/// degree 2–6, few to many points, any duration from 0.3 to 20 s.
fn plan_strategy() -> impl Strategy<Value = Trajectory> {
    (
        any::<bool>(),
        2usize..=6,
        3usize..24,
        0.3f64..20.0,
        any::<u64>(),
    )
        .prop_filter_map(
            "valid spline",
            |(realistic, degree, extra, duration, seed)| {
                let mut h = seed;
                let mut next = || {
                    h = knotfly_envs::seeding::mix(h);
                    (h >> 11) as f64 / (1u64 << 53) as f64
                };
                if realistic {
                    // The presets' initial plan (constant speed), its interior points nudged sideways.
                    let n = 10 + extra % 10;
                    let length = 1.5 * n as f64 + 5.0 * next();
                    let line =
                        BSpline::straight_line(6, n, Point::zeros(), Point::new(length, 0.0))
                            .ok()?;
                    let mut points = line.control_points().to_vec();
                    for q in &mut points[1..n - 1] {
                        q.y += 0.1 * (next() - 0.5);
                    }
                    let spline = BSpline::new(6, line.knots().to_vec(), points).ok()?;
                    return Trajectory::new(spline, length / (9.0 + 1.5 * next())).ok();
                }
                let n = degree + 1 + extra % 18;
                let mut p = Point::new(0.0, 0.0);
                let points: Vec<Point> = (0..n)
                    .map(|_| {
                        let q = p;
                        p += Point::new(0.5 + 2.0 * next(), 3.0 * (next() - 0.5));
                        q
                    })
                    .collect();
                let spline = BSpline::clamped_uniform(degree, points).ok()?;
                Trajectory::new(spline, duration).ok()
            },
        )
}

/// Obstacles on the plan (at random u), on the vehicle (u0), behind it, or anywhere near.
fn obstacles_strategy() -> impl Strategy<Value = Vec<(u8, f64, f64, f64, f64)>> {
    prop::collection::vec(
        (0u8..4, 0.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, 0.0f64..1.2),
        0..8,
    )
}

fn place(plan: &Trajectory, u0: f64, spec: &[(u8, f64, f64, f64, f64)]) -> Vec<Obstacle> {
    spec.iter()
        .map(|&(kind, u, dx, dy, radius)| {
            let at = match kind {
                0 => plan.spline.point(u),
                1 => plan.spline.point(u0),
                2 => plan.spline.point(u0 * u),
                _ => plan
                    .spline
                    .point(u)
                    .map(|p| p + Point::new(6.0 * dx, 6.0 * dy)),
            }
            .unwrap_or_else(|_| Point::zeros());
            Obstacle {
                center: at + Point::new(0.3 * dx, 0.3 * dy),
                radius,
            }
        })
        .collect()
}

/// The contract of a returned plan, checked independently of `replan`: it is the old plan
/// before the modified interval (which starts no earlier than u0 + δ, rule 3.33) and after it,
/// and on it every sensed obstacle and every dynamic limit holds at four times the replanner's
/// sampling (the tolerances of the flight's final check).
fn assert_contract(
    replanner: &Replanner,
    old: &Trajectory,
    new: &Trajectory,
    u0: f64,
    moved: &[usize],
    sensed: &[Obstacle],
) {
    let cfg = replanner.config();
    let knots = new.spline.knots();
    let p = new.spline.degree();
    let (from, to) = (knots[moved[0]], knots[moved[moved.len() - 1] + p + 1]);
    let frozen = u0 + cfg.latency_budget_s / old.duration();
    assert!(
        from >= frozen - 1e-12,
        "modified from u = {from}, before u0 + δ = {frozen}"
    );
    for k in 0..=40 {
        let t = k as f64 / 40.0;
        for u in [from * t, to + (1.0 - to) * t] {
            let (a, b) = (old.spline.point(u).unwrap(), new.spline.point(u).unwrap());
            assert!(
                (a - b).norm() < 1e-9,
                "the plan changed at u = {u}, outside [{from}, {to}]"
            );
        }
    }
    let tolerance = Tolerance {
        clearance: CLEARANCE_TOLERANCE,
        limits: LIMITS_TOLERANCE,
    };
    let dense = 4 * cfg.samples_per_span;
    let yaw = plan_yaw(old).unwrap();
    let verdict = check_plan(
        new,
        (from, to),
        sensed,
        &cfg.limits(),
        yaw,
        dense,
        tolerance,
    );
    assert_eq!(verdict.unwrap(), Verdict::Accepted, "on [{from}, {to}]");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(1000)
    ))]

    #[test]
    fn replan_never_panics_and_never_returns_an_unchecked_plan(
        plan in plan_strategy(),
        u0 in prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0],
        spec in obstacles_strategy(),
        which in 0u8..4,
    ) {
        let sensed = place(&plan, u0, &spec);
        let mut replanner = match which {
            0 => Replanner::heuristic(ReplannerPreset::Default),
            1 => Replanner::heuristic(ReplannerPreset::Thesis),
            2 => Replanner::default_policy().unwrap(),
            // Policy-guided search with the most candidates, ranked by margin, and Newton steps
            // where none passes.
            _ => Replanner::default_policy()
                .unwrap()
                .with_search(SearchSettings {
                    candidates: 64,
                    ranking: knotfly_envs::replanner::Objective::Margin,
                    stop_margin: None,
                    newton_steps: 8,
                    ..SearchSettings::default()
                })
                .unwrap(),
        };
        let outcome = replanner.replan(&plan, u0, &sensed);
        match outcome {
            Ok(ReplanOutcome::Replanned { plan: new, relocation }) => {
                // One knot inserted (none when ū already had full multiplicity).
                let grown = new.spline.len() - plan.spline.len();
                prop_assert!(grown <= 1);
                prop_assert!(relocation.evaluation.is_feasible());
                assert_contract(&replanner, &plan, &new, u0, &relocation.moved, &sensed);
            }
            Ok(ReplanOutcome::NoFeasibleRelocation { plan: same, .. }) => {
                prop_assert_eq!(same, plan);
            }
            Ok(ReplanOutcome::Clear) => {}
            // Degenerate plans (no heading at u0, …) are refused with a typed error.
            Err(ReplanError::Decision(_)) => {}
            Err(other) => prop_assert!(false, "unexpected error: {}", other),
        }
    }
}

#[test]
fn tracker_commands_match_the_training_environment() {
    // Each shipped tracker flown through the environment it was trained in (residual on the base
    // its checkpoint names): the API's command is what the environment applied.
    for preset in [TrackerPreset::Default, TrackerPreset::Thesis] {
        let cfg = preset.config();
        let checkpoint = pretrained::tracker(preset).checkpoint().unwrap();
        let mut tracker = Tracker::default_policy_for(preset).unwrap();
        assert_eq!(tracker.config().preset, preset);
        let mut env: Box<dyn Env> = match &checkpoint.meta.residual {
            Some(base) => Box::new(ResidualTrackerEnv::new(
                TrackerEnv::new(cfg.clone(), 0).unwrap(),
                residual::base_controller(base, &cfg).unwrap(),
                base.bound,
            )),
            None => Box::new(TrackerEnv::new(cfg.clone(), 0).unwrap()),
        };
        fly_beside_the_training_env(&mut tracker, &checkpoint, env.as_mut(), &[1, 2, 3]);
    }
}

/// Flies `tracker` (served from `checkpoint`) and, step for step, `env` (the environment it was
/// trained in, acted in by the checkpoint's policy) on the trajectories of `seeds`: a twin of the
/// task's environment receives the API's command and must reach the state `env` reaches, so the
/// task's observation (the start of `env`'s) is the same at every step.
fn fly_beside_the_training_env(
    tracker: &mut Tracker,
    checkpoint: &knotfly_policies::Checkpoint,
    env: &mut dyn Env,
    seeds: &[u64],
) {
    let cfg = tracker.config().clone();
    let mut fast = FastPolicy::new(checkpoint);
    let mut obs = vec![0.0f32; checkpoint.meta.env.observation_dim];
    for &seed in seeds {
        let mut twin = TrackerEnv::new(cfg.clone(), 0).unwrap();
        let mut twin_obs = vec![0.0f32; cfg.observation_dim()];
        env.reset(Some(seed), &mut obs).unwrap();
        twin.reset(Some(seed), &mut twin_obs).unwrap();
        let trajectory = twin.trajectory().unwrap().clone();
        tracker.reset();
        for _ in 0..300 {
            let s = twin.snapshot().unwrap();
            let command = tracker.command(&s.body, &trajectory, s.time).unwrap();
            let action = fast.act(&obs).unwrap();
            let step = env.step(&action, &mut obs).unwrap();
            twin.step(&[command[0] as f32, command[1] as f32], &mut twin_obs)
                .unwrap();
            assert_eq!(&obs[..twin_obs.len()], &twin_obs[..], "{}", cfg.preset);
            if step.terminated || step.truncated {
                break;
            }
        }
    }
}

#[test]
fn the_direct_tracker_serves_without_an_mpc_on_its_stacked_observations() {
    // The shipped direct tracker: no base controller is built, and the API's command is the
    // network's action on the environment's last observations stacked (`FrameStack`).
    let cfg = TrackerPreset::Default.config();
    let shipped = pretrained::tracker_direct(TrackerPreset::Default).unwrap();
    assert!(pretrained::tracker_direct(TrackerPreset::Thesis).is_none());
    let checkpoint = shipped.checkpoint().unwrap();
    assert!(checkpoint.meta.residual.is_none());
    let frames = checkpoint.meta.observation_history;
    assert!(frames > 1, "it observes a history");
    let served = TrainedTracker::new(FastPolicy::new(&checkpoint), &cfg).unwrap();
    assert_eq!(served.base(), None);
    let mut tracker = Tracker::direct_policy().unwrap();
    let mut env = FrameStack::new(TrackerEnv::new(cfg.clone(), 0).unwrap(), frames);
    assert_eq!(env.spec().observation_dim, frames * cfg.observation_dim());
    fly_beside_the_training_env(&mut tracker, &checkpoint, &mut env, &[1, 2]);
}

#[test]
fn tracker_lqr_is_the_baseline_and_bad_state_is_an_error() {
    let cfg = TrackerConfig::thesis();
    let mut env = TrackerEnv::new(cfg.clone(), 0).unwrap();
    let mut obs = vec![0.0f32; 9];
    let pairs: [(Tracker, Box<dyn TrackerController>); 2] = [
        (
            Tracker::lqr().unwrap(),
            Box::new(FlatnessController::lqr(&cfg).unwrap()),
        ),
        (
            Tracker::lqr_attitude().unwrap(),
            Box::new(AttitudeLqr::tuned(&cfg).unwrap()),
        ),
    ];
    for (mut api, mut direct) in pairs {
        env.reset(Some(4), &mut obs).unwrap();
        let trajectory = env.trajectory().unwrap().clone();
        for _ in 0..100 {
            let s = env.snapshot().unwrap();
            let ours = api.command(&s.body, &trajectory, s.time).unwrap();
            let expected = direct
                .command(&ControllerInput {
                    observation: &obs,
                    state: &s,
                    trajectory: &trajectory,
                })
                .unwrap();
            assert_eq!(ours, expected, "{}", api.name());
            env.step(&[ours[0] as f32, ours[1] as f32], &mut obs)
                .unwrap();
        }
    }
    let mut tracker = Tracker::lqr().unwrap();
    let trajectory = env.trajectory().unwrap().clone();
    let mut s = env.snapshot().unwrap();
    s.body.position.x = f64::NAN;
    assert_eq!(
        tracker.command(&s.body, &trajectory, s.time),
        Err(ControllerError::NonFinite {
            what: "vehicle state"
        })
    );
    assert_eq!(
        tracker.command(&env.snapshot().unwrap().body, &trajectory, f64::NAN),
        Err(ControllerError::NonFinite { what: "time" })
    );
}
