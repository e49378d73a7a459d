//! The whole stack through one type: an `Autopilot` (the shipped `crazyflie` replanner and the
//! shipped stack tracker) flies one room of pipes on the simulated Crazyflie, the emulated
//! sensor reporting the pipes it sees from the flown position. Run it with
//!
//!     cargo run --release -p knotfly-policies --example autopilot [-- SEED]
//!
//! On a vehicle, the simulator's state is the estimator's, the sensed pipes are the camera's,
//! and the setpoint goes to the firmware's commander.

use knotfly_envs::env::Env;
use knotfly_envs::replanner::flight::initial_plan;
use knotfly_envs::replanner::{ReplannerConfig, ReplannerPreset};
use knotfly_envs::tracker::{RigidBodyState, TrackerEnv, TrackerPreset};
use knotfly_policies::{Autopilot, PlanStatus, Point, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::process::ExitCode;

/// Metres added to d_safe: `eval stack`'s default budget (docs/stack.md, "The error budget").
const ERROR_BUDGET_M: f64 = 0.0205;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("autopilot: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let room: ReplannerConfig = ReplannerPreset::Crazyflie.config();
    // The room: `autopilot SEED` draws another.
    let seed = match std::env::args().nth(1) {
        Some(arg) => arg
            .parse()
            .map_err(|_| format!("seed `{arg}`: expected an integer"))?,
        None => 6,
    };
    let forest = room.sample_forest(&mut StdRng::seed_from_u64(seed));
    let mut autopilot = Autopilot::shipped(ERROR_BUDGET_M)?;
    let mut planning = room.clone();
    planning.safety_margin += ERROR_BUDGET_M;
    let plan = initial_plan(&planning, &forest)?;

    // The simulator: the tracker's vehicle and firmware, in a box holding the room, its run-up
    // and its run-out with a metre to spare. The box starts at 0, so the vehicle's frame is
    // the room's shifted by `offset`.
    let low = forest.start.inf(&forest.goal).inf(&Point::zeros());
    let high = forest
        .start
        .sup(&forest.goal)
        .sup(&Point::repeat(forest.side));
    let offset = Point::repeat(1.0) - low;
    let mut vehicle = TrackerPreset::Default.config();
    let size = high - low + Point::repeat(2.0);
    vehicle.arena = [size.x, size.y, vehicle.arena[2]];
    // It starts on the run-up, level, at the plan's speed.
    let mut derivatives = [Point::zeros(); 2];
    plan.state_at(0.0, &mut derivatives)?;
    let start = derivatives[0] + offset;
    let mut body = RigidBodyState::at_rest(Vector3::new(start.x, start.y, 1.0));
    body.body_velocity = Vector3::new(derivatives[1].x, derivatives[1].y, 0.0);
    let mut env = TrackerEnv::new(vehicle, 0)?;
    let mut observation = vec![0f32; env.config().observation_dim()];
    let reference = knotfly_envs::tracker::TrackerTrajectory::shifted(&plan, offset, 1.0)?;
    env.reset_with(reference, body, &mut observation)?;
    autopilot.begin(plan, offset)?;

    let sensor = room.sensor;
    let mut replans = 0;
    let mut closest = f64::INFINITY;
    loop {
        let state = env.snapshot().ok_or("the simulator lost its episode")?;
        let p = state.body.position;
        let flown = Point::new(p.x, p.y) - offset;
        let velocity = Point::new(state.velocity.x, state.velocity.y);
        let sensed: Vec<_> = (forest.obstacles.iter())
            .filter(|o| sensor.senses(flown, velocity, o))
            .copied()
            .collect();
        for o in &forest.obstacles {
            closest = closest.min((flown - o.center).norm() - o.radius - room.vehicle_radius);
        }
        let step = autopilot.step(state.time, &state.body, &sensed)?;
        match step.status {
            PlanStatus::Replanned => replans += 1,
            PlanStatus::Kept => {}
            PlanStatus::Goal => break,
            other => {
                return Err(format!("the flight ends at {:.2} s: {other:?}", state.time).into());
            }
        }
        let s = step.setpoint;
        if env
            .step(&[s.roll as f32, s.pitch as f32], &mut observation)?
            .terminated
        {
            return Err("the vehicle left the box".into());
        }
    }
    println!(
        "crossed the room: {} pipes sensed, {replans} replans, closest pass {:.1} cm from a pipe",
        autopilot.known_obstacles().len(),
        100.0 * closest
    );
    Ok(())
}
