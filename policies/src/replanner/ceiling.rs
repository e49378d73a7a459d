//! The whole-forest ceiling (SPEC §13, docs/replanner.md "Whole-forest ceiling"): a planner
//! that is given every obstacle of the forest from the start, with no sensor
//! ([`knotfly_envs::replanner::Knowledge::WholeForest`]), and plans the whole crossing under the
//! preset's limits and clearance: every control point after u0 + δ is free. It shares the
//! horizon optimizer's problem and its search over the sides of the conflict groups
//! ([`search_sides`]), with a larger budget, and never sees a sensed relocator or its paths.

use super::horizon::{HorizonError, HorizonSettings, search_sides};
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::replanner::{PlanRequest, Planner};

/// The ceiling's budget per replan (a crossing needs one): L-BFGS iterations per solve and
/// solves (sides of the conflict groups tried).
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
        search_sides(request, 1.0, &self.settings, self.settings.solves).unwrap_or_default()
    }
}
