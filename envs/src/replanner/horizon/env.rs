//! The horizon decision as a training environment: one decision per episode, as the knot
//! decision's [`crate::replanner::ReplannerEnv`], with the same two kinds of episode:
//!
//! * **One decision**: `reset` flies a forest's straight plan to its first conflict.
//! * **Repair**: `reset` flies a forest flying the origin wherever the plan-level check accepts
//!   it, and the first decision whose origin it rejects is the episode (forests the origin flies
//!   through are passed over): the decisions a repair policy is asked in flight.
//!
//! `step` flies the action's plan ([`HorizonDecision::decide`]: its sides, polished where the
//! exact check rejects them) and ends the episode (terminated): the reward is −agility cost
//! (3.39) when accepted, a shaped infeasible reward otherwise ([`shaped_reward`]).

use super::HorizonDecision;
use super::decision::{ACTION_DIM, observation_dim};
use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use crate::forest::Forest;
use crate::replanner::env::lone_obstacle_forest;
use crate::replanner::flight::{Event, Flight};
use crate::replanner::{DecisionKind, EpisodeKind, Evaluation, PlanRequest, ReplannerConfig};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// Forests drawn per `reset` before a repair episode takes a first decision (and, after twice
/// as many, a forest of one obstacle on the plan).
const REPAIR_DRAWS: usize = 64;

/// The horizon decision as an RL environment (module docs).
pub struct HorizonEnv {
    cfg: ReplannerConfig,
    kind: EpisodeKind,
    rng: StdRng,
    decision: Option<HorizonDecision>,
    /// Whether the episode's decision was drawn as a repair one: its origin already rejected.
    origin_rejected: bool,
    last: Option<Evaluation>,
    observation: Vec<f32>,
}

impl HorizonEnv {
    pub fn new(cfg: ReplannerConfig, kind: EpisodeKind, seed: u64) -> Self {
        Self {
            cfg: cfg.with_decision(DecisionKind::Horizon),
            kind,
            rng: StdRng::seed_from_u64(seed),
            decision: None,
            origin_rejected: false,
            last: None,
            observation: vec![0.0; observation_dim()],
        }
    }

    /// The current episode's decision (after `reset`).
    pub fn decision(&self) -> Option<&HorizonDecision> {
        self.decision.as_ref()
    }

    /// The last step's evaluation.
    pub fn last_evaluation(&self) -> Option<&Evaluation> {
        self.last.as_ref()
    }

    /// A decision of the episode kind (module docs), and whether its origin was rejected (a
    /// repair decision; after too many draws a first decision stands in).
    fn draw(&mut self) -> (HorizonDecision, bool) {
        let repair = self.kind == EpisodeKind::Repair;
        let mut draws = 0;
        loop {
            draws += 1;
            let forest = match draws > 2 * REPAIR_DRAWS {
                true => lone_obstacle_forest(&self.cfg, &mut self.rng),
                false => self.cfg.sample_forest(&mut self.rng),
            };
            let wanted = repair && draws <= REPAIR_DRAWS;
            if let Some(d) = decision_in(&self.cfg, &forest, wanted) {
                return (d, wanted);
            }
        }
    }
}

/// Flies `forest` to its first decision, or with `repair` to the first whose origin the check
/// rejects (flying every accepted origin); `None` when the flight reaches the goal first or a
/// decision cannot be set up.
pub fn decision_in(
    cfg: &ReplannerConfig,
    forest: &Forest,
    repair: bool,
) -> Option<HorizonDecision> {
    let mut flight = Flight::new(cfg, forest).ok()?;
    for _ in 0..cfg.max_replans_per_flight {
        let Event::Conflict { sensed, group, .. } = flight.next_event().ok()? else {
            return None;
        };
        let request = PlanRequest {
            cfg,
            plan: &flight.plan,
            u0: flight.u,
            known: &sensed,
            group: &group,
        };
        let decision = HorizonDecision::new(&request).ok()?;
        if !repair {
            return Some(decision);
        }
        let origin = decision.plan(&[0.0; ACTION_DIM]).ok()?;
        match decision.evaluate(&origin) {
            Ok(e) if e.is_feasible() => flight.set_plan(origin),
            Ok(_) => return Some(decision),
            Err(_) => return None,
        }
    }
    None
}

/// The excess that halves the shaping's refund: the origin's median on repair episodes of
/// `default` is 14 (p10 1, p90 45; `horizon_origin violations` in `knotfly-experiments`).
pub const EXCESS_SCALE: f64 = 20.0;

/// The reward (3.39) of a checked plan: −agility cost when accepted; otherwise the infeasible
/// reward scaled by 1 − ½·e^(−excess / [`EXCESS_SCALE`]) (the summed normalised constraint
/// excess), so that a
/// plan that breaks a constraint by a little earns up to half the penalty back. A repair
/// episode starts where the origin fails, where nearly every early action is infeasible too: a
/// constant penalty gives PPO no direction there.
pub fn shaped_reward(evaluation: &Evaluation, infeasible_reward: f64) -> f64 {
    if evaluation.is_feasible() {
        -evaluation.agility_cost
    } else {
        infeasible_reward * (1.0 - 0.5 * (-evaluation.violation / EXCESS_SCALE).exp())
    }
}

impl Env for HorizonEnv {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(
            self.observation.len(),
            vec![-1.0; ACTION_DIM],
            vec![1.0; ACTION_DIM],
        )
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.observation.len(), obs.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        loop {
            let (d, origin_rejected) = self.draw();
            if d.observe(&mut self.observation).is_ok() {
                obs.copy_from_slice(&self.observation);
                self.decision = Some(d);
                self.origin_rejected = origin_rejected;
                self.last = None;
                return Ok(());
            }
        }
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", ACTION_DIM, action.len())?;
        check_len("observation", self.observation.len(), obs.len())?;
        let d = self.decision.as_ref().ok_or(EnvError::NotReset)?;
        let reward = match d.decide_knowing(action, self.origin_rejected) {
            Ok((_, e)) => {
                self.last = Some(e);
                shaped_reward(&e, self.cfg.infeasible_reward)
            }
            Err(_) => self.cfg.infeasible_reward,
        };
        obs.copy_from_slice(&self.observation);
        Ok(Step {
            reward,
            terminated: true,
            truncated: false,
        })
    }
}
