//! Closed-loop forest flight (thesis §3.5): fly start → goal along the plan, sensing every
//! δ seconds (the latency budget); whenever a newly sensed obstacle conflicts with the remaining
//! plan, detect → insert → relocate on the current, already-modified spline.
//!
//! The vehicle tracks its plan perfectly, and no replan ever changes the plan before u0 + δ
//! (3.33), so the final plan *is* the flown path. Outcome, in this order:
//! * `no_feasible_action` — a decision found no relocation that passes every constraint (or no
//!   control point the safety rule lets move); the thesis would "hold the action", so the flight
//!   is a failure at that point;
//! * `timeout` — more than `max_replans_per_flight` replans;
//! * `collision` — the flown path enters an obstacle's inflated disc (3.40) (an obstacle the sensor
//!   never saw, or one missed between constraint samples by more than 1 mm);
//! * `constraint_violation` — the flown path breaks a dynamic limit by more than 1 % somewhere
//!   between the samples at which every accepted modification was checked;
//! * otherwise `success`.

pub use super::conflict::CONFLICT_GROUP_RADIUS;
pub use super::relocator::Relocator;

use super::conflict::{conflict_group, conflicts};
use super::constraints::{Tolerance, first_violation, plan_yaw};
use super::planner::{PlanOutcome, PlanSearch, Planner, replan_with};
use super::replan::{Relocation, ReplanError, ReplanOutcome, replan};
use super::{ReplannerConfig, Verdict};
use crate::bspline::{BSpline, Point, SpanCurve, SplineError, SplineEvaluator, Trajectory};
use crate::forest::{Forest, Obstacle, Sector, SensorView};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Tolerance of the final collision check on the flown path, metres.
pub const CLEARANCE_TOLERANCE: f64 = 1e-3;
/// Relative tolerance of the final dynamic-limit check on the flown path.
pub const LIMITS_TOLERANCE: f64 = 0.01;

/// Why a flight failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureReason {
    Collision,
    NoFeasibleAction,
    ConstraintViolation,
    Timeout,
}

impl FailureReason {
    pub const ALL: [FailureReason; 4] = [
        FailureReason::Collision,
        FailureReason::NoFeasibleAction,
        FailureReason::ConstraintViolation,
        FailureReason::Timeout,
    ];
    pub fn name(self) -> &'static str {
        match self {
            FailureReason::Collision => "collision",
            FailureReason::NoFeasibleAction => "no_feasible_action",
            FailureReason::ConstraintViolation => "constraint_violation",
            FailureReason::Timeout => "timeout",
        }
    }
}

/// How a flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Success,
    Failure(FailureReason),
}

/// One replan, with everything needed to re-check it independently (`--trace`, docs/cli.md "Traces").
#[derive(Debug, Clone)]
pub struct ReplanRecord {
    pub u0: f64,
    pub u_bar: f64,
    pub before: Trajectory,
    /// The new plan when accepted.
    pub after: Option<Trajectory>,
    /// Indices of relocated control points in the spline after insertion.
    pub moved: Vec<usize>,
    /// The relocator's action (vehicle frame, before clipping).
    pub action: Vec<f32>,
    /// How many candidate actions (or plans) the replan checked
    /// ([`Relocation::candidates_checked`]): 0 when it asked no relocator (the action origin of a
    /// repair relocator passed, or no control point could move).
    pub candidates_checked: usize,
    /// For a plan-level replan ([`fly_planner`]), the knots the new plan inserted (`u_bar` is
    /// then NaN and `action` empty); `None` for a knot decision.
    pub plan_level_knots: Option<Vec<f64>>,
    /// Obstacles known when deciding.
    pub sensed: Vec<Obstacle>,
    /// "accepted", or why not.
    pub verdict: String,
    /// Detection (conflict check) → new spline, microseconds.
    pub latency_us: f64,
    /// Agility cost of the accepted modification.
    pub agility_cost: Option<f64>,
    /// A sampling planner's search ([`super::Planner::last_search`]); `None` otherwise.
    pub search: Option<PlanSearch>,
}

/// A whole flight.
#[derive(Debug, Clone)]
pub struct FlightReport {
    pub initial: Trajectory,
    /// The final plan = the flown path (up to the failure point, if any).
    pub flown: Trajectory,
    pub outcome: Outcome,
    pub replans: Vec<ReplanRecord>,
    /// Normalised time at which the flight ended: 1 at the goal; for a failure where it
    /// stopped (the failing decision's u0, or the first collision or limit violation on the
    /// flown path).
    pub u_end: f64,
    /// Length of the flown path inside the forest's square up to `u_end`, metres: the distance
    /// `eval` divides by the failures (forest metres per failure).
    pub forest_length_m: f64,
}

/// The straight, constant-speed initial plan start → goal at the cruise speed, with
/// [`ReplannerConfig::control_point_count`] control points for its length.
pub fn initial_plan(cfg: &ReplannerConfig, forest: &Forest) -> Result<Trajectory, SplineError> {
    let length = (forest.goal - forest.start).norm();
    let count = cfg.control_point_count(length);
    let spline = BSpline::straight_line(cfg.degree, count, forest.start, forest.goal)?;
    Trajectory::new(spline, length / cfg.v_cruise)
}

/// Steps of [`length_inside`]'s polyline: 1 cm on a 50 m path.
const LENGTH_STEPS: usize = 5000;

/// Length of `path` on [0, u_end] inside the forest's square, metres: the polyline through
/// [`LENGTH_STEPS`] equal steps in u, each step counted when its midpoint is in the square.
pub fn length_inside(path: &Trajectory, u_end: f64, forest: &Forest) -> Result<f64, SplineError> {
    let steps = LENGTH_STEPS;
    // Consecutive steps share a knot span: the evaluator keeps its polynomial.
    let mut curve = SplineEvaluator::new(&path.spline);
    let mut previous = curve.point(0.0)?;
    let mut inside = 0.0;
    for k in 1..=steps {
        let point = curve.point(u_end * k as f64 / steps as f64)?;
        if forest.contains(0.5 * (previous + point)) {
            inside += (point - previous).norm();
        }
        previous = point;
    }
    Ok(inside)
}

/// The vehicle flying its plan through a forest, sensing every δ seconds.
pub struct Flight {
    cfg: ReplannerConfig,
    obstacles: Vec<Obstacle>,
    pub plan: Trajectory,
    /// Current normalised time u0.
    pub u: f64,
    known: Vec<bool>,
    /// The known obstacles changed or the plan changed since the last conflict check.
    dirty: bool,
    /// The plan's polynomial on the knot span the vehicle is in, kept from tick to tick.
    span: Option<SpanCurve>,
    /// The sensor's sector, its trigonometry done once.
    sector: Sector,
    /// A bound on the plan's speed, m/s: the largest control point of its derivative over T
    /// (the convex hull property).
    speed_bound: f64,
    /// Ticks ahead at which the sensor provably senses nothing new: every unknown obstacle is
    /// farther beyond the sensor's reach than the vehicle can fly by then. They are not sensed,
    /// which changes nothing but the time taken.
    quiet_ticks: u64,
}

/// What the flight meets next.
pub enum Event {
    /// A conflict: the known obstacles, and the group (indices into them) to handle.
    Conflict {
        sensed: Vec<Obstacle>,
        group: Vec<usize>,
        detected_at: Instant,
    },
    /// The goal (u = 1) was reached with no conflict pending.
    Goal,
}

/// What a flight knows of the forest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knowledge {
    /// What its sensor has seen so far (every replanner of the thesis).
    Sensed,
    /// Every obstacle from the start, with no sensor: the whole-forest ceiling's world.
    WholeForest,
}

impl Flight {
    pub fn new(cfg: &ReplannerConfig, forest: &Forest) -> Result<Self, SplineError> {
        Self::with_knowledge(cfg, forest, Knowledge::Sensed)
    }

    /// A flight that knows `knowledge` of the forest.
    pub fn with_knowledge(
        cfg: &ReplannerConfig,
        forest: &Forest,
        knowledge: Knowledge,
    ) -> Result<Self, SplineError> {
        let plan = initial_plan(cfg, forest)?;
        Ok(Self {
            cfg: cfg.clone(),
            obstacles: forest.obstacles.clone(),
            speed_bound: speed_bound(&plan),
            sector: cfg.sensor.sector(),
            span: None,
            plan,
            u: 0.0,
            known: vec![knowledge == Knowledge::WholeForest; forest.obstacles.len()],
            dirty: true,
            quiet_ticks: 0,
        })
    }

    /// The obstacles sensed so far.
    pub fn sensed(&self) -> Vec<Obstacle> {
        self.obstacles
            .iter()
            .zip(&self.known)
            .filter(|(_, k)| **k)
            .map(|(o, _)| *o)
            .collect()
    }

    /// Replaces the plan (after an accepted replan); conflicts are checked again.
    pub fn set_plan(&mut self, plan: Trajectory) {
        self.speed_bound = speed_bound(&plan);
        self.plan = plan;
        self.dirty = true;
        self.quiet_ticks = 0;
        self.span = None;
    }

    /// The vehicle's position and velocity now, from the plan's polynomial on the current knot
    /// span (built once per span).
    fn sensing_state(&mut self) -> Result<[Point; 2], SplineError> {
        let u = self.u;
        let holds = |c: &SpanCurve| c.start <= u && (u < c.end || (u == 1.0 && c.end == 1.0));
        let curve = match &mut self.span {
            Some(curve) if holds(curve) => curve,
            slot => slot.insert(
                self.plan
                    .spline
                    .span_curve(self.plan.spline.find_span(u)?)?,
            ),
        };
        let d = curve.derivatives(u);
        Ok([d[0], d[1] / self.plan.duration()])
    }

    /// Flies tick by tick (sensing at each) until a known obstacle conflicts with the remaining
    /// plan, or the goal is reached.
    pub fn next_event(&mut self) -> Result<Event, SplineError> {
        let dt_u = self.cfg.latency_budget_s / self.plan.duration();
        loop {
            if self.quiet_ticks > 0 {
                self.quiet_ticks -= 1;
            } else {
                self.sense()?;
            }
            if let Some(conflict) = self.conflict()? {
                return Ok(conflict);
            }
            if self.u >= 1.0 {
                return Ok(Event::Goal);
            }
            self.u = (self.u + dt_u).min(1.0);
        }
    }

    /// The conflict of the remaining plan (from [`Flight::u`]) with the known obstacles, if the
    /// obstacles or the plan changed since the last check and there is one.
    pub fn conflict(&mut self) -> Result<Option<Event>, SplineError> {
        if !self.dirty {
            return Ok(None);
        }
        self.dirty = false;
        let detected_at = Instant::now();
        let sensed = self.sensed();
        let group = conflict_group(
            &self.plan,
            self.u,
            &sensed,
            self.cfg.clearance(),
            self.cfg.samples_per_span,
            CONFLICT_GROUP_RADIUS,
        )?;
        Ok((!group.is_empty()).then_some(Event::Conflict {
            sensed,
            group,
            detected_at,
        }))
    }

    /// Senses from the plan's state at [`Flight::u`]; when every unknown obstacle is beyond the
    /// sensor's reach, skips the ticks in which it stays so.
    fn sense(&mut self) -> Result<(), SplineError> {
        let state = self.sensing_state()?;
        let Some(view) = self.sector.view(state[0], state[1]) else {
            return Ok(());
        };
        if !self.sense_view(&view) {
            // Every unknown obstacle is beyond reach: it stays so while the vehicle flies less
            // than its gap (a tick flies at most the speed bound times δ; 1 % to spare, and one
            // tick less, for rounding).
            let gap = (self.obstacles.iter().zip(&self.known))
                .filter(|(_, known)| !**known)
                .map(|(o, _)| view.gap(o))
                .fold(f64::INFINITY, f64::min);
            let tick_m = 1.01 * self.speed_bound * self.cfg.latency_budget_s;
            let ticks = (gap / tick_m).floor();
            self.quiet_ticks = if ticks.is_finite() && ticks >= 2.0 {
                (ticks as u64 - 1).min(u64::from(u32::MAX))
            } else if gap.is_infinite() {
                u64::from(u32::MAX)
            } else {
                0
            };
        }
        Ok(())
    }

    /// Senses from a vehicle at `position` moving with `velocity` (the flown state of a tracked
    /// vehicle, rather than the plan's): every obstacle in the sensor's sector becomes known.
    pub fn sense_from(&mut self, position: Point, velocity: Point) {
        if let Some(view) = self.sector.view(position, velocity) {
            self.sense_view(&view);
        }
    }

    /// Marks the obstacles `view` senses as known; whether any unknown obstacle was within the
    /// sensor's reach.
    fn sense_view(&mut self, view: &SensorView) -> bool {
        let mut within_reach = false;
        for (i, o) in self.obstacles.iter().enumerate() {
            if self.known[i] || !view.in_reach(o) {
                continue;
            }
            within_reach = true;
            if view.senses(o) {
                self.known[i] = true;
                self.dirty = true;
            }
        }
        within_reach
    }
}

/// A bound on `plan`'s speed, m/s: the largest control point of its derivative curve over its
/// duration (every point of a B-spline lies in the convex hull of its control points); infinite
/// when the derivative cannot be formed.
fn speed_bound(plan: &Trajectory) -> f64 {
    match plan.spline.derivative_curve() {
        Ok(derivative) => {
            let largest = derivative
                .control_points()
                .iter()
                .map(|q| q.norm())
                .fold(0.0, f64::max);
            largest / plan.duration()
        }
        Err(_) => f64::INFINITY,
    }
}

/// Flies one forest with `relocator`, returning the outcome and every replan.
pub fn fly(
    cfg: &ReplannerConfig,
    forest: &Forest,
    relocator: &mut dyn Relocator,
) -> Result<FlightReport, SplineError> {
    fly_with(cfg, forest, Replanning::Knot(relocator))
}

/// Flies one forest with a plan-level `planner` ([`super::planner`]), knowing `knowledge` of
/// it, returning the outcome and every replan. The flight is judged as [`fly`]'s is.
pub fn fly_planner(
    cfg: &ReplannerConfig,
    forest: &Forest,
    planner: &mut dyn Planner,
    knowledge: Knowledge,
) -> Result<FlightReport, SplineError> {
    fly_with(cfg, forest, Replanning::Plan(planner, knowledge))
}

/// What handles a flight's conflicts: a knot decision's relocator ([`replan`]) or a plan-level
/// planner ([`replan_with`]) with what it knows of the forest.
pub enum Replanning<'a> {
    Knot(&'a mut dyn Relocator),
    Plan(&'a mut dyn Planner, Knowledge),
}

impl Replanning<'_> {
    /// What the flight knows of the forest.
    pub fn knowledge(&self) -> Knowledge {
        match self {
            Replanning::Knot(_) => Knowledge::Sensed,
            Replanning::Plan(_, knowledge) => *knowledge,
        }
    }

    /// One replan of `flight`'s plan at its present against the `sensed` obstacles, recorded;
    /// `obs` is the relocator's observation buffer.
    pub fn replan(
        &mut self,
        cfg: &ReplannerConfig,
        flight: &Flight,
        sensed: Vec<Obstacle>,
        detected_at: Instant,
        obs: &mut Vec<f32>,
    ) -> Result<ReplanRecord, SplineError> {
        match self {
            Replanning::Knot(relocator) => {
                replan_recorded(cfg, flight, sensed, detected_at, *relocator, obs)
            }
            Replanning::Plan(planner, _) => {
                plan_recorded(cfg, flight, sensed, detected_at, *planner)
            }
        }
    }
}

/// Flies one forest with `replanning`, returning the outcome and every replan.
pub fn fly_with(
    cfg: &ReplannerConfig,
    forest: &Forest,
    mut replanning: Replanning<'_>,
) -> Result<FlightReport, SplineError> {
    let mut obs = Vec::new();
    let flight = Flight::with_knowledge(cfg, forest, replanning.knowledge())?;
    fly_replanning(cfg, forest, flight, |flight, sensed, detected_at| {
        replanning.replan(cfg, flight, sensed, detected_at, &mut obs)
    })
}

/// The closed-loop flight of [`fly_with`]: `replan` handles each conflict and returns its
/// record.
fn fly_replanning(
    cfg: &ReplannerConfig,
    forest: &Forest,
    mut flight: Flight,
    mut replan: impl FnMut(&Flight, Vec<Obstacle>, Instant) -> Result<ReplanRecord, SplineError>,
) -> Result<FlightReport, SplineError> {
    let initial = flight.plan.clone();
    let mut replans = Vec::new();
    let failure = loop {
        match flight.next_event()? {
            Event::Goal => break None,
            Event::Conflict {
                sensed,
                detected_at,
                ..
            } => {
                if replans.len() >= cfg.max_replans_per_flight {
                    break Some(FailureReason::Timeout);
                }
                let record = replan(&flight, sensed, detected_at)?;
                let accepted = record.after.clone();
                replans.push(record);
                match accepted {
                    Some(plan) => flight.set_plan(plan),
                    None => break Some(FailureReason::NoFeasibleAction),
                }
            }
        }
    };
    let (outcome, u_end) = match failure {
        Some(reason) => (Outcome::Failure(reason), flight.u),
        None => match first_failure_on(cfg, &flight.plan, &forest.obstacles)? {
            Some((reason, u)) => (Outcome::Failure(reason), u),
            None => (Outcome::Success, 1.0),
        },
    };
    Ok(FlightReport {
        initial,
        forest_length_m: length_inside(&flight.plan, u_end, forest)?,
        flown: flight.plan,
        outcome,
        replans,
        u_end,
    })
}

/// One detect → insert → relocate → check cycle ([`replan`]), recorded.
fn replan_recorded(
    cfg: &ReplannerConfig,
    flight: &Flight,
    sensed: Vec<Obstacle>,
    detected_at: Instant,
    relocator: &mut dyn Relocator,
    obs: &mut Vec<f32>,
) -> Result<ReplanRecord, SplineError> {
    let outcome = replan(cfg, &flight.plan, flight.u, &sensed, relocator, obs);
    let mut record = ReplanRecord::unanswered(flight, detected_at);
    let describe = |r: Relocation, record: &mut ReplanRecord| {
        record.u_bar = r.inserted_knot;
        record.moved = r.moved;
        record.action = r.action;
        record.candidates_checked = r.candidates_checked;
    };
    match outcome {
        Err(ReplanError::Spline(e)) => return Err(e),
        Err(other) => record.verdict = other.to_string(),
        // The flight only replans when it found a conflict, so this does not happen.
        Ok(ReplanOutcome::Clear) => record.verdict = "clear".into(),
        Ok(ReplanOutcome::Replanned { plan, relocation }) => {
            record.verdict = Verdict::Accepted.name().into();
            record.agility_cost = Some(relocation.evaluation.agility_cost);
            record.after = Some(plan);
            describe(relocation, &mut record);
        }
        Ok(ReplanOutcome::NoFeasibleRelocation {
            rejection,
            relocation,
            ..
        }) => {
            record.verdict = rejection.name().into();
            if let Some(r) = relocation {
                describe(r, &mut record);
            }
        }
    }
    record.sensed = sensed;
    Ok(record)
}

/// One plan-level replan ([`replan_with`]), recorded.
fn plan_recorded(
    cfg: &ReplannerConfig,
    flight: &Flight,
    known: Vec<Obstacle>,
    detected_at: Instant,
    planner: &mut dyn Planner,
) -> Result<ReplanRecord, SplineError> {
    let outcome = replan_with(cfg, &flight.plan, flight.u, &known, planner);
    let mut record = ReplanRecord::unanswered(flight, detected_at);
    record.plan_level_knots = Some(Vec::new());
    let describe = |r: super::planner::PlanReplan, record: &mut ReplanRecord| {
        record.plan_level_knots = Some(r.inserted_knots);
        record.moved = r.moved;
        record.candidates_checked = r.candidates_checked;
    };
    let asked = matches!(
        outcome,
        Ok(PlanOutcome::Replanned { .. } | PlanOutcome::NoFeasiblePlan { .. })
    );
    match outcome {
        Err(ReplanError::Spline(e)) => return Err(e),
        Err(other) => record.verdict = other.to_string(),
        Ok(PlanOutcome::Clear) => record.verdict = "clear".into(),
        Ok(PlanOutcome::Replanned { plan, replan }) => {
            record.verdict = Verdict::Accepted.name().into();
            record.agility_cost = Some(replan.evaluation.agility_cost);
            record.after = Some(plan);
            describe(replan, &mut record);
        }
        Ok(PlanOutcome::NoFeasiblePlan { rejection, replan }) => {
            record.verdict = rejection.map_or("no_candidate", |r| r.name()).into();
            if let Some(r) = replan {
                describe(r, &mut record);
            }
        }
    }
    // Only a replan that asked the planner has a search of its own to report.
    if asked {
        record.search = planner.last_search();
    }
    record.sensed = known;
    Ok(record)
}

impl ReplanRecord {
    /// The record of a replan at the flight's present, before its answer is known; the
    /// latency runs from `detected_at` to now.
    fn unanswered(flight: &Flight, detected_at: Instant) -> Self {
        Self {
            u0: flight.u,
            u_bar: f64::NAN,
            before: flight.plan.clone(),
            after: None,
            moved: Vec::new(),
            action: Vec::new(),
            candidates_checked: 0,
            plan_level_knots: None,
            sensed: Vec::new(),
            verdict: String::new(),
            latency_us: detected_at.elapsed().as_secs_f64() * 1e6,
            agility_cost: None,
            search: None,
        }
    }
}

/// Checks the flown path against every obstacle and every dynamic limit, densely (four times
/// the replan check's sampling), within [`CLEARANCE_TOLERANCE`] and [`LIMITS_TOLERANCE`].
pub fn verify_flown(
    cfg: &ReplannerConfig,
    flown: &Trajectory,
    obstacles: &[Obstacle],
) -> Result<Outcome, SplineError> {
    let failure = first_failure_on(cfg, flown, obstacles)?;
    Ok(failure.map_or(Outcome::Success, |(reason, _)| Outcome::Failure(reason)))
}

/// [`verify_flown`]'s failure with the parameter u where the flown path first collides or, when
/// it never does, first breaks a limit.
fn first_failure_on(
    cfg: &ReplannerConfig,
    flown: &Trajectory,
    obstacles: &[Obstacle],
) -> Result<Option<(FailureReason, f64)>, SplineError> {
    let dense = 4 * cfg.samples_per_span;
    let tolerance = Tolerance {
        clearance: CLEARANCE_TOLERANCE,
        limits: LIMITS_TOLERANCE,
    };
    // Collisions first, over every obstacle of the forest (seen or not); the span prefilter of
    // `conflicts` keeps this cheap.
    let hits = conflicts(
        flown,
        0.0,
        obstacles,
        cfg.clearance() - CLEARANCE_TOLERANCE,
        dense,
    )?;
    if let Some(&(_, u)) = hits.first() {
        return Ok(Some((FailureReason::Collision, u)));
    }
    let violation = first_violation(
        flown,
        (0.0, 1.0),
        &[],
        &cfg.limits(),
        plan_yaw(flown)?,
        dense,
        tolerance,
    )?;
    Ok(violation.map(|(_, u)| (FailureReason::ConstraintViolation, u)))
}
