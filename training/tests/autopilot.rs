//! `knotfly_policies::Autopilot`, the stack as one embedding (docs/stack.md): flown on the
//! simulator with the emulated sensor, it ends every forest as `eval stack` does, and it
//! refuses impossible states and mismatched policies with typed errors.

use knotfly_envs::bspline::Point;
use knotfly_envs::env::Env;
use knotfly_envs::forest::{Forest, Obstacle};
use knotfly_envs::replanner::flight::initial_plan;
use knotfly_envs::replanner::{FailureReason, ReplannerPreset};
use knotfly_envs::tracker::{RigidBodyState, TrackerEnv};
use knotfly_policies::{Autopilot, AutopilotError, PlanStatus, Replanner, Tracker};
use knotfly_training::replanner::eval::{episode_forest, search_seed};
use knotfly_training::stack::args::StackController;
use knotfly_training::stack::flight::{
    Arena, FLOWN_CLEARANCE_TOLERANCE_M, StackFailure, StackWorld,
};
use knotfly_training::stack::{
    DEFAULT_ERROR_BUDGET_M, controller, evaluate_stack, relocation, world,
};

const SEED: u64 = 2000;

/// Flies `forest` with `autopilot` on the stack's simulated vehicle, sensing with the preset's
/// sensor from the flown state, judged as `eval stack` judges: (failure, accepted replans).
fn fly(
    autopilot: &mut Autopilot,
    world: &StackWorld,
    forest: &Forest,
) -> (Option<StackFailure>, usize) {
    let plan = initial_plan(&world.planning(), forest).unwrap();
    let arena = Arena::of(forest);
    let altitude = world.tracker.trajectory.altitude;
    let mut tracker = world.tracker.clone();
    tracker.arena = [arena.size[0], arena.size[1], tracker.arena[2]];
    let mut env = TrackerEnv::new(tracker, 0).unwrap();
    let mut obs = vec![0f32; env.config().observation_dim()];
    let start = arena.start(&plan, altitude).unwrap();
    env.reset_with(arena.reference(&plan, altitude).unwrap(), start, &mut obs)
        .unwrap();
    autopilot.begin(plan, arena.shift).unwrap();
    let sector = world.replanner.sensor.sector();
    let judged = world.judged_clearance();
    let mut replans = 0;
    let mut plan_flown = false;
    loop {
        let snapshot = env.measured_snapshot().unwrap();
        let p = snapshot.body.position;
        let flown = Point::new(p.x, p.y) - arena.shift;
        let touches = |o: &Obstacle| {
            (flown - o.center).norm() - o.radius < judged - FLOWN_CLEARANCE_TOLERANCE_M
        };
        if forest.obstacles.iter().any(touches) {
            return (Some(StackFailure::FlownCollision), replans);
        }
        let velocity = Point::new(snapshot.velocity.x, snapshot.velocity.y);
        let sensed: Vec<Obstacle> = match sector.view(flown, velocity) {
            Some(view) => forest
                .obstacles
                .iter()
                .copied()
                .filter(|o| view.senses(o))
                .collect(),
            None => Vec::new(),
        };
        let step = autopilot
            .step(snapshot.time, &snapshot.body, &sensed)
            .unwrap();
        let replanner_failure = |reason| Some(StackFailure::Replanner(reason));
        match step.status {
            PlanStatus::Replanned => replans += 1,
            PlanStatus::NoFeasibleRelocation(_) => {
                return (replanner_failure(FailureReason::NoFeasibleAction), replans);
            }
            PlanStatus::TooManyReplans => {
                return (replanner_failure(FailureReason::Timeout), replans);
            }
            PlanStatus::Goal => return (None, replans),
            PlanStatus::Kept => {}
        }
        if plan_flown {
            return (None, replans);
        }
        let s = step.setpoint;
        let flown_step = env
            .step(&[s.roll as f32, s.pitch as f32], &mut obs)
            .unwrap();
        if flown_step.terminated {
            return (Some(StackFailure::LeftArena), replans);
        }
        plan_flown = flown_step.truncated;
    }
}

#[test]
fn the_autopilot_ends_every_forest_as_eval_stack_does() {
    let episodes = 100;
    let world = world(None, DEFAULT_ERROR_BUDGET_M).unwrap();
    let relocation = relocation(None, None).unwrap();
    let (agent, _) = relocation.agent(&world.planning()).unwrap();
    let (_, make) = controller(&world.tracker, StackController::Ppo, None).unwrap();
    let flights = evaluate_stack(&world, agent, &make, episodes, SEED).unwrap();
    let mut autopilot = Autopilot::shipped(DEFAULT_ERROR_BUDGET_M).unwrap();
    let mut failures = 0;
    for (episode, flight) in (0..episodes).zip(&flights) {
        let forest = episode_forest(&world.replanner, SEED, episode);
        autopilot.reseed(search_seed(SEED, episode));
        let (failure, replans) = fly(&mut autopilot, &world, &forest);
        assert_eq!(failure, flight.failure, "forest {episode}");
        let accepted = flight.replans.iter().filter(|r| r.after.is_some()).count();
        assert_eq!(replans, accepted, "forest {episode}");
        assert_eq!(autopilot.plan(), Some(&flight.plan), "forest {episode}");
        failures += usize::from(failure.is_some());
    }
    // The comparison covers successes and failures both.
    assert!(failures > 0 && failures < flights.len(), "{failures}");
}

#[test]
fn impossible_states_and_mismatched_policies_are_typed_errors() {
    let mut autopilot = Autopilot::shipped(DEFAULT_ERROR_BUDGET_M).unwrap();
    let state = RigidBodyState::at_rest(knotfly_policies::Vector3::new(1.0, 1.0, 1.0));
    assert!(matches!(
        autopilot.step(0.0, &state, &[]),
        Err(AutopilotError::NoPlan)
    ));
    let world = world(None, DEFAULT_ERROR_BUDGET_M).unwrap();
    let forest = episode_forest(&world.replanner, SEED, 0);
    let plan = initial_plan(&world.planning(), &forest).unwrap();
    autopilot.begin(plan.clone(), Point::zeros()).unwrap();
    let mut lost = state;
    lost.position.x = f64::NAN;
    assert!(matches!(
        autopilot.step(0.0, &lost, &[]),
        Err(AutopilotError::NonFinite {
            what: "vehicle state"
        })
    ));
    assert!(matches!(
        autopilot.step(f64::INFINITY, &state, &[]),
        Err(AutopilotError::NonFinite { what: "time" })
    ));
    let bad = Obstacle {
        center: Point::new(f64::NAN, 0.0),
        radius: 0.1,
    };
    assert!(matches!(
        autopilot.step(0.0, &state, &[bad]),
        Err(AutopilotError::NonFinite { what: "obstacle" })
    ));
    // Nothing was lost: the flight goes on.
    assert!(autopilot.step(0.0, &state, &[]).is_ok());
    assert_eq!(autopilot.plan(), Some(&plan));
    // A replanner of another room, a tracker of another vehicle, a negative budget.
    let tracker = || Tracker::stack_policy().unwrap();
    let default_room = Replanner::default_policy_for(ReplannerPreset::Default).unwrap();
    assert!(matches!(
        Autopilot::new(default_room, tracker(), 0.0),
        Err(AutopilotError::ReplannerPreset(ReplannerPreset::Default))
    ));
    let crazyflie = || Replanner::default_policy_for(ReplannerPreset::Crazyflie).unwrap();
    let thesis_vehicle = Tracker::mpc().unwrap();
    assert!(matches!(
        Autopilot::new(crazyflie(), thesis_vehicle, 0.0),
        Err(AutopilotError::TrackerPreset(_))
    ));
    let error = Autopilot::new(crazyflie(), tracker(), -0.01).unwrap_err();
    assert!(error.to_string().contains("error_budget"), "{error}");
    // The same from checkpoint directories: a tracker given as the replanner names its file.
    let pretrained = |name: &str| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../policies/pretrained/{name}"))
    };
    let (stack, room) = (
        pretrained("tracker-stack"),
        pretrained("replanner-crazyflie"),
    );
    let error = Autopilot::load(&stack, &stack, 0.0).unwrap_err();
    assert!(matches!(error, AutopilotError::Replanner(_)), "{error}");
    assert!(error.to_string().contains("policy.json"), "{error}");
    assert!(matches!(
        Autopilot::load(&pretrained("replanner-default"), &stack, 0.0),
        Err(AutopilotError::ReplannerPreset(ReplannerPreset::Default))
    ));
    assert!(matches!(
        Autopilot::load(&room, &pretrained("tracker-thesis"), 0.0),
        Err(AutopilotError::TrackerPreset(_))
    ));
    assert!(Autopilot::load(&room, &stack, DEFAULT_ERROR_BUDGET_M).is_ok());
}
