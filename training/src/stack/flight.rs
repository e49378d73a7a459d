//! One flight of the whole stack (thesis §3.6–3.7, Fig. 3.19; SPEC §11; docs/stack.md): the
//! replanner changes the spline as the sensor, carried by the *flown* vehicle, sees obstacles,
//! and a tracking controller flies the current spline at 100 Hz on the simulated Crazyflie of
//! the tracker's world (firmware loops, dynamics). Collisions are judged on the flown path.
//!
//! Each 10 ms step, in this order:
//! 1. the flown position is judged against every obstacle of the forest, sensed or not: closer
//!    than r_obs + r_vehicle + d_safe (the preset's d_safe, without the error budget; the
//!    inflated disc of (3.40)) is `flown_collision`;
//! 2. the sensor, at the flown position and looking along the flown velocity, senses; a new
//!    obstacle that conflicts with the remaining plan (from u = t/T) is handled by a replan, its
//!    d_safe grown by the error budget; a replan with no feasible relocation ends the flight as
//!    `eval replanner`'s flights end (`no_feasible_action`);
//! 3. the goal is reached when the plan's time has run out (u = 1);
//! 4. the controller commands roll and pitch on the current plan, and the vehicle flies 10 ms;
//!    leaving the arena, or losing the vehicle (a tilt past the tracker's limit, a non-finite
//!    state), is `left_arena`.
//!
//! The tracker's world has its box at the origin, so the stack flies in the forest's frame
//! shifted by [`Arena::shift`]; the tracker's `default` observation has no absolute x, y, so
//! the shift changes nothing the controller sees.

use knotfly_envs::bspline::{Point, SplineError, Trajectory};
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::forest::Forest;
use knotfly_envs::replanner::flight::{Event, Flight};
use knotfly_envs::replanner::{FailureReason, ReplanRecord, ReplannerConfig, Replanning};
use knotfly_envs::tracker::{
    RigidBodyState, TrackerConfig, TrackerConfigError, TrackerEnv, TrackerTrajectory,
};
use knotfly_policies::tracker::{ControllerError, ControllerInput, TrackerController};
use nalgebra::Vector3;
use serde::Serialize;
use std::time::Instant;

/// How far the arena reaches beyond the square, the start and the goal, metres: the vehicle
/// may leave its plan by this much anywhere before the flight counts as `left_arena`. Ten times
/// the shipped tracker's largest error on the `default` references, and less than the run-up.
pub const ARENA_MARGIN_M: f64 = 0.5;

/// Slack of the flown collision check, metres: the 10 ms samples of a path flown at up to
/// 2.2 m/s lie 2.2 cm apart, so a closest approach between two of them is missed by at most
/// (1.1 cm)² / (2 · 0.12 m) ≈ 0.5 mm.
pub const FLOWN_CLEARANCE_TOLERANCE_M: f64 = 1e-3;

/// The world a stack flies: the replanner's preset, its error budget, and the tracker's
/// vehicle and firmware.
#[derive(Debug, Clone)]
pub struct StackWorld {
    /// The preset as `eval replanner` flies it (its d_safe without the budget).
    pub replanner: ReplannerConfig,
    /// Metres added to d_safe for the replanner's decisions (docs/stack.md, "The error budget").
    pub error_budget_m: f64,
    /// The tracker's task: vehicle, firmware, rate, command bound (its box is replaced by the
    /// stack's arena).
    pub tracker: TrackerConfig,
}

impl StackWorld {
    /// The replanner's configuration with the error budget added to d_safe: what the replans
    /// (and the planned-only flights) are held to.
    pub fn planning(&self) -> ReplannerConfig {
        let mut cfg = self.replanner.clone();
        cfg.safety_margin += self.error_budget_m;
        cfg
    }

    /// The distance from an obstacle's edge the flown path must keep: r_vehicle + d_safe.
    pub fn judged_clearance(&self) -> f64 {
        self.replanner.clearance()
    }
}

/// The box a stack flight may fly in, and where the forest's frame lies in the tracker's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arena {
    /// Tracker position = forest position + shift.
    pub shift: Point,
    /// The box's side along x and y, metres (from the origin of the tracker's frame).
    pub size: [f64; 2],
}

impl Arena {
    /// The square, the start and the goal, widened by [`ARENA_MARGIN_M`].
    pub fn of(forest: &Forest) -> Self {
        let corners = [
            Point::new(0.0, 0.0),
            Point::new(forest.side, forest.side),
            forest.start,
            forest.goal,
        ];
        let low = corners
            .iter()
            .fold(Point::repeat(f64::INFINITY), |m, p| m.inf(p));
        let high = corners
            .iter()
            .fold(Point::repeat(f64::NEG_INFINITY), |m, p| m.sup(p));
        let margin = Point::repeat(ARENA_MARGIN_M);
        let size = high - low + 2.0 * margin;
        Self {
            shift: margin - low,
            size: [size.x, size.y],
        }
    }

    /// Where the vehicle starts flying `plan` at `altitude`, in the tracker's frame: on the
    /// run-up, level at yaw 0 (the body frame is then the world's), at the plan's velocity.
    pub fn start(&self, plan: &Trajectory, altitude: f64) -> Result<RigidBodyState, SplineError> {
        let mut state = [Point::zeros(); 2];
        plan.state_at(0.0, &mut state)?;
        let start = state[0] + self.shift;
        let mut body = RigidBodyState::at_rest(Vector3::new(start.x, start.y, altitude));
        body.body_velocity = Vector3::new(state[1].x, state[1].y, 0.0);
        Ok(body)
    }

    /// `plan` in the tracker's frame at `altitude`.
    pub fn reference(
        &self,
        plan: &Trajectory,
        altitude: f64,
    ) -> Result<TrackerTrajectory, SplineError> {
        TrackerTrajectory::shifted(plan, self.shift, altitude)
    }
}

/// Why a stack flight failed: the replanner's reasons, or what the flown path did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum StackFailure {
    /// As `eval replanner` names it (a replan with no feasible relocation, too many replans).
    Replanner(FailureReason),
    /// The flown path entered an obstacle's inflated disc.
    FlownCollision,
    /// The vehicle left the arena or was lost.
    LeftArena,
}

impl StackFailure {
    /// Every reason a stack flight can fail with, in the order summaries list them.
    pub const ALL: [StackFailure; 6] = [
        StackFailure::Replanner(FailureReason::Collision),
        StackFailure::Replanner(FailureReason::NoFeasibleAction),
        StackFailure::Replanner(FailureReason::ConstraintViolation),
        StackFailure::Replanner(FailureReason::Timeout),
        StackFailure::FlownCollision,
        StackFailure::LeftArena,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StackFailure::Replanner(reason) => reason.name(),
            StackFailure::FlownCollision => "flown_collision",
            StackFailure::LeftArena => "left_arena",
        }
    }
}

/// One 10 ms sample of a stack flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlownSample {
    pub time_s: f64,
    /// Where the vehicle was, forest frame.
    pub flown: [f64; 2],
    /// Where the plan flown at that moment was.
    pub planned: [f64; 2],
}

/// A whole stack flight.
#[derive(Debug, Clone)]
pub struct StackFlight {
    /// `None` for a success.
    pub failure: Option<StackFailure>,
    pub initial: Trajectory,
    /// The last plan.
    pub plan: Trajectory,
    pub replans: Vec<ReplanRecord>,
    /// Every step's flown and planned position.
    pub path: Vec<FlownSample>,
    /// The smallest distance between the vehicle's disc and an obstacle's edge on the flown
    /// path, metres (negative inside).
    pub min_clearance_m: f64,
    /// Σ of the squared position errors along x and y over the steps flown.
    pub sum_squares: [f64; 2],
    /// The largest distance between the flown and the planned position, metres.
    pub max_position_error_m: f64,
    /// The flown path's length inside the square, metres.
    pub forest_length_m: f64,
    /// Each command's latency, microseconds.
    pub command_us: Vec<f64>,
}

impl StackFlight {
    pub fn success(&self) -> bool {
        self.failure.is_none()
    }
}

/// What can stop a stack flight from being flown at all.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    #[error("spline: {0}")]
    Spline(#[from] SplineError),
    #[error("tracker: {0}")]
    Env(#[from] EnvError),
    #[error("tracker config: {0}")]
    Config(#[from] TrackerConfigError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
}

/// Flies `forest` with `replanning` and `controller` (module docs).
pub fn fly_stack(
    world: &StackWorld,
    forest: &Forest,
    mut replanning: Replanning<'_>,
    controller: &mut dyn TrackerController,
) -> Result<StackFlight, StackError> {
    let planning = world.planning();
    let judged = world.judged_clearance();
    let mut flight = Flight::with_knowledge(&planning, forest, replanning.knowledge())?;
    let duration = flight.plan.duration();
    let arena = Arena::of(forest);
    let altitude = world.tracker.trajectory.altitude;
    let mut tracker = world.tracker.clone();
    tracker.arena = [arena.size[0], arena.size[1], tracker.arena[2]];
    let dt = tracker.step_dt();
    let mut env = TrackerEnv::new(tracker, 0)?;
    let mut obs = vec![0f32; env.config().observation_dim()];
    let body = arena.start(&flight.plan, altitude)?;
    env.reset_with(arena.reference(&flight.plan, altitude)?, body, &mut obs)?;
    controller.reset();

    let mut out = StackFlight {
        failure: None,
        initial: flight.plan.clone(),
        plan: flight.plan.clone(),
        replans: Vec::new(),
        path: Vec::new(),
        min_clearance_m: f64::INFINITY,
        sum_squares: [0.0; 2],
        max_position_error_m: 0.0,
        forest_length_m: 0.0,
        command_us: Vec::new(),
    };
    let mut replan_obs = Vec::new();
    let mut previous: Option<Point> = None;
    let last_step = (duration / dt).ceil() as u64 + 1;
    let mut plan_flown = false;
    for _ in 0..=last_step {
        let snapshot = env.measured_snapshot().ok_or(EnvError::NotReset)?;
        let flown = Point::new(snapshot.body.position.x, snapshot.body.position.y) - arena.shift;
        let velocity = Point::new(snapshot.velocity.x, snapshot.velocity.y);
        let planned =
            Point::new(snapshot.reference.position.x, snapshot.reference.position.y) - arena.shift;
        out.path.push(FlownSample {
            time_s: snapshot.time,
            flown: [flown.x, flown.y],
            planned: [planned.x, planned.y],
        });
        if let Some(p) = previous
            && forest.contains(0.5 * (p + flown))
        {
            out.forest_length_m += (flown - p).norm();
        }
        previous = Some(flown);
        let error = planned - flown;
        out.sum_squares[0] += error.x * error.x;
        out.sum_squares[1] += error.y * error.y;
        out.max_position_error_m = out.max_position_error_m.max(error.norm());
        // 1. The flown position against every obstacle.
        let clearance = forest
            .obstacles
            .iter()
            .map(|o| (flown - o.center).norm() - o.radius)
            .fold(f64::INFINITY, f64::min);
        out.min_clearance_m = out
            .min_clearance_m
            .min(clearance - world.replanner.vehicle_radius);
        if clearance < judged - FLOWN_CLEARANCE_TOLERANCE_M {
            out.failure = Some(StackFailure::FlownCollision);
            break;
        }
        // 2. Sense from the flown state; replan on a conflict.
        flight.u = (snapshot.time / duration).min(1.0);
        flight.sense_from(flown, velocity);
        if let Some(Event::Conflict {
            sensed,
            detected_at,
            ..
        }) = flight.conflict()?
        {
            if out.replans.len() >= planning.max_replans_per_flight {
                out.failure = Some(StackFailure::Replanner(FailureReason::Timeout));
                break;
            }
            let record =
                replanning.replan(&planning, &flight, sensed, detected_at, &mut replan_obs)?;
            let accepted = record.after.clone();
            out.replans.push(record);
            match accepted {
                Some(plan) => {
                    env.replace_trajectory(arena.reference(&plan, altitude)?, &mut obs)?;
                    flight.set_plan(plan);
                }
                None => {
                    out.failure = Some(StackFailure::Replanner(FailureReason::NoFeasibleAction));
                    break;
                }
            }
        }
        // 3. The goal: the plan's time has run out.
        if flight.u >= 1.0 || plan_flown {
            break;
        }
        // 4. Command and fly 10 ms.
        let snapshot = env.measured_snapshot().ok_or(EnvError::NotReset)?;
        let trajectory = env.trajectory().cloned().ok_or(EnvError::NotReset)?;
        let asked = Instant::now();
        let [roll, pitch] = controller.command(&ControllerInput {
            observation: &obs,
            state: &snapshot,
            trajectory: &trajectory,
        })?;
        out.command_us.push(asked.elapsed().as_secs_f64() * 1e6);
        let step = env.step(&[roll as f32, pitch as f32], &mut obs)?;
        if step.terminated {
            out.failure = Some(StackFailure::LeftArena);
            break;
        }
        plan_flown = step.truncated;
    }
    out.plan = flight.plan;
    Ok(out)
}
