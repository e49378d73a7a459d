//! The whole-forest ceiling (SPEC §13, docs/replanner.md "Whole-forest ceiling"): a planner
//! that is given every obstacle of the forest from the start, with no sensor
//! ([`knotfly_envs::replanner::Knowledge::WholeForest`]), and plans the whole crossing under the
//! preset's limits and clearance. It shares the horizon optimizer's problem and its search over
//! the sides of the obstacle clusters ([`search_sides`]), and never sees a sensed relocator or
//! its paths. Two searches, the second only where the first finds nothing:
//!
//! 1. **whole**: every control point after u0 + δ free, every obstacle at once;
//! 2. **staged**: the plan repaired cluster by cluster along the crossing. Each stage frees every
//!    control point from u0 + δ to [`STAGE_REACH_M`] past the first conflict left, against the
//!    obstacles before that point, and keeps the first plan that clears them; the next stage
//!    starts from it.

use super::horizon::{HorizonError, HorizonSettings, Searched, horizon_end, search_sides};
use knotfly_envs::bspline::{SplineError, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::conflict::conflicts;
use knotfly_envs::replanner::planner::check_plan_level;
use knotfly_envs::replanner::{PlanRequest, Planner};

/// How far past the first conflict left a stage of the staged search plans, metres.
pub const STAGE_REACH_M: f64 = 10.0;
/// Most stages of one staged search.
const MAX_STAGES: usize = 32;

/// The ceiling's budget per replan (a crossing needs one): L-BFGS iterations per solve and
/// solves (sides of the clusters tried) per search, or per stage of the staged search.
pub fn default_settings() -> HorizonSettings {
    HorizonSettings {
        iterations: 200,
        solves: 48,
        ..HorizonSettings::default()
    }
}

/// The whole-forest ceiling.
#[derive(Debug, Clone, Copy)]
pub struct Ceiling {
    settings: HorizonSettings,
}

impl Ceiling {
    pub fn new(settings: HorizonSettings) -> Result<Self, HorizonError> {
        settings.validate()?;
        Ok(Self { settings })
    }

    pub fn settings(&self) -> &HorizonSettings {
        &self.settings
    }

    /// Whether `plan` passes the plan-level check of `request`.
    fn passes(request: &PlanRequest<'_>, plan: &Trajectory) -> Result<bool, SplineError> {
        let check = check_plan_level(request.cfg, request.plan, plan, request.u0, request.known)?;
        Ok(check.is_ok())
    }

    /// The staged search: a feasible plan, or `None`.
    fn staged(&self, request: &PlanRequest<'_>) -> Result<Option<Trajectory>, SplineError> {
        let cfg = request.cfg;
        let earliest = request.earliest_change();
        let (start, goal) = match request.plan.spline.control_points() {
            [first, .., last] => (*first, *last),
            _ => return Ok(None),
        };
        let along = (goal - start).try_normalize(0.0).unwrap_or_default();
        let mut plan = request.plan.clone();
        for _ in 0..MAX_STAGES {
            let hits = conflicts(
                &plan,
                earliest,
                request.known,
                cfg.clearance(),
                cfg.samples_per_span,
            )?;
            let Some(&(_, contact)) = hits.first() else {
                return Ok(Self::passes(request, &plan)?.then_some(plan));
            };
            let reach = horizon_end(&plan, contact, STAGE_REACH_M);
            let end = plan.spline.point(reach)?;
            // The obstacles before the stage's end (along the crossing), and a margin.
            let before: Vec<Obstacle> = request
                .known
                .iter()
                .filter(|o| (o.center - start).dot(&along) <= (end - start).dot(&along) + 2.0)
                .copied()
                .collect();
            let stage = PlanRequest {
                plan: &plan,
                known: &before,
                group: &[],
                ..*request
            };
            match search_sides(&stage, reach, &self.settings, self.settings.solves)? {
                Some(Searched {
                    plan: next,
                    feasible: true,
                }) => plan = next,
                _ => return Ok(None),
            }
        }
        Ok(None)
    }
}

impl Default for Ceiling {
    fn default() -> Self {
        Self {
            settings: default_settings(),
        }
    }
}

impl Planner for Ceiling {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        let whole = search_sides(request, 1.0, &self.settings, self.settings.solves);
        let whole = whole.ok().flatten();
        if let Some(Searched {
            plan,
            feasible: true,
        }) = whole
        {
            return vec![plan];
        }
        match self.staged(request) {
            Ok(Some(plan)) => vec![plan],
            _ => whole.map(|s| s.plan).into_iter().collect(),
        }
    }
}
