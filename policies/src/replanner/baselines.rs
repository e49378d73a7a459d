//! The replanner's non-learned baselines (docs/replanner.md), and the [`Relocator`] impls of the trained
//! policy (Burn path and fast path).
//!
//! * [`Heuristic`]: push the relocated control point(s) straight away from the obstacle by the
//!   missing clearance ([`Decision::push_away`]). The curve at ū follows a displacement V by
//!   V·Σⱼ B_{iⱼ}(ū) (3.29), so the push is the missing clearance divided by that basis sum (plus
//!   2 cm), clipped to the bound.
//! * [`SmoothHeuristic`] (beyond the thesis; docs/replanner.md, "Baselines"): the same displacement of the curve at ū, shared among
//!   the moved points so that the new curve's squared jerk is smallest ([`Decision::smooth_push`]);
//!   the zero action of the `SmoothPush` action origin both presets use.
//! * [`Oracle`]: a real search over the action that maximises the same reward the agent gets
//!   (3.39). Cross-entropy method from the heuristic and from zero, then a shrinking pattern
//!   search around the best point. Infeasible candidates are ranked by their summed constraint
//!   excess ([`Evaluation::violation`]) so the search climbs toward feasibility; among feasible
//!   ones by agility cost. It defines which scenarios are solvable.

use knotfly_envs::replanner::{Decision, Evaluation, Relocator, observation};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// The push-away heuristic.
#[derive(Debug, Clone, Copy, Default)]
pub struct Heuristic;

impl Relocator for Heuristic {
    fn relocate(&mut self, decision: &Decision, _observation: &[f32]) -> Vec<f32> {
        let v = decision.push_away();
        clipped_action(decision, &vec![v; decision.moved.len()])
    }
}

/// The smooth-push heuristic.
#[derive(Debug, Clone, Copy, Default)]
pub struct SmoothHeuristic;

impl Relocator for SmoothHeuristic {
    fn relocate(&mut self, decision: &Decision, _observation: &[f32]) -> Vec<f32> {
        // The decision's spans were validated when it was built; should the smooth push still
        // fail, the uniform push is the heuristic it refines.
        let push = decision
            .smooth_push()
            .unwrap_or_else(|_| vec![decision.push_away(); decision.moved.len()]);
        clipped_action(decision, &push)
    }
}

/// The action that displaces the moved points by `displacements`, clipped to the bound.
fn clipped_action(decision: &Decision, displacements: &[knotfly_envs::bspline::Point]) -> Vec<f32> {
    let action = decision.action_for(displacements);
    action.into_iter().map(|a| a.clamp(-1.0, 1.0)).collect()
}

/// Settings of the oracle's search.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleConfig {
    /// CEM population per iteration.
    pub population: usize,
    /// Elites kept per iteration.
    pub elites: usize,
    /// CEM iterations per start.
    pub iterations: usize,
    /// Initial standard deviation of each action component.
    pub initial_std: f64,
    /// Pattern-search steps (step halves when no neighbour improves).
    pub refinement_steps: usize,
    /// Seed of the search's own RNG (the oracle is deterministic given it).
    pub seed: u64,
    /// What the search maximises among feasible relocations.
    pub objective: OracleObjective,
}

/// What the oracle maximises among feasible relocations (infeasible ones always rank below, by
/// their constraint excess): the reward (3.39), or the safety margin.
pub use knotfly_envs::replanner::Objective as OracleObjective;

impl Default for OracleConfig {
    fn default() -> Self {
        Self {
            population: 64,
            elites: 8,
            iterations: 8,
            initial_std: 0.35,
            refinement_steps: 40,
            seed: 0,
            objective: OracleObjective::Reward,
        }
    }
}

/// The search oracle.
#[derive(Debug, Clone)]
pub struct Oracle {
    pub config: OracleConfig,
    rng: StdRng,
}

impl Default for Oracle {
    fn default() -> Self {
        Self::new(OracleConfig::default())
    }
}

/// An action with its search score.
#[derive(Debug, Clone)]
struct Candidate {
    action: Vec<f64>,
    score: f64,
}

impl Oracle {
    pub fn new(config: OracleConfig) -> Self {
        let rng = StdRng::seed_from_u64(config.seed);
        Self { config, rng }
    }

    /// The best action found and its evaluation.
    pub fn search(&mut self, decision: &Decision) -> (Vec<f32>, Evaluation) {
        let dim = 2 * decision.moved.len();
        let objective = self.config.objective;
        let score = |a: &[f64]| {
            let e = evaluate(decision, a);
            (search_score(&e, objective), e)
        };
        let heuristic: Vec<f64> = Heuristic
            .relocate(decision, &[])
            .into_iter()
            .map(f64::from)
            .collect();
        let mut best = Candidate {
            score: score(&heuristic).0,
            action: heuristic.clone(),
        };
        for start in [heuristic, vec![0.0; dim]] {
            let found = self.cem(&start, &score);
            if found.score > best.score {
                best = found;
            }
        }
        let best = refine(best, self.config.refinement_steps, &score);
        let evaluation = score(&best.action).1;
        (best.action.iter().map(|&a| a as f32).collect(), evaluation)
    }

    fn cem(&mut self, start: &[f64], score: &impl Fn(&[f64]) -> (f64, Evaluation)) -> Candidate {
        let c = &self.config;
        let dim = start.len();
        let mut mean = start.to_vec();
        let mut std = vec![c.initial_std; dim];
        let mut best = Candidate {
            action: mean.clone(),
            score: score(&mean).0,
        };
        for _ in 0..c.iterations {
            let mut pop: Vec<Candidate> = (0..c.population)
                .map(|_| {
                    let action: Vec<f64> = (0..dim)
                        .map(|k| {
                            let z: f64 = StandardNormal.sample(&mut self.rng);
                            (mean[k] + std[k] * z).clamp(-1.0, 1.0)
                        })
                        .collect();
                    let s = score(&action).0;
                    Candidate { action, score: s }
                })
                .collect();
            pop.sort_by(|a, b| b.score.total_cmp(&a.score));
            let elites = &pop[..c.elites.clamp(1, pop.len())];
            for k in 0..dim {
                let m = elites.iter().map(|e| e.action[k]).sum::<f64>() / elites.len() as f64;
                let v = elites
                    .iter()
                    .map(|e| (e.action[k] - m).powi(2))
                    .sum::<f64>()
                    / elites.len() as f64;
                mean[k] = m;
                std[k] = v.sqrt().max(1e-3);
            }
            if pop[0].score > best.score {
                best = pop[0].clone();
            }
            // Keep the mean from drifting onto a random point: the best so far pulls it.
            if self.rng.random::<f64>() < 0.5 {
                mean.clone_from(&best.action);
            }
        }
        best
    }
}

/// Shrinking pattern search around `best` (each component ±step, step halves on no gain).
fn refine(
    mut best: Candidate,
    steps: usize,
    score: &impl Fn(&[f64]) -> (f64, Evaluation),
) -> Candidate {
    let mut step = 0.05;
    for _ in 0..steps {
        let mut improved = false;
        for k in 0..best.action.len() {
            for sign in [-1.0, 1.0] {
                let mut a = best.action.clone();
                a[k] = (a[k] + sign * step).clamp(-1.0, 1.0);
                let s = score(&a).0;
                if s > best.score {
                    best = Candidate {
                        action: a,
                        score: s,
                    };
                    improved = true;
                }
            }
        }
        if !improved {
            step *= 0.5;
            if step < 1e-4 {
                break;
            }
        }
    }
    best
}

fn evaluate(decision: &Decision, action: &[f64]) -> Evaluation {
    let a: Vec<f32> = action.iter().map(|&x| x as f32).collect();
    decision.evaluate(&decision.displacements(&a))
}

/// Feasible candidates score by the objective (−cost, or the margin with a small −cost
/// tie-break); infeasible ones score below every feasible one, ordered by how much they break the
/// constraints.
fn search_score(e: &Evaluation, objective: OracleObjective) -> f64 {
    if !e.is_feasible() {
        return -1e6 - e.violation;
    }
    objective.score(e)
}

impl Relocator for Oracle {
    fn relocate(&mut self, decision: &Decision, _observation: &[f32]) -> Vec<f32> {
        self.search(decision).0
    }
}

/// A trained policy relocates with its deterministic action. The observation is built by the
/// flight exactly as in training; an observation the policy rejects (non-finite) gets the zero
/// action — the action's origin — which the constraint check then judges. A repair policy
/// ([`crate::checkpoint::CheckpointMeta::repair`]) is asked only where the check rejects the
/// origin, and sees the repair block after the observation ([`repair_observation`]).
impl Relocator for crate::FastPolicy {
    fn relocate(&mut self, decision: &Decision, observation: &[f32]) -> Vec<f32> {
        let (repair, action_dim) = (self.meta().repair, self.action_dim());
        trained_action(decision, observation, repair, action_dim, |o| self.act(o))
    }

    fn repairs(&self) -> bool {
        self.meta().repair
    }
}

/// A trained policy's action through `act`: on the observation, followed by the repair block for
/// a repair policy; the zero action (the origin) when the input cannot be built or `act` rejects
/// it.
fn trained_action(
    decision: &Decision,
    observation: &[f32],
    repair: bool,
    action_dim: usize,
    mut act: impl FnMut(&[f32]) -> Result<Vec<f32>, crate::PolicyError>,
) -> Vec<f32> {
    let action = if repair {
        repair_observation(decision, observation, action_dim).map(|o| act(&o))
    } else {
        Some(act(observation))
    };
    action
        .and_then(Result::ok)
        .unwrap_or_else(|| vec![0.0; action_dim])
}

/// A repair policy's input (beyond the thesis): `observation` followed by the repair block, the
/// action origin's scores and their slopes ([`observation::write_repair`]); `None` when the
/// origin's plan cannot be built.
fn repair_observation(
    decision: &Decision,
    observation: &[f32],
    action_dim: usize,
) -> Option<Vec<f32>> {
    let mut extended = observation.to_vec();
    extended.resize(
        observation.len() + observation::repair_dimension(action_dim),
        0.0,
    );
    observation::write_repair(decision, &mut extended[observation.len()..]).ok()?;
    Some(extended)
}
