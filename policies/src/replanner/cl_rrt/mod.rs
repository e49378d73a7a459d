//! CL-RRT*, the thesis's comparison (§3.5.2, Table 3.1, Fig. 3.18; docs/replanner.md "CL-RRT*"):
//! the RRT* of Karaman and Frazzoli (2011, the thesis's [58]) grown with closed-loop prediction
//! (Kuwata et al., 2009) over the sensed obstacles, as a plan-level [`Planner`].
//!
//! * **Nodes** are reference points; an **edge** is the vehicle's closed-loop response to a
//!   reference moving between two of them at the cruise speed ([`closed_loop`], [`tree`]): the
//!   flat-output model under a saturated tracking law that keeps the speed band, the
//!   acceleration, the tilt and the jerk, each edge checked against the real limits and every
//!   sensed inflated obstacle between its states as well as at them.
//! * The **root** is the plan's state at u0 + δ/T (nothing before may change, (3.33)); samples
//!   are drawn uniformly in a box ahead of it in its velocity's frame, the sensed range plus
//!   [`REGION_ROOM_M`] long and as wide, and steered to at most `step_m` from their nearest node.
//! * **A branch is a trajectory** when, from its node, the law tracking the current plan itself
//!   converges onto it, clear of every obstacle and within every limit, after the last point
//!   where the current plan meets an inflated known obstacle and before the deadline,
//!   [`REJOIN_TIME_S`] after the later of that point and the search region's end (the rejoin). Reaching the sensed horizon's edge without rejoining is not taken: a plan keeps its
//!   duration, so past the horizon it must be the current plan, on time.
//! * **The plan** is the refined current plan with every control point whose support starts in
//!   [u0 + δ/T, deadline] fitted to that trajectory ([`fit`]); the plan-level check must accept
//!   it. The first branch whose plan passes ends the search (the thesis's *first feasible
//!   trajectory*); with `rewire_samples`, the tree grows and rewires to that many samples and the
//!   cheapest branch whose plan passes flies (cost: the closed-loop path's length).
//! * The budget is in samples, never wall time, and the samples come from the planner's own
//!   seeded generator, so a flight is deterministic.

pub mod closed_loop;
pub mod fit;
pub mod tree;

use closed_loop::{EdgeCheck, Reference, State, TrackingLaw, Until, propagate};
use knotfly_envs::bspline::{Point, SplineError, SplineEvaluator, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::horizon::{free_points, horizon_end, refine};
use knotfly_envs::replanner::planner::check_plan_level;
use knotfly_envs::replanner::{PlanRequest, PlanSearch, Planner};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;
use tree::{Growth, Tree};

/// Most samples one replan may draw.
pub const MAX_SAMPLES: usize = 100_000;
/// How far past the sensed horizon the search region reaches, metres.
pub const REGION_ROOM_M: f64 = 5.0;
/// How long the rejoin may take to converge after the later of the search region's end and the
/// current plan's last conflict, seconds.
pub const REJOIN_TIME_S: f64 = 1.5;
/// When the rejoin has converged onto the current plan: position (m), velocity (m/s) and
/// acceleration (m/s²) errors.
pub const REJOIN_TOLERANCE: [f64; 3] = [0.03, 0.1, 0.5];

/// How CL-RRT* searches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClRrtSettings {
    /// Samples one replan may draw before it gives up (1..=[`MAX_SAMPLES`]).
    pub samples: usize,
    /// Go on growing and rewiring to this many samples after the first feasible trajectory, and
    /// fly the cheapest (1..=[`MAX_SAMPLES`]; `None`: the first feasible flies). It is then the
    /// search's whole budget, found or not, in place of `samples`.
    pub rewire_samples: Option<usize>,
    /// The longest reference segment a sample is steered to, metres (η).
    pub step_m: f64,
    /// The tracking law's poles, rad/s.
    pub bandwidth: f64,
    /// The fraction the law tightens every limit by ([`TrackingLaw::new`]).
    pub law_margin: f64,
    /// Added to every obstacle's reach in the edges' check, metres: room for the fit.
    pub inflation_m: f64,
    /// The fit's jerk weight ([`fit::fit`]).
    pub jerk_weight: f64,
    /// Knot spans of the fitted interval longer than this are halved first (the curve
    /// unchanged), metres.
    pub fit_span_m: f64,
    /// The sample generator's seed (a flight reseeds it, [`ClRrt::reseed`]).
    pub seed: u64,
}

impl Default for ClRrtSettings {
    fn default() -> Self {
        Self {
            samples: 2000,
            rewire_samples: None,
            step_m: 3.0,
            bandwidth: 5.0,
            law_margin: 0.4,
            inflation_m: 0.08,
            jerk_weight: 1.0,
            fit_span_m: 0.5,
            seed: 0,
        }
    }
}

/// Settings CL-RRT* refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClRrtError {
    #[error("{field} = {value}: must be in 1..={max}")]
    Budget {
        field: &'static str,
        value: usize,
        max: usize,
    },
    #[error("{field} = {value}: must be finite and positive")]
    NotPositive { field: &'static str, value: f64 },
    #[error("law_margin = {0}: must be in [0, 0.5)")]
    Margin(f64),
}

impl ClRrtSettings {
    /// Checks every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ClRrtError> {
        let budgets = [
            ("samples", Some(self.samples)),
            ("rewire_samples", self.rewire_samples),
        ];
        for (field, value) in budgets {
            if let Some(value) = value
                && !(1..=MAX_SAMPLES).contains(&value)
            {
                return Err(ClRrtError::Budget {
                    field,
                    value,
                    max: MAX_SAMPLES,
                });
            }
        }
        let positive = [
            ("step_m", self.step_m),
            ("bandwidth", self.bandwidth),
            ("inflation_m", self.inflation_m),
            ("jerk_weight", self.jerk_weight),
            ("fit_span_m", self.fit_span_m),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ClRrtError::NotPositive { field, value });
            }
        }
        if !(self.law_margin.is_finite() && (0.0..0.5).contains(&self.law_margin)) {
            return Err(ClRrtError::Margin(self.law_margin));
        }
        Ok(())
    }
}

/// What one search grew, for a picture: the tree, and the closed-loop trajectory of the branch
/// that flew (empty when none did).
#[derive(Debug, Clone, PartialEq)]
pub struct Grown {
    pub tree: Tree,
    pub trajectory: Vec<State>,
    /// Where the first feasible trajectory was found, as (samples, trajectory).
    pub first_feasible: Option<(usize, Vec<State>)>,
}

/// CL-RRT* as a plan-level planner.
#[derive(Debug, Clone)]
pub struct ClRrt {
    settings: ClRrtSettings,
    rng: StdRng,
    last: Option<PlanSearch>,
    /// Keep every search's tree ([`ClRrt::grown`]); off by default.
    keep: bool,
    grown: Vec<Grown>,
}

impl Default for ClRrt {
    fn default() -> Self {
        Self::from_valid(ClRrtSettings::default())
    }
}

impl ClRrt {
    pub fn new(settings: ClRrtSettings) -> Result<Self, ClRrtError> {
        settings.validate()?;
        Ok(Self::from_valid(settings))
    }

    fn from_valid(settings: ClRrtSettings) -> Self {
        Self {
            settings,
            rng: StdRng::seed_from_u64(settings.seed),
            last: None,
            keep: false,
            grown: Vec::new(),
        }
    }

    pub fn settings(&self) -> &ClRrtSettings {
        &self.settings
    }

    /// Restarts the sample generator from `seed` (a flight's own, so that flights do not depend
    /// on each other or on the thread count).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = StdRng::seed_from_u64(seed);
    }

    /// Keeps every later search's tree and trajectories ([`ClRrt::grown`]).
    pub fn keeping_trees(mut self) -> Self {
        self.keep = true;
        self
    }

    /// The searches kept since [`ClRrt::keeping_trees`], in order.
    pub fn grown(&self) -> &[Grown] {
        &self.grown
    }

    fn search(&mut self, request: &PlanRequest<'_>) -> Result<Vec<Trajectory>, SplineError> {
        let started = Instant::now();
        let cfg = request.cfg;
        let limits = cfg.limits();
        let plan = request.plan;
        let duration = plan.duration();
        let earliest = request.earliest_change();
        let reach_m = cfg.sensor.range + REGION_ROOM_M;
        // Where the current plan last meets an inflated known obstacle: the rejoin must come
        // after it, and the deadline leaves room to converge past it.
        let clear_after_s =
            last_conflict_s(plan, earliest * duration, request.known, limits.clearance)?;
        let horizon_s = horizon_end(plan, request.u0, reach_m) * duration;
        let deadline_s = (horizon_s.max(clear_after_s) + REJOIN_TIME_S).min(duration);
        let deadline = deadline_s / duration;
        let base = refine(plan, (earliest, deadline), self.settings.fit_span_m)?;
        let free = free_points(&base.spline, earliest, deadline);
        let Some(&first_free) = free.first() else {
            return Ok(Vec::new());
        };
        // The root: the plan where the first free point's support starts, the first time the
        // fitted spline can leave it.
        let root_u = base.spline.knots()[first_free];
        let mut d = [Point::zeros(); 3];
        plan.state_at(root_u, &mut d)?;
        let root = State {
            t: root_u * duration,
            p: d[0],
            v: d[1],
            a: d[2],
            j: Point::zeros(),
        };
        let speed = root.v.norm();
        if speed < 1e-9 {
            return Ok(Vec::new());
        }
        // The search region: a box ahead of the root, along its velocity.
        let forward = root.v / speed;
        let left = Point::new(-forward.y, forward.x);
        let near_region: Vec<Obstacle> = request
            .known
            .iter()
            .filter(|o| (o.center - root.p).norm() <= 1.5 * reach_m + o.radius)
            .copied()
            .collect();
        let law = TrackingLaw::new(&limits, self.settings.bandwidth, self.settings.law_margin);
        let check = EdgeCheck::new(&limits, &near_region, self.settings.inflation_m);
        let growth = Growth {
            law: &law,
            check: &check,
            pace: (root.p, root.v, root.t),
            speeds: law.speeds(),
            deadline_s,
        };
        let mut tree = Tree::new(root);
        let budget = match self.settings.rewire_samples {
            Some(n) => n,
            None => self.settings.samples,
        };
        // RRT*'s radius: γ (ln n / n)^(1/2), γ above 2 (1 + 1/2)^(1/2) (area / π)^(1/2), capped
        // at the step.
        let area = reach_m * reach_m;
        let gamma = 2.0 * 1.5f64.sqrt() * (area / std::f64::consts::PI).sqrt() * 1.1;
        let mut solutions: Vec<usize> = Vec::new();
        let mut first_feasible: Option<(usize, f64, Vec<State>)> = None;
        let mut flown: Option<(Trajectory, Vec<State>)> = None;
        let mut best_rejected: Option<Trajectory> = None;
        let mut drawn = 0;
        while drawn < budget {
            drawn += 1;
            let sample = root.p
                + forward * (self.rng.random::<f64>() * reach_m)
                + left * ((self.rng.random::<f64>() - 0.5) * reach_m);
            let Some(nearest) = tree.nearest(sample) else {
                continue;
            };
            let from = tree.nodes[nearest].reference;
            let gap = sample - from;
            let point = if gap.norm() > self.settings.step_m {
                from + gap * (self.settings.step_m / gap.norm())
            } else {
                sample
            };
            let n = tree.nodes.len() as f64;
            let radius = (gamma * ((n + 1.0).ln() / (n + 1.0)).sqrt()).min(self.settings.step_m);
            let mut near = tree.near(point, radius);
            if !near.contains(&nearest) {
                near.push(nearest);
            }
            let Some(new) = tree.add_best(&growth, point, &near)? else {
                continue;
            };
            tree.rewire(&growth, new, &near)?;
            let Some(rejoin) = rejoin(&growth, plan, tree.nodes[new].state(), clear_after_s)?
            else {
                continue;
            };
            solutions.push(new);
            if self.settings.rewire_samples.is_some() && first_feasible.is_some() {
                continue;
            }
            let mut trajectory = tree.path_to(new);
            trajectory.pop();
            trajectory.extend_from_slice(&rejoin);
            match fitted_plan(
                request,
                &base,
                &free,
                &trajectory,
                self.settings.jerk_weight,
            )? {
                Fitted::Passes(candidate) => {
                    first_feasible = Some((
                        drawn,
                        started.elapsed().as_secs_f64() * 1e6,
                        trajectory.clone(),
                    ));
                    flown = Some((candidate, trajectory));
                    if self.settings.rewire_samples.is_none() {
                        break;
                    }
                }
                Fitted::Rejected(candidate) => {
                    best_rejected.get_or_insert(candidate);
                }
                Fitted::Singular => {}
            }
        }
        if self.settings.rewire_samples.is_some() && first_feasible.is_some() {
            // The cheapest branch whose plan passes, every branch's rejoin propagated again from
            // its node's state now (rewiring moves them).
            let mut ranked = Vec::new();
            for &node in &solutions {
                if let Some(rejoin) =
                    rejoin(&growth, plan, tree.nodes[node].state(), clear_after_s)?
                {
                    let length: f64 = rejoin.windows(2).map(|w| (w[1].p - w[0].p).norm()).sum();
                    ranked.push((tree.nodes[node].cost + length, node, rejoin));
                }
            }
            ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for (_, node, rejoin) in ranked {
                let mut trajectory = tree.path_to(node);
                trajectory.pop();
                trajectory.extend_from_slice(&rejoin);
                let fitted = fitted_plan(
                    request,
                    &base,
                    &free,
                    &trajectory,
                    self.settings.jerk_weight,
                )?;
                if let Fitted::Passes(candidate) = fitted {
                    flown = Some((candidate, trajectory));
                    break;
                }
            }
        }
        self.last = Some(PlanSearch {
            samples: drawn,
            nodes: tree.nodes.len(),
            first_feasible_samples: first_feasible.as_ref().map(|f| f.0),
            first_feasible_us: first_feasible.as_ref().map(|f| f.1),
        });
        let result = match &flown {
            Some((plan, _)) => vec![plan.clone()],
            None => best_rejected.into_iter().collect(),
        };
        if self.keep {
            self.grown.push(Grown {
                tree,
                trajectory: flown.map(|f| f.1).unwrap_or_default(),
                first_feasible: first_feasible.map(|f| (f.0, f.2)),
            });
        }
        Ok(result)
    }
}

impl Planner for ClRrt {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        self.last = None;
        self.search(request).unwrap_or_default()
    }

    fn last_search(&self) -> Option<PlanSearch> {
        self.last
    }
}

/// The rejoin from `state`: the law tracking `plan` itself until it converges
/// ([`REJOIN_TOLERANCE`]), which must happen after `clear_after_s`; the path, or `None`.
fn rejoin(
    growth: &Growth<'_>,
    plan: &Trajectory,
    state: &State,
    clear_after_s: f64,
) -> Result<Option<Vec<State>>, SplineError> {
    let mut reference = Reference::Plan(SplineEvaluator::new(&plan.spline), plan);
    let path = propagate(
        growth.law,
        growth.check,
        state,
        &mut reference,
        Until::Converged(REJOIN_TOLERANCE),
        growth.deadline_s,
    )?;
    Ok(match path {
        Ok(path) if path.end().t >= clear_after_s => Some(path.states),
        _ => None,
    })
}

/// A fitted plan and the plan-level check's word on it.
enum Fitted {
    Passes(Trajectory),
    Rejected(Trajectory),
    Singular,
}

fn fitted_plan(
    request: &PlanRequest<'_>,
    base: &Trajectory,
    free: &[usize],
    trajectory: &[State],
    jerk_weight: f64,
) -> Result<Fitted, SplineError> {
    let Some(candidate) = fit::fit(base, free, trajectory, jerk_weight)? else {
        return Ok(Fitted::Singular);
    };
    let check = check_plan_level(
        request.cfg,
        request.plan,
        &candidate,
        request.u0,
        request.known,
    )?;
    Ok(if check.is_ok() {
        Fitted::Passes(candidate)
    } else {
        Fitted::Rejected(candidate)
    })
}

/// The last time from `from_s` at which `plan`, sampled every step, is inside some obstacle's
/// disc grown by `clearance`; `from_s` when it never is.
fn last_conflict_s(
    plan: &Trajectory,
    from_s: f64,
    known: &[Obstacle],
    clearance: f64,
) -> Result<f64, SplineError> {
    let duration = plan.duration();
    let mut curve = SplineEvaluator::new(&plan.spline);
    let steps = ((duration - from_s) / closed_loop::STEP_S).ceil() as usize;
    let mut last = from_s;
    for s in 0..=steps {
        let t = (from_s + closed_loop::STEP_S * s as f64).min(duration);
        let p = curve.point(t / duration)?;
        let inside = known.iter().any(|o| {
            let reach = o.radius + clearance;
            (p - o.center).norm_squared() < reach * reach
        });
        if inside {
            last = t;
        }
    }
    Ok(last)
}
