//! An experiment toward the replanner's PPO target (README "Trained policies", session 9): a
//! *repair* policy. A replan flies the action origin (the smooth push) when the check accepts
//! it; only when the check rejects it does the policy act, and it then sees, beside the usual
//! observation (3.38), how the origin scored and how that score moves with each action
//! component (forward differences of 1 cm). PPO (the shipped `train replanner` defaults) trains
//! on one-decision episodes drawn among the decisions whose origin is rejected.
//!
//!     cargo run --release -p knotfly-training --example repair_policy -- [steps 307200] [seed 1]
//!
//! Prints the held-out validation success during training (200 flights), then the flight
//! success on 500 forests of seeds 1 and 2000 for the untrained, the best and the last policy,
//! beside the smooth push and the oracle on the same forests, and the mean time the feature
//! block (2m + 1 scorings of a candidate per rejected decision) took while flying them, which
//! is why the policy is not shipped yet.

use knotfly_agents::Ppo;
use knotfly_envs::bspline::SplineError;
use knotfly_envs::env::{Env, EnvError, EnvSpec, Step};
use knotfly_envs::replanner::{
    Decision, Evaluation, Outcome, Preset, Relocator, ReplannerConfig, ReplannerEnv, fly,
};
use knotfly_policies::FastPolicy;
use knotfly_training::evaluate::{ReplannerAgent, episode_forest, evaluate_replanner};
use knotfly_training::tasks::{Task, VALIDATION_SEED};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The forward-difference step, in action units (1 cm at the 0.5 m action bound).
const DIFFERENCE_STEP: f32 = 0.02;
/// Held-out flights scored during training.
const VALIDATION_FLIGHTS: u64 = 200;
/// Updates between two validations.
const VALIDATE_EVERY: u64 = 10;
/// Time spent writing feature blocks while flying, and how many were written.
static BLOCK_NANOS: AtomicU64 = AtomicU64::new(0);
static BLOCKS: AtomicU64 = AtomicU64::new(0);

/// What the block reports of one scoring: the clearance and limits margins in units of
/// 0.1 m and 0.1, and the constraint excess, each clipped to ±5.
fn scores(e: &Evaluation) -> [f64; 3] {
    [
        (e.clearance_margin / 0.1).clamp(-5.0, 5.0),
        (e.limits_margin / 0.1).clamp(-5.0, 5.0),
        e.violation.clamp(0.0, 5.0),
    ]
}

/// Length of the feature block for `action_dim` action components.
fn block_dim(action_dim: usize) -> usize {
    4 + 3 * action_dim
}

/// The origin's scores and acceptance, then per action component k the forward differences
/// (scores(origin + h eₖ) − scores(origin)) / h, clipped to ±50 and divided by 10.
fn write_block(decision: &Decision, action_dim: usize, out: &mut [f32]) {
    let origin = vec![0.0f32; action_dim];
    let at_origin = decision.evaluate(&decision.displacements(&origin));
    let base = scores(&at_origin);
    for (o, s) in out.iter_mut().zip(base) {
        *o = s as f32;
    }
    out[3] = if at_origin.is_feasible() { 1.0 } else { 0.0 };
    for k in 0..action_dim {
        let mut nudged = origin.clone();
        nudged[k] = DIFFERENCE_STEP;
        let moved = scores(&decision.evaluate(&decision.displacements(&nudged)));
        for j in 0..3 {
            let slope = (moved[j] - base[j]) / f64::from(DIFFERENCE_STEP);
            out[4 + 3 * k + j] = (slope.clamp(-50.0, 50.0) / 10.0) as f32;
        }
    }
}

/// Whether the check accepts the action origin (the smooth push).
fn origin_accepted(decision: &Decision, action_dim: usize) -> bool {
    decision
        .evaluate(&decision.displacements(&vec![0.0; action_dim]))
        .is_feasible()
}

/// One-decision episodes among the decisions whose origin is rejected; the observation is the
/// shipped one followed by the feature block.
struct RepairEnv {
    inner: ReplannerEnv,
    shipped: Vec<f32>,
}

impl RepairEnv {
    fn new(cfg: &ReplannerConfig) -> Self {
        Self {
            inner: ReplannerEnv::new(cfg.clone(), 0),
            shipped: vec![0.0; cfg.observation_dim()],
        }
    }
}

impl Env for RepairEnv {
    fn spec(&self) -> EnvSpec {
        let mut spec = self.inner.spec();
        spec.observation_dim += block_dim(spec.action_dim);
        spec
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        let inner = self.inner.spec();
        self.inner.reset(seed, &mut self.shipped)?;
        // Draw on (the environment's own stream) until the origin is rejected.
        while origin_accepted(
            self.inner.decision().ok_or(EnvError::NotReset)?,
            inner.action_dim,
        ) {
            self.inner.reset(None, &mut self.shipped)?;
        }
        let (shipped, block) = obs.split_at_mut(inner.observation_dim);
        shipped.copy_from_slice(&self.shipped);
        let decision = self.inner.decision().ok_or(EnvError::NotReset)?;
        write_block(decision, inner.action_dim, block);
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        let inner = self.inner.spec();
        let step = self.inner.step(action, &mut self.shipped)?;
        obs[..inner.observation_dim].copy_from_slice(&self.shipped);
        Ok(step)
    }
}

/// Flies the origin when the check accepts it, else the policy's deterministic action.
#[derive(Clone)]
struct RepairPolicy {
    policy: FastPolicy,
}

impl Relocator for RepairPolicy {
    fn relocate(&mut self, decision: &Decision, observation: &[f32]) -> Vec<f32> {
        let action_dim = self.policy.action_dim();
        if origin_accepted(decision, action_dim) {
            return vec![0.0; action_dim];
        }
        let mut extended = observation.to_vec();
        extended.resize(observation.len() + block_dim(action_dim), 0.0);
        let started = std::time::Instant::now();
        write_block(decision, action_dim, &mut extended[observation.len()..]);
        BLOCK_NANOS.fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
        BLOCKS.fetch_add(1, Ordering::Relaxed);
        self.policy
            .act(&extended)
            .unwrap_or_else(|_| vec![0.0; action_dim])
    }
}

/// Flight success of `relocator` on `flights` forests of `seed` (the same forests `eval` flies).
fn success(
    cfg: &ReplannerConfig,
    relocator: &RepairPolicy,
    flights: u64,
    seed: u64,
) -> Result<f64, SplineError> {
    let outcomes = (0..flights)
        .into_par_iter()
        .map(|episode| {
            let forest = episode_forest(cfg, seed, episode);
            Ok(fly(cfg, &forest, &mut relocator.clone())?.outcome == Outcome::Success)
        })
        .collect::<Result<Vec<bool>, SplineError>>()?;
    Ok(outcomes.iter().filter(|&&ok| ok).count() as f64 / flights.max(1) as f64)
}

fn baseline(cfg: &ReplannerConfig, agent: ReplannerAgent, seed: u64) -> Result<f64, SplineError> {
    let flights = evaluate_replanner(cfg, agent, 500, seed)?;
    let ok = flights
        .iter()
        .filter(|f| f.report.outcome == Outcome::Success)
        .count();
    Ok(ok as f64 / flights.len().max(1) as f64)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let number = |i: usize, default: u64| -> Result<u64, String> {
        args.get(i).map_or(Ok(default), |s| {
            s.parse()
                .map_err(|_| format!("argument {i}: `{s}` is not a count"))
        })
    };
    let (steps, seed) = (number(1, 307_200)?, number(2, 1)?);
    let cfg = ReplannerConfig::default_preset();
    let mut ppo_config = Task::Replanner.default_config(Preset::Default).ppo;
    ppo_config.total_steps = steps;
    ppo_config.seed = seed;
    let envs = (0..ppo_config.num_envs)
        .map(|_| RepairEnv::new(&cfg))
        .collect();
    let mut ppo = Ppo::new(ppo_config, envs)?;
    let current = |ppo: &Ppo<RepairEnv>| RepairPolicy {
        policy: FastPolicy::new(&ppo.checkpoint("replanner", Some("default"))),
    };
    let untrained = current(&ppo);
    let started = std::time::Instant::now();
    let mut best: Option<(f64, RepairPolicy)> = None;
    while !ppo.finished() {
        let report = ppo.update()?;
        if report.update % VALIDATE_EVERY == 0 || ppo.finished() {
            let policy = current(&ppo);
            let score = success(&cfg, &policy, VALIDATION_FLIGHTS, VALIDATION_SEED)?;
            println!(
                "step {:>7}  {:>5.0} s  validation {:.1} %",
                ppo.global_step(),
                started.elapsed().as_secs_f64(),
                100.0 * score
            );
            if best.as_ref().is_none_or(|(b, _)| score >= *b) {
                best = Some((score, policy));
            }
        }
    }
    let last = current(&ppo);
    BLOCK_NANOS.store(0, Ordering::Relaxed);
    BLOCKS.store(0, Ordering::Relaxed);
    println!("| policy | seed 1 | seed 2000 |\n|---|---|---|");
    let row = |name: &str, s1: f64, s2: f64| {
        println!("| {name} | {:.1} % | {:.1} % |", 100.0 * s1, 100.0 * s2)
    };
    for (name, agent) in [
        ("smooth push", ReplannerAgent::SmoothHeuristic),
        ("oracle", ReplannerAgent::Oracle),
    ] {
        row(
            name,
            baseline(&cfg, agent, 1)?,
            baseline(&cfg, agent, 2000)?,
        );
    }
    let mut policies = vec![("untrained", untrained), ("last", last)];
    if let Some((_, policy)) = best {
        policies.insert(1, ("best (validation)", policy));
    }
    for (name, policy) in &policies {
        row(
            name,
            success(&cfg, policy, 500, 1)?,
            success(&cfg, policy, 500, 2000)?,
        );
    }
    let blocks = BLOCKS.load(Ordering::Relaxed).max(1);
    println!(
        "feature block: {:.1} µs per rejected decision on average ({blocks} blocks, timed in the flights above)",
        BLOCK_NANOS.load(Ordering::Relaxed) as f64 / blocks as f64 / 1e3
    );
    Ok(())
}
