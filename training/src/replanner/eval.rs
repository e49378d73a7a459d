//! Monte-Carlo forest flights, in parallel (rayon) and seeded per episode from (run seed,
//! episode), so results do not depend on the thread count: [`evaluate_replanner`] flies N
//! closed-loop forest crossings of a replanning policy, flight i on the forest drawn from
//! (seed, i) and with a baseline seeded the same way.

use knotfly_envs::bspline::SplineError;
use knotfly_envs::forest::Forest;
use knotfly_envs::replanner::{FlightReport, Knowledge, ReplannerConfig, Replanning, fly_with};
use knotfly_envs::seeding::derive;
use knotfly_policies::replanner::{Ceiling, ClRrt, Horizon, HorizonPolicy, PolicySearch};
use knotfly_policies::{Heuristic, Oracle, OracleConfig, OracleObjective, SmoothHeuristic};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;

/// Who relocates in an evaluated flight.
#[derive(Debug, Clone, Copy)]
pub enum ReplannerAgent<'a> {
    Heuristic,
    /// The smooth-push heuristic (beyond the thesis; docs/replanner.md, "Baselines").
    SmoothHeuristic,
    /// The search that maximises the reward (3.39): what a policy is judged against.
    Oracle,
    /// The same search maximising the smallest constraint margin instead
    /// ([`OracleObjective::Margin`]): the relocation farthest inside the feasible set.
    MarginOracle,
    /// A trained policy, on the fast inference path the embedding API uses, proposing the
    /// candidates its search settings say (K = 1: the policy alone). Each flight's samples are
    /// seeded from (run seed, episode); the settings' own seed is not used.
    Trained(&'a PolicySearch),
    /// A trained horizon-decision policy.
    Learned(&'a HorizonPolicy),
    /// The horizon optimizer.
    Horizon(Horizon),
    /// The whole-forest ceiling: it knows every obstacle.
    Ceiling(Ceiling),
    /// CL-RRT*, its samples seeded per flight from (run seed, episode); the settings' own seed
    /// is not used.
    ClRrt(&'a ClRrt),
}

impl ReplannerAgent<'_> {
    /// The name reports use.
    pub fn name(&self) -> &'static str {
        match self {
            ReplannerAgent::Heuristic => "heuristic",
            ReplannerAgent::SmoothHeuristic => "smooth-heuristic",
            ReplannerAgent::Oracle => "oracle",
            ReplannerAgent::MarginOracle => "margin-oracle",
            ReplannerAgent::Trained(..) | ReplannerAgent::Learned(..) => "checkpoint",
            ReplannerAgent::Horizon(..) => "horizon",
            ReplannerAgent::Ceiling(..) => "ceiling",
            ReplannerAgent::ClRrt(..) => "cl-rrt",
        }
    }
}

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

/// The seed of a trained policy's candidate samples in flight `episode` of run `seed`.
pub fn search_seed(seed: u64, episode: u64) -> u64 {
    derive(seed ^ 0xCA4D_1DA7, episode)
}

/// The seed of CL-RRT*'s samples in flight `episode` of run `seed`.
pub fn cl_rrt_seed(seed: u64, episode: u64) -> u64 {
    derive(seed ^ 0xC1_22F5, episode)
}

/// Flies `episodes` forests with `policy`.
pub fn evaluate_replanner(
    cfg: &ReplannerConfig,
    agent: ReplannerAgent<'_>,
    episodes: u64,
    seed: u64,
) -> Result<Vec<EvaluatedFlight>, SplineError> {
    (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let forest = episode_forest(cfg, seed, episode);
            let report = with_replanning(agent, seed, episode, |replanning| {
                fly_with(cfg, &forest, replanning)
            })?;
            Ok(EvaluatedFlight {
                episode,
                forest,
                report,
            })
        })
        .collect()
}

/// Calls `fly` with `agent`'s replanning for flight `episode` of run `seed`: a fresh baseline,
/// or a copy of a trained policy or planner, with its random numbers seeded from (run seed,
/// episode), so that every flight of an evaluation replans the same whoever flies it.
pub fn with_replanning<T>(
    agent: ReplannerAgent<'_>,
    seed: u64,
    episode: u64,
    fly: impl FnOnce(Replanning<'_>) -> T,
) -> T {
    let oracle = |objective| {
        Oracle::new(OracleConfig {
            seed: derive(seed ^ 0x5EED, episode),
            objective,
            ..OracleConfig::default()
        })
    };
    match agent {
        ReplannerAgent::Heuristic => fly(Replanning::Knot(&mut Heuristic)),
        ReplannerAgent::SmoothHeuristic => fly(Replanning::Knot(&mut SmoothHeuristic)),
        ReplannerAgent::Trained(search) => {
            let mut search = search.clone();
            search.reseed(search_seed(seed, episode));
            fly(Replanning::Knot(&mut search))
        }
        ReplannerAgent::Oracle => fly(Replanning::Knot(&mut oracle(OracleObjective::Reward))),
        ReplannerAgent::MarginOracle => fly(Replanning::Knot(&mut oracle(OracleObjective::Margin))),
        ReplannerAgent::Learned(planner) => {
            fly(Replanning::Plan(&mut planner.clone(), Knowledge::Sensed))
        }
        ReplannerAgent::Horizon(mut horizon) => {
            fly(Replanning::Plan(&mut horizon, Knowledge::Sensed))
        }
        ReplannerAgent::Ceiling(mut ceiling) => {
            fly(Replanning::Plan(&mut ceiling, Knowledge::WholeForest))
        }
        ReplannerAgent::ClRrt(planner) => {
            let mut planner = planner.clone();
            planner.reseed(cl_rrt_seed(seed, episode));
            fly(Replanning::Plan(&mut planner, Knowledge::Sensed))
        }
    }
}
