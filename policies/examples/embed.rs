//! Embedding knotfly's policies in a flight stack: the shipped replanner dodges an obstacle that
//! the sensor reports ahead of a straight plan, and the shipped tracker commands roll and pitch
//! for a vehicle at rest at the start of a reference. Run it with
//!
//!     cargo run --release -p knotfly-policies --example embed
//!
//! Use `Replanner::load(dir)` / `Tracker::load(dir)` for a checkpoint of your own, and
//! `Replanner::heuristic(preset)`, `Tracker::lqr()` for the baselines behind the same calls.

use knotfly_policies::{
    BSpline, Obstacle, Point, ReplanOutcome, Replanner, RigidBodyState, Tracker, TrackerTrajectory,
    Trajectory, Vector3,
};
use std::process::ExitCode;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("embed: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    // The replanner: a 20 m straight plan at 9.75 m/s (the `default` preset's initial plan).
    let mut replanner = Replanner::default_policy()?;
    let cfg = replanner.config();
    let line = BSpline::straight_line(
        cfg.degree,
        cfg.control_point_count(20.0),
        Point::new(0.0, 0.0),
        Point::new(20.0, 0.0),
    )?;
    let plan = Trajectory::new(line, 20.0 / cfg.v_cruise)?;
    let sensed = [Obstacle {
        center: Point::new(9.0, 0.35),
        radius: 0.25,
    }];
    let u_now = 0.1;
    let started = std::time::Instant::now();
    let outcome = replanner.replan(&plan, u_now, &sensed)?;
    let micros = started.elapsed().as_secs_f64() * 1e6;
    match &outcome {
        ReplanOutcome::Clear => println!("replanner: the plan is clear"),
        ReplanOutcome::Replanned { plan, relocation } => {
            let e = &relocation.evaluation;
            println!(
                "replanner ({}): knot inserted at u = {:.4}, control points {:?} moved, \
                 clearance margin {:.3} m, limits margin {:.3}, agility cost {:.4}, \
                 {} control points now ({micros:.1} µs)",
                replanner.name(),
                relocation.inserted_knot,
                relocation.moved,
                e.clearance_margin,
                e.limits_margin,
                e.agility_cost,
                plan.spline.len()
            );
        }
        ReplanOutcome::NoFeasibleRelocation { rejection, .. } => {
            println!(
                "replanner: no feasible relocation ({}); keep the plan",
                rejection.name()
            );
        }
    }

    // The tracker: hover at the start of a 3 m straight reference at 1 m altitude.
    let mut tracker = Tracker::default_policy()?;
    let path = BSpline::straight_line(5, 6, Point::new(0.5, 0.5), Point::new(3.5, 0.5))?;
    let reference = TrackerTrajectory {
        path: Trajectory::new(path, 3.0)?,
        altitude: 1.0,
    };
    let state = RigidBodyState::at_rest(Vector3::new(0.5, 0.5, 1.0));
    for step in 0..3 {
        let t = 0.01 * f64::from(step);
        let [roll, pitch] = tracker.command(&state, &reference, t)?;
        println!(
            "tracker ({}): t = {t:.2} s → roll {:.2}°, pitch {:.2}°",
            tracker.name(),
            roll.to_degrees(),
            pitch.to_degrees()
        );
    }
    Ok(())
}
