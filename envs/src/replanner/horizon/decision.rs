//! The learned horizon decision (SPEC §13, docs/replanner.md "The horizon decision"): one
//! decision that may change the plan across the whole sensed horizon, so that it can pass left
//! or right of a whole cluster. The policy chooses the sides of the clusters; a short L-BFGS
//! solve of the horizon optimizer's penalty problem gives the plan its shape.
//!
//! * **Knots.** One knot is inserted per conflict group that the remaining plan meets within the
//!   sensed horizon (at the plan's closest point to the group's mean centre, as the knot
//!   decision's ū), then every knot span of [u0 + δ/T, horizon] longer than
//!   [`MAX_SPAN_M`] is halved ([`super::refine`]). Neither changes the curve.
//! * **Free points.** Every control point whose support starts in [u0 + δ/T, horizon]
//!   ([`super::free_points`]): the safety rule (3.33) holds by construction.
//! * **Sides.** The first cluster the plan still enters gets a [`super::Bump`] on one of its two
//!   sides, then the first cluster the bumped plan still enters, up to [`MAX_CLUSTERS`] times.
//! * **Action.** [`ACTION_DIM`] numbers in [−1, 1], one per cluster in that order: below
//!   [`FLIP_BELOW`] the cluster is passed on the side of larger shift, otherwise on the side of
//!   smaller shift. The zero action is the **origin**, greedy sides.
//! * **Plan** ([`HorizonDecision::decide`]): the sides' plan when the exact check accepts it;
//!   otherwise that plan polished by [`POLISH_ITERATIONS`] L-BFGS iterations on the horizon
//!   optimizer's penalty problem ([`super::problem`]), continued up to [`CONTINUATIONS`] times
//!   with the penalties stiffened, until the check accepts it.
//! * **Observation** ([`HorizonDecision::observe`], [`observation_dim`]): the state, the plan and
//!   the origin at the stations, the origin's clusters with both their sides, and the known
//!   obstacles ahead.

use super::lbfgs;
use super::problem::{Penalties, SplineProblem};
use super::{Bump, add_bumps, bumps_around, cluster_of, free_points, horizon_end, refine};
use crate::bspline::{Point, SplineError, Trajectory};
use crate::forest::Obstacle;
use crate::replanner::conflict::conflicts;
use crate::replanner::decision::{VehicleFrame, closest_parameter};
use crate::replanner::planner::check_plan_level;
use crate::replanner::{Evaluation, PlanRequest, ReplannerConfig};

/// Stations evenly spaced over the sensor's range ahead, at which the observation gives the
/// plan and the origin.
pub const STATIONS: usize = 8;
/// Known obstacles ahead in the observation (padded and masked), nearest along the plan first.
pub const OBSTACLE_SLOTS: usize = 16;
/// Lateral distances in the observation are divided by this, metres.
pub const LATERAL_SCALE_M: f64 = 4.0;
/// Obstacles farther to either side than this are left out of the observation, metres.
pub const LATERAL_REACH_M: f64 = 8.0;
/// Clusters a decision gives a side, at most.
pub const MAX_CLUSTERS: usize = 4;
/// The action's length: one side per cluster.
pub const ACTION_DIM: usize = MAX_CLUSTERS;
/// An action component below this passes its cluster on the side of larger shift. Below zero,
/// so that the zero action is the origin, and 1.5 σ of the replanner's initial exploration
/// (σ = e⁻²) below it: a policy starting near the zero action tries the other side of a cluster
/// now and then (7 % of the time) rather than at every other decision.
pub const FLIP_BELOW: f32 = -0.2;
/// L-BFGS iterations of one polish (`horizon_sides` in `knotfly-experiments`: 10 / 30 / 60
/// iterations after greedy sides fly 91.5 / 96.5 / 97.5 % of 200 `default` crossings, at 330 /
/// 340 / 430 µs per replan).
pub const POLISH_ITERATIONS: usize = 60;
/// Polishes that still break a constraint are continued this many times, each with the
/// penalty weights multiplied by [`STIFFENING`] (as the horizon optimizer does).
pub const CONTINUATIONS: usize = 2;
pub const STIFFENING: f64 = 10.0;
/// Cost samples per knot span of the polish's penalty problem.
const POLISH_SAMPLES_PER_SPAN: usize = 6;
/// Knot spans of the free interval longer than this are halved, metres (the horizon
/// optimizer's `max_span_m`).
pub const MAX_SPAN_M: f64 = 1.0;
/// The origin's bumps clear each cluster's discs inflated by this beyond the clearance, metres
/// (the horizon optimizer's inflation).
pub const ORIGIN_INFLATION_M: f64 = 0.08;

/// Slots before the stations: speed, then the acceleration in the vehicle frame.
const HEAD: usize = 3;
/// Numbers per cluster of the origin in the observation.
const CLUSTER_SLOT: usize = 5;

/// The observation's length.
pub fn observation_dim() -> usize {
    HEAD + 2 * STATIONS + CLUSTER_SLOT * MAX_CLUSTERS + 4 * OBSTACLE_SLOTS
}

/// Why a horizon decision could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HorizonDecisionError {
    #[error("no control point may move inside the sensed horizon")]
    NothingFree,
    #[error(transparent)]
    Spline(#[from] SplineError),
}

/// One horizon decision, ready to turn actions into plans and check them.
#[derive(Debug, Clone)]
pub struct HorizonDecision {
    /// The current plan.
    pub before: Trajectory,
    /// The current plan with the decision's knots inserted: the same curve.
    pub base: Trajectory,
    pub u0: f64,
    /// u0 + δ/T: nothing before it changes.
    pub earliest: f64,
    /// The normalised time at which the plan has flown the sensor's range past u0.
    pub horizon: f64,
    /// Indices (in `base`) of the control points that may move.
    pub free: Vec<usize>,
    pub frame: VehicleFrame,
    /// p′ and p″ at u0 (world, per second).
    pub velocity: Point,
    pub acceleration: Point,
    /// Each free point's Greville abscissa's distance ahead of the vehicle, metres.
    ahead: Vec<f64>,
    /// The origin's displacement of each free point (world).
    pub origin: Vec<Point>,
    /// The origin's clusters in the order it gave them sides: each cluster's bumps, the side of
    /// smaller shift first.
    pub clusters: Vec<[Bump; 2]>,
    /// The known obstacles.
    known: Vec<Obstacle>,
    cfg: ReplannerConfig,
}

impl HorizonDecision {
    /// Sets up the decision for `request` (module docs).
    pub fn new(request: &PlanRequest<'_>) -> Result<Self, HorizonDecisionError> {
        let cfg = request.cfg;
        let (plan, u0, known) = (request.plan, request.u0, request.known);
        let earliest = request.earliest_change();
        let horizon = horizon_end(plan, u0, cfg.sensor.range);
        let reach = cfg.clearance() + ORIGIN_INFLATION_M;
        // One knot per conflict group met inside the horizon.
        let mut spline = plan.spline.clone();
        let mut grouped: Vec<usize> = Vec::new();
        for (first, at) in conflicts(plan, earliest, known, cfg.clearance(), cfg.samples_per_span)?
        {
            if at > horizon || grouped.contains(&first) {
                continue;
            }
            let group = cluster_of(known, first, reach);
            let centre = group.iter().map(|&i| known[i].center).sum::<Point>() / group.len() as f64;
            let u_bar = closest_parameter(&plan.spline, centre, earliest)?;
            grouped.extend(group);
            if u_bar > earliest && u_bar < 1.0 && !spline.knots().contains(&u_bar) {
                spline = spline.insert_knot(u_bar)?;
            }
        }
        let base = refine(
            &Trajectory::new(spline, plan.duration())?,
            (earliest, horizon),
            MAX_SPAN_M,
        )?;
        let free = free_points(&base.spline, earliest, horizon);
        if free.is_empty() {
            return Err(HorizonDecisionError::NothingFree);
        }
        let mut state = [Point::zeros(); 3];
        base.state_at(u0, &mut state)?;
        let (velocity, acceleration) = (state[1], state[2]);
        let forward = velocity
            .try_normalize(0.0)
            .unwrap_or_else(|| Point::new(1.0, 0.0));
        let frame = VehicleFrame {
            origin: state[0],
            forward,
        };
        let metres_per_u = velocity.norm() * base.duration();
        let ahead = free
            .iter()
            .map(|&i| Ok((base.spline.greville(i)? - u0) * metres_per_u))
            .collect::<Result<Vec<f64>, SplineError>>()?;
        let mut decision = Self {
            before: plan.clone(),
            base,
            u0,
            earliest,
            horizon,
            free,
            frame,
            velocity,
            acceleration,
            ahead,
            origin: Vec::new(),
            clusters: Vec::new(),
            known: known.to_vec(),
            cfg: cfg.clone(),
        };
        (decision.origin, decision.clusters) = decision.sides(&[false; MAX_CLUSTERS])?;
        Ok(decision)
    }

    /// The sides (module docs): bumps added one cluster at a time while the plan still enters a
    /// cluster not yet given a side, the k-th on its side of larger shift where `flips[k]`, of
    /// smaller shift otherwise. The free points' displacements, and each cluster's two bumps (the
    /// smaller shift first).
    fn sides(&self, flips: &[bool]) -> Result<(Vec<Point>, Vec<[Bump; 2]>), SplineError> {
        let reach = self.cfg.clearance() + ORIGIN_INFLATION_M;
        let mut bumps: Vec<Bump> = Vec::new();
        let mut clusters = Vec::new();
        let mut moved = vec![Point::zeros(); self.free.len()];
        for &flip in flips.iter().take(MAX_CLUSTERS) {
            let plan = self.displaced(&moved)?;
            let hits = conflicts(
                &plan,
                self.earliest,
                &self.known,
                reach,
                self.cfg.samples_per_span,
            )?;
            let Some(&(first, _)) = hits.iter().find(|&&(_, u)| u <= self.horizon) else {
                break;
            };
            let cluster = cluster_of(&self.known, first, reach);
            if bumps.iter().any(|b| cluster.contains(&b.cluster)) {
                break;
            }
            let [left, right] =
                bumps_around(&self.base, &self.known, &cluster, reach, self.earliest)?;
            let pair = match left.shift.abs() <= right.shift.abs() {
                true => [left, right],
                false => [right, left],
            };
            bumps.push(pair[usize::from(flip)]);
            clusters.push(pair);
            moved.fill(Point::zeros());
            add_bumps(
                &self.base,
                &self.free,
                &bumps,
                self.cfg.v_cruise,
                &mut moved,
            );
        }
        Ok((moved, clusters))
    }

    /// `base` with each free point moved by `moved`.
    fn displaced(&self, moved: &[Point]) -> Result<Trajectory, SplineError> {
        let mut spline = self.base.spline.clone();
        for (&i, &v) in self.free.iter().zip(moved) {
            spline.relocate(i, v)?;
        }
        Trajectory::new(spline, self.base.duration())
    }

    /// The known obstacles the decision was set up with.
    pub fn known(&self) -> &[Obstacle] {
        &self.known
    }

    /// The stations' distances ahead, metres.
    pub fn station(&self, j: usize) -> f64 {
        self.cfg.sensor.range * (j + 1) as f64 / STATIONS as f64
    }

    /// Which clusters `action` passes on their side of larger shift (module docs); a missing or
    /// non-finite component flips nothing.
    pub fn flips(action: &[f32]) -> [bool; MAX_CLUSTERS] {
        std::array::from_fn(|k| action.get(k).is_some_and(|&a| a < FLIP_BELOW))
    }

    /// The sides' plan of `action` (length [`ACTION_DIM`]), before any polish: the zero action
    /// gives the origin.
    pub fn plan(&self, action: &[f32]) -> Result<Trajectory, SplineError> {
        let flips = Self::flips(action);
        if !flips.contains(&true) {
            return self.displaced(&self.origin);
        }
        self.displaced(&self.sides(&flips)?.0)
    }

    /// The plan `action` flies (module docs): its sides' plan where the exact check accepts it,
    /// else the first polish of it that the check accepts, else the last polish; with its
    /// evaluation.
    pub fn decide(&self, action: &[f32]) -> Result<(Trajectory, Evaluation), SplineError> {
        self.decide_knowing(action, false)
    }

    /// [`HorizonDecision::decide`] when `origin_rejected` says whether the exact check has
    /// already rejected the origin: an action that keeps every origin side then goes straight
    /// to the polish, without checking the origin again.
    pub fn decide_knowing(
        &self,
        action: &[f32],
        origin_rejected: bool,
    ) -> Result<(Trajectory, Evaluation), SplineError> {
        let plan = self.plan(action)?;
        if origin_rejected && !Self::flips(action).contains(&true) {
            return self.polish(&plan);
        }
        let evaluation = self.evaluate(&plan)?;
        if evaluation.is_feasible() {
            return Ok((plan, evaluation));
        }
        self.polish(&plan)
    }

    /// `plan` (with the decision's knots) polished (module docs), with its evaluation.
    pub fn polish(&self, plan: &Trajectory) -> Result<(Trajectory, Evaluation), SplineError> {
        self.polish_for(plan, POLISH_ITERATIONS)
    }

    /// [`HorizonDecision::polish`] with `iterations` L-BFGS iterations per round.
    pub fn polish_for(
        &self,
        plan: &Trajectory,
        iterations: usize,
    ) -> Result<(Trajectory, Evaluation), SplineError> {
        let mut problem = SplineProblem::new(
            &self.base,
            self.free.clone(),
            self.known.clone(),
            &self.cfg.limits(),
            Penalties::default(),
            POLISH_SAMPLES_PER_SPAN,
        )?;
        let points = plan.spline.control_points();
        let mut x: Vec<f64> = self
            .free
            .iter()
            .flat_map(|&i| [points[i].x, points[i].y])
            .collect();
        x = lbfgs::minimize(&mut problem, x, iterations, 1e-9).x;
        let mut plan = problem.plan(&x)?;
        let mut evaluation = self.evaluate(&plan)?;
        for _ in 0..CONTINUATIONS {
            if evaluation.is_feasible() {
                break;
            }
            problem.stiffen(STIFFENING);
            x = lbfgs::minimize(&mut problem, x, iterations, 1e-9).x;
            plan = problem.plan(&x)?;
            evaluation = self.evaluate(&plan)?;
        }
        Ok((plan, evaluation))
    }

    /// The exact plan-level check of `plan` ([`check_plan_level`]): accepted or not, the
    /// evaluation (agility cost over the changed points' supports, margins, excess).
    pub fn evaluate(&self, plan: &Trajectory) -> Result<Evaluation, SplineError> {
        Ok(
            match check_plan_level(&self.cfg, &self.before, plan, self.u0, &self.known)? {
                Ok(e) | Err((_, e)) => e,
            },
        )
    }

    /// Writes the observation into `out` (length [`observation_dim`]), in the vehicle frame:
    ///
    /// | slots | content | scale |
    /// |---|---|---|
    /// | 0 | speed | / v_max |
    /// | 1–2 | acceleration | / a_max |
    /// | 3 + 2j, 4 + 2j | per station j: the plan's lateral position there, the origin's lateral offset there | / [`LATERAL_SCALE_M`] |
    /// | then 5 per cluster | the origin's clusters in order: distance ahead of the bumps' centre, the lateral shift of its side of smaller shift, of its other side, its half width along the plan, mask (1 = present) | / range, / [`LATERAL_SCALE_M`] |
    /// | then 4 per slot | known obstacles ahead (x ≥ −1 m, \|y\| ≤ [`LATERAL_REACH_M`]), nearest along x first: x, y, radius + clearance, mask (1 = present) | / range, / [`LATERAL_SCALE_M`], / 1 m |
    pub fn observe(&self, out: &mut [f32]) -> Result<(), SplineError> {
        out.fill(0.0);
        let f = &self.frame;
        let acc = f.vector_to_local(self.acceleration);
        out[0] = (self.velocity.norm() / self.cfg.v_max) as f32;
        out[1] = (acc.x / self.cfg.a_max) as f32;
        out[2] = (acc.y / self.cfg.a_max) as f32;
        let metres_per_u = self.velocity.norm() * self.base.duration();
        let origin: Vec<f64> = self.origin.iter().map(|o| o.dot(&f.left())).collect();
        for j in 0..STATIONS {
            let s = self.station(j);
            let u = (self.u0 + s / metres_per_u.max(1e-9)).min(1.0);
            let lateral = f.to_local(self.base.spline.point(u)?).y;
            // The origin's lateral offset at the station: that of the free point nearest it.
            let nearest = (0..self.ahead.len()).min_by(|&a, &b| {
                (self.ahead[a] - s)
                    .abs()
                    .total_cmp(&(self.ahead[b] - s).abs())
            });
            let offset = nearest.map_or(0.0, |k| origin[k]);
            out[HEAD + 2 * j] = (lateral / LATERAL_SCALE_M) as f32;
            out[HEAD + 2 * j + 1] = (offset / LATERAL_SCALE_M) as f32;
        }
        let range = self.cfg.sensor.range;
        let clusters =
            &mut out[HEAD + 2 * STATIONS..HEAD + 2 * STATIONS + CLUSTER_SLOT * MAX_CLUSTERS];
        for (pair, slot) in self
            .clusters
            .iter()
            .zip(clusters.chunks_exact_mut(CLUSTER_SLOT))
        {
            let lateral = |b: &Bump| b.shift * b.normal.dot(&f.left()) / LATERAL_SCALE_M;
            slot[0] = ((pair[0].at - self.u0) * metres_per_u / range) as f32;
            slot[1] = lateral(&pair[0]) as f32;
            slot[2] = lateral(&pair[1]) as f32;
            slot[3] = (pair[0].half_width / LATERAL_SCALE_M) as f32;
            slot[4] = 1.0;
        }
        let mut ahead: Vec<(Point, f64)> = self
            .known
            .iter()
            .map(|o| (f.to_local(o.center), o.radius))
            .filter(|(c, _)| c.x >= -1.0 && c.x <= range + 1.0 && c.y.abs() <= LATERAL_REACH_M)
            .collect();
        ahead.sort_by(|a, b| a.0.x.total_cmp(&b.0.x));
        let slots = &mut out[HEAD + 2 * STATIONS + CLUSTER_SLOT * MAX_CLUSTERS..];
        for ((c, r), slot) in ahead.iter().zip(slots.chunks_exact_mut(4)) {
            slot[0] = (c.x / range) as f32;
            slot[1] = (c.y / LATERAL_SCALE_M) as f32;
            slot[2] = (r + self.cfg.clearance()) as f32;
            slot[3] = 1.0;
        }
        Ok(())
    }
}
