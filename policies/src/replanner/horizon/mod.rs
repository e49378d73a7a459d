//! Planners that optimise the whole sensed horizon (SPEC §13, docs/replanner.md "Horizon
//! optimizer"): [`Horizon`], in the manner of EGO-Planner and Fast-Planner, over the sensed
//! obstacles; and the machinery it shares with the whole-forest ceiling ([`super::ceiling`]): the
//! plan refined to short knot spans, the free control points, and a search over the sides of the
//! obstacle clusters ([`search_sides`]), each side solved by L-BFGS ([`lbfgs`]) on the penalty
//! problem of [`problem`] and judged by the exact plan-level check.

pub mod lbfgs;
pub mod problem;

use knotfly_envs::bspline::{BSpline, Point, SplineError, SplineEvaluator, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::conflict::conflicts;
use knotfly_envs::replanner::decision::closest_parameter;
use knotfly_envs::replanner::planner::check_plan_level;
use knotfly_envs::replanner::{PlanRequest, Planner, ReplannerConfig};
use lbfgs::Objective;
use problem::{Penalties, SplineProblem};

/// Most L-BFGS iterations one solve may take.
pub const MAX_ITERATIONS: usize = 10_000;
/// Most solves (sides tried) one search may take.
pub const MAX_SOLVES: usize = 4096;

/// How a horizon search works: its budget and its problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HorizonSettings {
    /// L-BFGS iterations per solve (1..=[`MAX_ITERATIONS`]).
    pub iterations: usize,
    /// Solves per replan, each from one choice of sides of the conflict groups
    /// (1..=[`MAX_SOLVES`]).
    pub solves: usize,
    /// Knot spans of the free interval longer than this (metres of straight-line distance) are
    /// halved by knot insertion before the solve, which leaves the curve unchanged.
    pub max_span_m: f64,
    /// Cost samples per knot span.
    pub samples_per_span: usize,
    pub penalties: Penalties,
}

impl Default for HorizonSettings {
    fn default() -> Self {
        Self {
            iterations: 60,
            solves: 6,
            max_span_m: 1.0,
            samples_per_span: 6,
            penalties: Penalties::default(),
        }
    }
}

/// Settings a horizon search refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HorizonError {
    #[error("{field} = {value}: must be in 1..={max}")]
    Budget {
        field: &'static str,
        value: usize,
        max: usize,
    },
    #[error("{field} = {value}: must be finite and positive")]
    NotPositive { field: &'static str, value: f64 },
}

impl HorizonSettings {
    /// Checks every field; names the first bad one.
    pub fn validate(&self) -> Result<(), HorizonError> {
        let budgets = [
            ("iterations", self.iterations, MAX_ITERATIONS),
            ("solves", self.solves, MAX_SOLVES),
            ("samples_per_span", self.samples_per_span, 64),
        ];
        for (field, value, max) in budgets {
            if !(1..=max).contains(&value) {
                return Err(HorizonError::Budget { field, value, max });
            }
        }
        let positive = [
            ("max_span_m", self.max_span_m),
            ("penalties.collision", self.penalties.collision),
            ("penalties.feasibility", self.penalties.feasibility),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(HorizonError::NotPositive { field, value });
            }
        }
        let margins = [
            ("penalties.inflation_m", self.penalties.inflation_m),
            ("penalties.limit_margin", self.penalties.limit_margin),
        ];
        for (field, value) in margins {
            if !(value.is_finite() && (0.0..0.5).contains(&value)) {
                return Err(HorizonError::NotPositive { field, value });
            }
        }
        Ok(())
    }
}

/// The horizon optimizer: every control point whose support starts after u0 + δ and inside the
/// sensed horizon (the sensor's range along the plan) is free ([`free_points`]);
/// the sides of the conflict groups are searched ([`search_sides`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Horizon {
    settings: HorizonSettings,
}

impl Horizon {
    pub fn new(settings: HorizonSettings) -> Result<Self, HorizonError> {
        settings.validate()?;
        Ok(Self { settings })
    }

    pub fn settings(&self) -> &HorizonSettings {
        &self.settings
    }
}

impl Planner for Horizon {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        let horizon = horizon_end(request.plan, request.u0, request.cfg.sensor.range);
        let searched = search_sides(request, horizon, &self.settings, self.settings.solves);
        searched
            .ok()
            .flatten()
            .map(|s| s.plan)
            .into_iter()
            .collect()
    }
}

/// The normalised time at which the plan has flown `range` metres past u0 (1 when it ends
/// sooner), from a polyline of 200 steps to the plan's end.
pub fn horizon_end(plan: &Trajectory, u0: f64, range: f64) -> f64 {
    let mut curve = SplineEvaluator::new(&plan.spline);
    let steps = 200;
    let h = (1.0 - u0) / steps as f64;
    let Ok(mut previous) = curve.point(u0) else {
        return 1.0;
    };
    let mut flown = 0.0;
    for s in 1..=steps {
        let u = (u0 + h * s as f64).min(1.0);
        let Ok(point) = curve.point(u) else {
            return 1.0;
        };
        flown += (point - previous).norm();
        if flown >= range {
            return u;
        }
        previous = point;
    }
    1.0
}

/// `plan` with every knot span that overlaps [from, to] and is longer than `max_span_m` halved,
/// repeatedly: the same curve, with more control points there.
pub fn refine(
    plan: &Trajectory,
    (from, to): (f64, f64),
    max_span_m: f64,
) -> Result<Trajectory, SplineError> {
    let mut spline = plan.spline.clone();
    loop {
        let long = spline.spans().find(|&(_, a, b)| {
            b > from
                && a < to
                && matches!((spline.point(a), spline.point(b)), (Ok(pa), Ok(pb)) if (pb - pa).norm() > max_span_m)
        });
        let Some((_, a, b)) = long else { break };
        spline = spline.insert_knot(0.5 * (a + b))?;
    }
    Trajectory::new(spline, plan.duration())
}

/// The control points a plan-level replan may move: support starting in [`earliest`,
/// `horizon`], and never the last (the goal). A point whose support starts inside the horizon
/// reaches p + 1 knot spans past it, which gives a plan room to come back after passing an
/// obstacle sensed at the horizon's edge.
pub fn free_points(spline: &BSpline, earliest: f64, horizon: f64) -> Vec<usize> {
    let knots = spline.knots();
    (1..spline.len() - 1)
        .filter(|&i| knots[i] >= earliest && knots[i] <= horizon)
        .collect()
}

/// A lateral shift of the initial guess at one conflict group: the free points near the base
/// plan's closest parameter to the group move by `shift` along the plan's left normal there,
/// tapering to nothing over [`taper_m`] metres before and after.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bump {
    at: f64,
    normal: Point,
    shift: f64,
    /// Half the group's extent along the plan, metres.
    half_width: f64,
    /// The first obstacle of the cluster it passes.
    cluster: usize,
}

/// Solves that still break a constraint are continued this many times, each with the penalty
/// weights multiplied by [`STIFFENING`].
const CONTINUATIONS: usize = 2;
const STIFFENING: f64 = 10.0;

/// Length over which a [`Bump`] of `shift` metres tapers to nothing: that of a smooth lateral
/// step of `shift` at the cruise speed with about half the acceleration limit, 10 √|shift|
/// metres, and at least 4.
fn taper_m(shift: f64) -> f64 {
    (10.0 * shift.abs().sqrt()).max(4.0)
}
/// How far a bump clears a group's inflated discs, metres.
const BUMP_CLEARANCE_M: f64 = 0.2;

/// The two bumps (left, right) that carry the base plan past `group` of `obstacles`.
fn bumps_around(
    base: &Trajectory,
    obstacles: &[Obstacle],
    group: &[usize],
    reach_extra: f64,
    from: f64,
) -> Result<[Bump; 2], SplineError> {
    let centre = group.iter().map(|&i| obstacles[i].center).sum::<Point>() / group.len() as f64;
    let at = closest_parameter(&base.spline, centre, from)?;
    let mut state = [Point::zeros(); 2];
    base.state_at(at, &mut state)?;
    let tangent = state[1]
        .try_normalize(0.0)
        .unwrap_or_else(|| Point::new(1.0, 0.0));
    let normal = Point::new(-tangent.y, tangent.x);
    let (mut left, mut right, mut half_width) = (0.0f64, 0.0f64, 0.0f64);
    for &i in group {
        let o = obstacles[i];
        let rel = o.center - state[0];
        let reach = o.radius + reach_extra + BUMP_CLEARANCE_M;
        left = left.max(rel.dot(&normal) + reach);
        right = right.min(rel.dot(&normal) - reach);
        half_width = half_width.max(rel.dot(&tangent).abs() + reach);
    }
    let bump = |shift| Bump {
        at,
        normal,
        shift,
        half_width,
        cluster: group[0],
    };
    Ok([bump(left), bump(right)])
}

/// The initial guess: the base plan's free points moved by every bump.
fn initial_guess(
    problem: &SplineProblem,
    base: &Trajectory,
    free: &[usize],
    bumps: &[Bump],
    speed: f64,
) -> Vec<f64> {
    let mut x = problem.variables();
    let metres_per_u = speed * base.duration();
    // The ramp before a bump ends at the first free point: no step where the free points start.
    let first = free
        .first()
        .and_then(|&i| base.spline.greville(i).ok())
        .unwrap_or(0.0);
    for (s, &i) in free.iter().enumerate() {
        let Ok(g) = base.spline.greville(i) else {
            continue;
        };
        for b in bumps {
            let along = ((g - b.at) * metres_per_u).abs();
            let room = ((b.at - first) * metres_per_u - b.half_width).max(1.0);
            let taper = match g < b.at {
                true => taper_m(b.shift).min(room),
                false => taper_m(b.shift),
            };
            let w = (1.0 - (along - b.half_width).max(0.0) / taper).max(0.0);
            x[2 * s] += b.normal.x * b.shift * w;
            x[2 * s + 1] += b.normal.y * b.shift * w;
        }
    }
    x
}

/// The cluster of obstacle `first` among `obstacles`: every obstacle linked to it by a chain of
/// obstacles whose discs, each grown by `reach`, overlap: no vehicle passes between two linked
/// obstacles, so a plan passes a whole cluster on one side.
pub fn cluster_of(obstacles: &[Obstacle], first: usize, reach: f64) -> Vec<usize> {
    let mut cluster = vec![first];
    let mut next = 0;
    while next < cluster.len() {
        let o = obstacles[cluster[next]];
        next += 1;
        for (j, other) in obstacles.iter().enumerate() {
            let linked = (other.center - o.center).norm() < o.radius + other.radius + 2.0 * reach;
            if linked && !cluster.contains(&j) {
                cluster.push(j);
            }
        }
    }
    cluster
}

/// A choice of sides waiting to be solved.
struct Node {
    depth: usize,
    /// The penalty cost of its initial guess.
    guess: f64,
    order: usize,
    bumps: Vec<Bump>,
}

impl Node {
    /// The search's order: deeper first, then the cheaper guess, then the first pushed.
    fn before(&self, other: &Node) -> std::cmp::Ordering {
        other
            .depth
            .cmp(&self.depth)
            .then(self.guess.total_cmp(&other.guess))
            .then(self.order.cmp(&other.order))
    }
}

/// What [`search_sides`] found: the first plan that passed the plan-level check, or, where none
/// did, the solved plan of least cost (so that the replan reports why).
#[derive(Debug, Clone, PartialEq)]
pub struct Searched {
    pub plan: Trajectory,
    /// Whether `plan` passed the plan-level check of the request.
    pub feasible: bool,
}

/// Searches the sides of the obstacle clusters ([`cluster_of`]) for a feasible plan, for at most
/// `solves` solves, each L-BFGS from an initial guess that passes every cluster chosen so far on
/// its side. The first solve starts from the plan itself; a solved plan that still enters an
/// inflated disc branches on the cluster of the first obstacle it enters, once per branch: one
/// child passes it on the left, one on the right. The search goes depth first, the child whose
/// initial guess costs less first; the first plan that passes the plan-level
/// check ends it. `None` when no control point is free.
///
/// The free points are those of [`free_points`] up to normalised time `horizon` on the request's
/// plan refined by [`refine`]; every known obstacle near them counts.
pub fn search_sides(
    request: &PlanRequest<'_>,
    horizon: f64,
    settings: &HorizonSettings,
    solves: usize,
) -> Result<Option<Searched>, SplineError> {
    let cfg: &ReplannerConfig = request.cfg;
    let limits = cfg.limits();
    let earliest = request.earliest_change();
    let base = refine(request.plan, (earliest, horizon), settings.max_span_m)?;
    let free = free_points(&base.spline, earliest, horizon);
    if free.is_empty() {
        return Ok(None);
    }
    let mut problem = SplineProblem::new(
        &base,
        free.clone(),
        request.known.to_vec(),
        &limits,
        settings.penalties,
        settings.samples_per_span,
    )?;
    let reach = limits.clearance + settings.penalties.inflation_m;
    // Depth first: the deepest node (the most groups given a side), then the one whose initial
    // guess costs least, then the first pushed.
    let mut frontier = vec![Node {
        depth: 0,
        guess: 0.0,
        order: 0,
        bumps: Vec::new(),
    }];
    let mut pushed = 1;
    let mut best: Option<(f64, Trajectory)> = None;
    let mut scratch = vec![0.0; 2 * free.len()];
    for _ in 0..solves {
        let Some(next) = (0..frontier.len()).min_by(|&a, &b| frontier[a].before(&frontier[b]))
        else {
            break;
        };
        let bumps = frontier.swap_remove(next).bumps;
        let mut solver = problem.clone();
        let x0 = initial_guess(&solver, &base, &free, &bumps, cfg.v_cruise);
        let minimum = lbfgs::minimize(&mut solver, x0, settings.iterations, 1e-9);
        let mut plan = solver.plan(&minimum.x)?;
        let passes = |plan: &Trajectory| -> Result<bool, SplineError> {
            Ok(check_plan_level(cfg, request.plan, plan, request.u0, request.known)?.is_ok())
        };
        let mut feasible = passes(&plan)?;
        // A penalty method's solution may break a constraint by a little: stiffen and go on.
        let mut x = minimum.x.clone();
        for _ in 0..CONTINUATIONS {
            if feasible {
                break;
            }
            solver.stiffen(STIFFENING);
            x = lbfgs::minimize(&mut solver, x, settings.iterations, 1e-9).x;
            plan = solver.plan(&x)?;
            feasible = passes(&plan)?;
        }
        if feasible {
            return Ok(Some(Searched {
                plan,
                feasible: true,
            }));
        }
        // Branch on the cluster of the first obstacle the solved plan still enters (with the
        // inflation).
        let hits = conflicts(&plan, earliest, request.known, reach, cfg.samples_per_span)?;
        let group = match hits.first() {
            Some(&(first, _)) => cluster_of(request.known, first, reach),
            None => Vec::new(),
        };
        // A cluster already given a side is not branched on again.
        let sided = bumps.iter().any(|b| group.contains(&b.cluster));
        if !group.is_empty() && !sided {
            for side in bumps_around(&base, request.known, &group, reach, earliest)? {
                let mut child = bumps.clone();
                child.push(side);
                let guess = initial_guess(&problem, &base, &free, &child, cfg.v_cruise);
                frontier.push(Node {
                    depth: child.len(),
                    guess: problem.value_and_gradient(&guess, &mut scratch),
                    order: pushed,
                    bumps: child,
                });
                pushed += 1;
            }
        }
        if best.as_ref().is_none_or(|(v, _)| minimum.value < *v) {
            best = Some((minimum.value, plan));
        }
    }
    Ok(best.map(|(_, plan)| Searched {
        plan,
        feasible: false,
    }))
}
