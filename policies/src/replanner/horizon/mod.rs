//! Planners that optimise the whole sensed horizon (SPEC §13, docs/replanner.md "Horizon
//! optimizer"): [`Horizon`], in the manner of EGO-Planner and Fast-Planner, over the sensed
//! obstacles; and the machinery it shares with the whole-forest ceiling ([`super::ceiling`]): the
//! plan refined to short knot spans, the free control points, and a search over the sides of the
//! obstacle clusters ([`search_sides`]), each side solved by L-BFGS ([`lbfgs`]) on the penalty
//! problem of [`problem`] and judged by the exact plan-level check.

use knotfly_envs::bspline::{Point, SplineError, Trajectory};
use knotfly_envs::replanner::conflict::conflicts;
pub use knotfly_envs::replanner::horizon::{
    Bump, add_bumps, bumps_around, cluster_of, free_points, horizon_end, lbfgs, problem, refine,
};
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

/// Solves that still break a constraint are continued this many times, each with the penalty
/// weights multiplied by [`STIFFENING`].
const CONTINUATIONS: usize = 2;
const STIFFENING: f64 = 10.0;

/// The initial guess: the base plan's free points moved by every bump.
fn initial_guess(
    problem: &SplineProblem,
    base: &Trajectory,
    free: &[usize],
    bumps: &[Bump],
    speed: f64,
) -> Vec<f64> {
    let mut x = problem.variables();
    let mut points: Vec<Point> = x.chunks_exact(2).map(|c| Point::new(c[0], c[1])).collect();
    add_bumps(base, free, bumps, speed, &mut points);
    for (s, v) in points.iter().enumerate() {
        x[2 * s] = v.x;
        x[2 * s + 1] = v.y;
    }
    x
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
