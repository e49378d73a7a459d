//! Monte-Carlo evaluation of a replanning policy: N forest flights in parallel (rayon), flight i
//! on the forest drawn from seed (run seed, i) and with a policy seeded the same way, so the
//! results do not depend on the thread count.

use knotfly_envs::bspline::SplineError;
use knotfly_envs::forest::Forest;
use knotfly_envs::replanner::{FlightReport, ReplannerConfig, fly};
use knotfly_envs::seeding::derive;
use knotfly_policies::{Heuristic, Oracle, OracleConfig};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;

use crate::cli::ReplannerPolicy;

/// One evaluated flight.
#[derive(Debug, Clone)]
pub struct EvaluatedFlight {
    pub episode: u64,
    pub forest: Forest,
    pub report: FlightReport,
}

/// The forest of episode `episode` of run `seed`.
pub fn episode_forest(cfg: &ReplannerConfig, seed: u64, episode: u64) -> Forest {
    let mut rng = StdRng::seed_from_u64(derive(seed, episode));
    cfg.sample_forest(&mut rng)
}

/// Flies `episodes` forests with `policy`.
pub fn evaluate_replanner(
    cfg: &ReplannerConfig,
    policy: ReplannerPolicy,
    episodes: u64,
    seed: u64,
) -> Result<Vec<EvaluatedFlight>, SplineError> {
    (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let forest = episode_forest(cfg, seed, episode);
            let report = match policy {
                ReplannerPolicy::Heuristic => fly(cfg, &forest, &mut Heuristic),
                ReplannerPolicy::Oracle => {
                    let mut oracle = Oracle::new(OracleConfig {
                        seed: derive(seed ^ 0x5EED, episode),
                        ..OracleConfig::default()
                    });
                    fly(cfg, &forest, &mut oracle)
                }
            }?;
            Ok(EvaluatedFlight {
                episode,
                forest,
                report,
            })
        })
        .collect()
}
