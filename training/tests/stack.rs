//! The stack (docs/stack.md): a flight with nothing in the way follows its straight plan to the
//! goal, a collision on the flown path is caught where the plan is clear, the flights do not
//! depend on the thread count, and `eval stack` refuses bad input with exit code 2.

use knotfly_envs::bspline::Point;
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::Replanning;
use knotfly_policies::SmoothHeuristic;
use knotfly_policies::tracker::{ControllerError, ControllerInput, TrackerController};
use knotfly_training::replanner::args::ReplannerPolicy;
use knotfly_training::replanner::eval::episode_forest;
use knotfly_training::stack::args::StackController;
use knotfly_training::stack::flight::{StackFailure, fly_stack};
use knotfly_training::stack::{controller, evaluate_stack, world};
use std::process::Command;

const EVAL: &str = env!("CARGO_BIN_EXE_eval");

#[test]
fn with_nothing_in_the_way_the_vehicle_follows_the_straight_plan_to_the_goal() {
    let world = world(None, 0.02).unwrap();
    let mut forest = episode_forest(&world.replanner, 1, 0);
    forest.obstacles.clear();
    let (_, make) = controller(&world.tracker, StackController::Mpc, None).unwrap();
    let mut mpc = make().unwrap();
    let flight = fly_stack(
        &world,
        &forest,
        Replanning::Knot(&mut SmoothHeuristic),
        mpc.as_mut(),
    )
    .unwrap();
    assert_eq!(flight.failure, None);
    assert!(flight.replans.is_empty());
    assert_eq!(flight.plan, flight.initial);
    // Along the whole flight the vehicle stays within a few centimetres of the straight line
    // from start to goal, and it ends at the goal.
    let direction = (forest.goal - forest.start).normalize();
    for s in &flight.path {
        let p = Point::new(s.flown[0], s.flown[1]) - forest.start;
        let off_line = (p - direction * p.dot(&direction)).norm();
        assert!(
            off_line < 0.05,
            "{off_line} m off the line at {} s",
            s.time_s
        );
    }
    let last = flight.path.last().unwrap();
    let end = Point::new(last.flown[0], last.flown[1]);
    assert!((end - forest.goal).norm() < 0.1, "ends at {end:?}");
    assert!((last.time_s - flight.plan.duration()).abs() < 0.011);
}

/// Holds a small roll whatever it is asked: the vehicle drifts off its plan.
struct Drifter;

impl TrackerController for Drifter {
    fn name(&self) -> &str {
        "drifter"
    }
    fn reset(&mut self) {}
    fn command(&mut self, _: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        Ok([0.02, 0.0])
    }
}

#[test]
fn a_collision_on_the_flown_path_is_caught_where_the_plan_is_clear() {
    let world = world(None, 0.0).unwrap();
    let mut forest = episode_forest(&world.replanner, 1, 0);
    forest.obstacles.clear();
    let fly = |forest: &knotfly_envs::forest::Forest, controller: &mut dyn TrackerController| {
        fly_stack(
            &world,
            forest,
            Replanning::Knot(&mut SmoothHeuristic),
            controller,
        )
        .unwrap()
    };
    // Where the drifting vehicle first is 0.4 m off its straight plan, a pipe: the plan clears
    // it by far more than r_vehicle + d_safe, so it is never replanned around.
    let drifted = fly(&forest, &mut Drifter);
    let direction = (forest.goal - forest.start).normalize();
    let off_line = |p: Point| {
        let p = p - forest.start;
        (p - direction * p.dot(&direction)).norm()
    };
    let sample = drifted
        .path
        .iter()
        .find(|s| off_line(Point::new(s.flown[0], s.flown[1])) >= 0.4)
        .expect("the drifter leaves its plan");
    let pipe = Obstacle {
        center: Point::new(sample.flown[0], sample.flown[1]),
        radius: 0.08,
    };
    forest.obstacles = vec![pipe];
    let flight = fly(&forest, &mut Drifter);
    assert!(flight.replans.is_empty(), "the plan never conflicts");
    assert_eq!(flight.failure, Some(StackFailure::FlownCollision));
    // It stopped where the flown path first came within the inflated disc.
    let last = flight.path.last().unwrap();
    let gap = (Point::new(last.flown[0], last.flown[1]) - pipe.center).norm() - pipe.radius;
    assert!(gap < world.judged_clearance(), "{gap}");
    assert!(flight.min_clearance_m < world.replanner.safety_margin);
    // The same forest under the MPC keeps to its plan and succeeds.
    let (_, make) = controller(&world.tracker, StackController::Mpc, None).unwrap();
    assert_eq!(fly(&forest, make().unwrap().as_mut()).failure, None);
}

#[test]
fn stack_flights_do_not_depend_on_the_thread_count() {
    let world = world(None, 0.02).unwrap();
    let (_, make) = controller(&world.tracker, StackController::LqrAttitude, None).unwrap();
    let agent = ReplannerPolicy::SmoothHeuristic.agent();
    let on = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| evaluate_stack(&world, agent, &make, 12, 7).unwrap())
    };
    let (one, two) = (on(1), on(2));
    assert_eq!(one.len(), 12);
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.failure, b.failure);
        assert_eq!(a.path, b.path);
        assert_eq!(a.plan, b.plan);
        assert_eq!(a.replans.len(), b.replans.len());
    }
    assert!(
        one.iter().any(|f| !f.replans.is_empty()),
        "some forest needs a replan"
    );
}

/// Runs `eval stack`; asserts exit code 2 and that stderr contains `needle`.
fn refused(args: &[&str], needle: &str) {
    let out = Command::new(EVAL).arg("stack").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: `{needle}` not in {stderr}"
    );
}

#[test]
fn bad_stack_input_is_refused_with_exit_code_2() {
    let root = env!("CARGO_MANIFEST_DIR");
    let pretrained = |name: &str| format!("{root}/../policies/pretrained/{name}");
    refused(
        &["--controller", "pid"],
        "invalid value 'pid' for '--controller",
    );
    refused(
        &["--error-budget", "-0.01", "--episodes", "1"],
        "--error-budget -0.01: must be finite and at least 0",
    );
    refused(
        &["--replanner-checkpoint", &pretrained("tracker-default")],
        "replanner",
    );
    refused(
        &["--replanner-checkpoint", &pretrained("replanner-default")],
        "the replanner checkpoint was trained on preset `default`; the stack flies `crazyflie`",
    );
    refused(
        &["--tracker-checkpoint", &pretrained("tracker-thesis")],
        "the tracker checkpoint was trained on tracker preset",
    );
    refused(
        &["--tracker-checkpoint", &pretrained("replanner-crazyflie")],
        "tracker",
    );
    refused(
        &[
            "--controller",
            "mpc",
            "--tracker-checkpoint",
            &pretrained("tracker-default"),
        ],
        "--tracker-checkpoint is flown as --controller ppo",
    );
    refused(
        &[
            "--episodes",
            "2",
            "--plot",
            "/tmp/x.svg",
            "--plot-episode",
            "5",
        ],
        "--plot-episode 5 is not among the 2 episodes",
    );
}

#[test]
fn the_stack_references_follow_the_planned_crossing_and_its_replans() {
    use knotfly_training::stack::references::StackReferences;
    let references = StackReferences {
        world: world(None, 0.02).unwrap(),
        relocation: knotfly_training::replanner::Relocation::Baseline(
            ReplannerPolicy::SmoothHeuristic,
        ),
    };
    let mut replanned = 0;
    for seed in 0..8 {
        let schedule = references.schedule(seed).unwrap();
        // The same seed gives the same schedule.
        let again = references.schedule(seed).unwrap();
        assert_eq!(schedule.first.path, again.first.path);
        assert_eq!(schedule.replans.len(), again.replans.len());
        // The vehicle starts where the reference does, at its velocity (cruise on the run-up).
        let r = schedule.first.reference(0.0).unwrap();
        assert!((schedule.start.position - r.position).norm() < 1e-12);
        assert!((schedule.start.world_velocity() - r.velocity).norm() < 1e-12);
        let cruise = references.world.replanner.v_cruise;
        assert!((r.velocity.norm() - cruise).abs() < 1e-9);
        // Every reference lies in the box, which holds the square, the start and the goal.
        let duration = schedule.first.duration();
        let mut previous = 0.0;
        for (time, reference) in &schedule.replans {
            assert!(*time >= previous && *time < duration);
            previous = *time;
            // A replan keeps the clock and starts where the plan it replaces was.
            assert!((reference.duration() - duration).abs() < 1e-9);
            for k in 0..=100 {
                let p = reference
                    .reference(duration * k as f64 / 100.0)
                    .unwrap()
                    .position;
                assert!(p.x > 0.0 && p.x < schedule.arena[0], "{p:?}");
                assert!(p.y > 0.0 && p.y < schedule.arena[1], "{p:?}");
            }
        }
        replanned += schedule.replans.len();
    }
    assert!(replanned > 0, "some crossing replans");
}
