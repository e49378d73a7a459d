//! Both halves of the thesis as one embedding (§3.6–3.7, Fig. 3.19; docs/stack.md): an
//! [`Autopilot`] holds the plan, replans it with a [`Replanner`] when a newly sensed obstacle
//! conflicts with the rest of it, and flies it with a [`Tracker`], as `eval stack` does.
//!
//! Each call of [`Autopilot::step`] (every 10 ms on the stack's vehicle), in `eval stack`'s
//! order: the obstacles sensed now join those known; when any is new, or the plan changed,
//! the rest of the plan (from u = t/T) is checked against every known obstacle and replanned on
//! a conflict, held to d_safe plus the error budget; then the tracker commands roll and pitch
//! on the plan. What it returns is the firmware's [`Setpoint`]: roll, pitch, yaw 0 and the
//! altitude. The thrust is the firmware's altitude loop's, as in the tracker's world, where
//! the tracker commands roll and pitch alone (docs/tracker.md).
//!
//! Positions live in two frames. The plan and the obstacles are in the map's; the vehicle's
//! state is in the vehicle's own (its estimator's), which is the map's shifted by the offset
//! given to [`Autopilot::begin`] (zero where the two agree).

use crate::replanner::{Replanner, ReplannerError};
use crate::tracker::{ControllerError, Tracker, TrackerError};
use knotfly_envs::bspline::{Point, SplineError, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::{Rejection, ReplanError, ReplanOutcome, ReplannerPreset};
use knotfly_envs::tracker::{RigidBodyState, Setpoint, TrackerPreset, TrackerTrajectory};

/// What happened to the plan in one [`Autopilot::step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanStatus {
    /// Nothing new conflicts with the plan: it is flown on.
    Kept,
    /// A conflict was sensed and a new plan, checked, replaced the plan.
    Replanned,
    /// A conflict was sensed and no feasible relocation was found: the plan is unchanged and
    /// still conflicts (`eval stack` ends such a flight as `no_feasible_action`).
    NoFeasibleRelocation(Rejection),
    /// A conflict was sensed after the preset's limit of replans per flight (`timeout`).
    TooManyReplans,
    /// The plan's time has run out: the goal is reached.
    Goal,
}

/// What [`Autopilot::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotStep {
    /// For the firmware: roll and pitch, radians, clipped to the tracker's bound; yaw 0; the
    /// altitude, metres.
    pub setpoint: Setpoint,
    pub status: PlanStatus,
}

/// Why the autopilot could not be built or could not step.
#[derive(Debug, thiserror::Error)]
pub enum AutopilotError {
    #[error(transparent)]
    Replanner(#[from] ReplannerError),
    #[error(transparent)]
    Tracker(#[from] TrackerError),
    #[error("replan: {0}")]
    Replan(#[from] ReplanError),
    #[error("tracker command: {0}")]
    Command(#[from] ControllerError),
    #[error("plan: {0}")]
    Spline(#[from] SplineError),
    #[error(
        "the replanner plans the `{0}` preset; the autopilot flies the `crazyflie` room (the preset whose limits the tracker's vehicle can follow)"
    )]
    ReplannerPreset(ReplannerPreset),
    #[error("the tracker flies the `{0}` preset; the autopilot needs the `default` vehicle")]
    TrackerPreset(TrackerPreset),
    #[error("the {what} is not finite")]
    NonFinite { what: &'static str },
    #[error("step before begin: give the autopilot a plan first")]
    NoPlan,
}

/// The plan being flown.
#[derive(Debug, Clone)]
struct Flying {
    plan: Trajectory,
    /// The plan in the vehicle's frame, at the flight altitude.
    reference: TrackerTrajectory,
    /// Vehicle frame = map frame + offset.
    offset: Point,
    /// The first plan's duration T, s: u = t / T.
    duration: f64,
    /// Every obstacle sensed so far, in the order first sensed.
    known: Vec<Obstacle>,
    /// The known obstacles or the plan changed since the last conflict check.
    unchecked: bool,
    replans: usize,
}

/// The replanner and the tracker as one flight stack (module docs).
#[derive(Debug)]
pub struct Autopilot {
    replanner: Replanner,
    tracker: Tracker,
    flying: Option<Flying>,
}

impl Autopilot {
    /// `replanner` (a `crazyflie` one) and `tracker` (on the `default` vehicle), the replans
    /// held `error_budget_m` metres farther from every obstacle than the preset's d_safe.
    pub fn new(
        replanner: Replanner,
        tracker: Tracker,
        error_budget_m: f64,
    ) -> Result<Self, AutopilotError> {
        if replanner.config().preset != ReplannerPreset::Crazyflie {
            return Err(AutopilotError::ReplannerPreset(replanner.config().preset));
        }
        if tracker.config().preset != TrackerPreset::Default {
            return Err(AutopilotError::TrackerPreset(tracker.config().preset));
        }
        Ok(Self {
            replanner: replanner.with_error_budget(error_budget_m)?,
            tracker,
            flying: None,
        })
    }

    /// The shipped `crazyflie` replanner and the shipped stack tracker (`tracker-stack`).
    pub fn shipped(error_budget_m: f64) -> Result<Self, AutopilotError> {
        let replanner = Replanner::default_policy_for(ReplannerPreset::Crazyflie)?;
        Self::new(replanner, Tracker::stack_policy()?, error_budget_m)
    }

    /// The trained replanner in checkpoint directory `replanner_dir` and the trained tracker in
    /// `tracker_dir`; a checkpoint of the wrong task, room or vehicle is a typed error naming it.
    pub fn load(
        replanner_dir: &std::path::Path,
        tracker_dir: &std::path::Path,
        error_budget_m: f64,
    ) -> Result<Self, AutopilotError> {
        let replanner = Replanner::load(replanner_dir)?;
        Self::new(replanner, Tracker::load(tracker_dir)?, error_budget_m)
    }

    /// Restarts the replanner's candidate streams from `seed` (for instance at each flight).
    pub fn reseed(&mut self, seed: u64) {
        self.replanner.reseed(seed);
    }

    pub fn replanner(&self) -> &Replanner {
        &self.replanner
    }

    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Starts a flight on `plan` (map frame), the vehicle's frame being the map's shifted by
    /// `offset`: forgets the obstacles and the tracker's memory.
    pub fn begin(&mut self, plan: Trajectory, offset: Point) -> Result<(), AutopilotError> {
        if !(offset.x.is_finite() && offset.y.is_finite()) {
            return Err(AutopilotError::NonFinite { what: "offset" });
        }
        let altitude = self.tracker.config().trajectory.altitude;
        let reference = TrackerTrajectory::shifted(&plan, offset, altitude)?;
        self.tracker.reset();
        self.flying = Some(Flying {
            duration: plan.duration(),
            plan,
            reference,
            offset,
            known: Vec::new(),
            unchecked: true,
            replans: 0,
        });
        Ok(())
    }

    /// The plan flown now (map frame); `None` before [`Autopilot::begin`].
    pub fn plan(&self) -> Option<&Trajectory> {
        self.flying.as_ref().map(|f| &f.plan)
    }

    /// The obstacles sensed so far.
    pub fn known_obstacles(&self) -> &[Obstacle] {
        self.flying.as_ref().map_or(&[], |f| &f.known)
    }

    /// One step at `time` seconds into the flight, the vehicle in `state` (its frame), with the
    /// obstacles the sensor sees now (map frame; those already known may be given again).
    pub fn step(
        &mut self,
        time: f64,
        state: &RigidBodyState,
        sensed: &[Obstacle],
    ) -> Result<AutopilotStep, AutopilotError> {
        if !time.is_finite() {
            return Err(AutopilotError::NonFinite { what: "time" });
        }
        if !state.is_finite() {
            return Err(AutopilotError::NonFinite {
                what: "vehicle state",
            });
        }
        let flying = self.flying.as_mut().ok_or(AutopilotError::NoPlan)?;
        for obstacle in sensed {
            let finite =
                obstacle.center.iter().all(|c| c.is_finite()) && obstacle.radius.is_finite();
            if !finite {
                return Err(AutopilotError::NonFinite { what: "obstacle" });
            }
            if !flying.known.contains(obstacle) {
                flying.known.push(*obstacle);
                flying.unchecked = true;
            }
        }
        let altitude = self.tracker.config().trajectory.altitude;
        let u = (time / flying.duration).clamp(0.0, 1.0);
        let mut status = PlanStatus::Kept;
        if flying.unchecked {
            flying.unchecked = false;
            status = match self.replanner.replan(&flying.plan, u, &flying.known)? {
                ReplanOutcome::Clear => PlanStatus::Kept,
                _ if flying.replans >= self.replanner.config().max_replans_per_flight => {
                    PlanStatus::TooManyReplans
                }
                ReplanOutcome::Replanned { plan, .. } => {
                    flying.replans += 1;
                    flying.reference = TrackerTrajectory::shifted(&plan, flying.offset, altitude)?;
                    flying.plan = plan;
                    flying.unchecked = true;
                    PlanStatus::Replanned
                }
                ReplanOutcome::NoFeasibleRelocation { rejection, .. } => {
                    flying.replans += 1;
                    PlanStatus::NoFeasibleRelocation(rejection)
                }
            };
        }
        if u >= 1.0 && status == PlanStatus::Kept {
            status = PlanStatus::Goal;
        }
        let [roll, pitch] = self.tracker.command(state, &flying.reference, time)?;
        Ok(AutopilotStep {
            setpoint: Setpoint {
                roll,
                pitch,
                yaw: 0.0,
                altitude: flying.reference.altitude,
            },
            status,
        })
    }
}
