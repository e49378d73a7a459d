//! Monte-Carlo evaluation, in parallel (rayon) and seeded per episode from (run seed, episode),
//! so results do not depend on the thread count:
//!
//! * [`evaluate_replanner`]: N closed-loop forest flights of a replanning policy, flight i on the
//!   forest drawn from (seed, i) and with a baseline seeded the same way;
//! * [`evaluate_episodes`]: N episodes of any [`Env`] under a trained policy's deterministic
//!   actions, stepped in lock-step so the network runs batched.

use knotfly_envs::bspline::SplineError;
use knotfly_envs::forest::Forest;
use knotfly_envs::replanner::{FlightReport, ReplannerConfig, fly};
use knotfly_envs::seeding::derive;
use knotfly_policies::{Heuristic, Oracle, OracleConfig, OracleObjective, SmoothHeuristic};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;

use knotfly_envs::{Env, EnvError};
use knotfly_policies::{FastPolicy, Policy};

/// Who relocates in an evaluated flight.
#[derive(Debug, Clone, Copy)]
pub enum ReplannerAgent<'a> {
    Heuristic,
    /// The smooth-push heuristic (beyond SPEC §5).
    SmoothHeuristic,
    /// The search that maximises the reward (3.39): the bar a policy is judged against.
    Oracle,
    /// The same search maximising the smallest constraint margin instead
    /// ([`OracleObjective::Margin`]): the relocation farthest inside the feasible set.
    MarginOracle,
    /// A trained policy, on the fast inference path the embedding API uses.
    Trained(&'a FastPolicy),
}

impl ReplannerAgent<'_> {
    /// The name reports use.
    pub fn name(&self) -> &'static str {
        match self {
            ReplannerAgent::Heuristic => "heuristic",
            ReplannerAgent::SmoothHeuristic => "smooth-heuristic",
            ReplannerAgent::Oracle => "oracle",
            ReplannerAgent::MarginOracle => "margin-oracle",
            ReplannerAgent::Trained(_) => "checkpoint",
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
            let oracle = |objective| {
                Oracle::new(OracleConfig {
                    seed: derive(seed ^ 0x5EED, episode),
                    objective,
                    ..OracleConfig::default()
                })
            };
            let report = match agent {
                ReplannerAgent::Heuristic => fly(cfg, &forest, &mut Heuristic),
                ReplannerAgent::SmoothHeuristic => fly(cfg, &forest, &mut SmoothHeuristic),
                ReplannerAgent::Trained(policy) => fly(cfg, &forest, &mut policy.clone()),
                ReplannerAgent::Oracle => fly(cfg, &forest, &mut oracle(OracleObjective::Reward)),
                ReplannerAgent::MarginOracle => {
                    fly(cfg, &forest, &mut oracle(OracleObjective::Margin))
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

/// Runs `episodes` episodes of environments from `make_env`, episode i reset with seed
/// derive(seed, i), under `policy`'s deterministic actions (at most `max_steps` steps each).
/// Returns each episode's undiscounted return.
pub fn evaluate_episodes<E: Env>(
    make_env: impl Fn() -> E + Sync,
    policy: &Policy,
    episodes: u64,
    seed: u64,
    max_steps: u64,
) -> Result<Vec<f64>, EnvError> {
    let spec = make_env().spec();
    let (d, a) = (spec.observation_dim, spec.action_dim);
    let mut envs: Vec<E> = (0..episodes).map(|_| make_env()).collect();
    let mut obs = vec![0.0f32; envs.len() * d];
    envs.par_iter_mut()
        .zip(obs.par_chunks_mut(d))
        .enumerate()
        .try_for_each(|(i, (env, o))| env.reset(Some(derive(seed, i as u64)), o))?;
    let mut returns = vec![0.0f64; envs.len()];
    let mut active: Vec<usize> = (0..envs.len()).collect();
    for _ in 0..max_steps {
        if active.is_empty() {
            break;
        }
        let batch: Vec<f32> = active
            .iter()
            .flat_map(|&i| obs[i * d..(i + 1) * d].iter().copied())
            .collect();
        let actions = policy.act_batch(&batch).map_err(|_| EnvError::NonFinite {
            what: "observation",
            index: 0,
        })?;
        let mut stepping: Vec<(usize, &mut E, &mut [f32])> = envs
            .iter_mut()
            .zip(obs.chunks_mut(d))
            .enumerate()
            .filter(|(i, _)| active.binary_search(i).is_ok())
            .map(|(i, (env, o))| (i, env, o))
            .collect();
        let steps: Vec<knotfly_envs::Step> = stepping
            .par_iter_mut()
            .enumerate()
            .map(|(k, (_, env, o))| env.step(&actions[k * a..(k + 1) * a], o))
            .collect::<Result<_, _>>()?;
        let mut still = Vec::with_capacity(active.len());
        for (&i, step) in active.iter().zip(&steps) {
            returns[i] += step.reward;
            if !(step.terminated || step.truncated) {
                still.push(i);
            }
        }
        active = still;
    }
    Ok(returns)
}
