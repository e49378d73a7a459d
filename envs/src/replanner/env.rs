//! The replanner as a training environment, with two kinds of episode ([`EpisodeKind`]):
//!
//! * **One decision** (the thesis, §3.4.1: "we only produce one collision situation in each
//!   scenario"): `reset` draws a forest and a mission, flies the straight plan until the sensor
//!   reveals the first conflict, and sets up that [`Decision`]; `step` applies the relocation,
//!   scores it (3.39) and ends the episode (terminated).
//! * **Repair** (beyond the thesis): one-decision episodes among the decisions whose action
//!   origin the check rejects, for a *repair* policy, which the flight only asks where the origin
//!   fails ([`super::flight::Relocator`] impls in `knotfly-policies`). `reset` flies a forest as
//!   a repair policy's flight does until then: every decision whose origin the check accepts
//!   flies the origin, and the first one it rejects is the episode. So the policy trains on the
//!   decisions it is asked in flight, after earlier dodges too, not only on first conflicts. The
//!   observation is the usual one followed by the repair block ([`observation::write_repair`]).
//!
//! Forests whose first conflict leaves no control point the safety rule lets move are redrawn: no
//! action could matter there. With density 0 (or after 64 forests with no usable conflict) one
//! obstacle is placed on the straight plan, 60–90 % of the sensor range ahead of the point where
//! it is first seen, so `reset` always returns a decision.

use super::flight::{Event, Flight};
use super::{Decision, DecisionKind, Evaluation, ReplannerConfig, observation};
use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use crate::forest::{Forest, Obstacle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// What an episode is (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeKind {
    OneDecision,
    Repair,
}

impl EpisodeKind {
    /// The observation length of this kind's episodes on `cfg`.
    pub fn observation_dim(self, cfg: &ReplannerConfig) -> usize {
        match self {
            EpisodeKind::Repair => {
                cfg.observation_dim() + observation::repair_dimension(cfg.action_dim())
            }
            EpisodeKind::OneDecision => cfg.observation_dim(),
        }
    }
}

/// The replanner as an RL environment.
pub struct ReplannerEnv {
    cfg: ReplannerConfig,
    kind: EpisodeKind,
    rng: StdRng,
    decision: Option<Decision>,
    last: Option<Evaluation>,
    /// The observation of the current decision (repair episodes keep it for the final one).
    observation: Vec<f32>,
}

impl ReplannerEnv {
    /// One decision per episode, as in the thesis.
    pub fn new(cfg: ReplannerConfig, seed: u64) -> Self {
        Self::with_episodes(cfg, EpisodeKind::OneDecision, seed)
    }

    /// Episodes of the given kind.
    pub fn with_episodes(cfg: ReplannerConfig, kind: EpisodeKind, seed: u64) -> Self {
        let cfg = cfg.with_decision(DecisionKind::Knot);
        Self {
            observation: vec![0.0; kind.observation_dim(&cfg)],
            cfg,
            kind,
            rng: StdRng::seed_from_u64(seed),
            decision: None,
            last: None,
        }
    }

    pub fn config(&self) -> &ReplannerConfig {
        &self.cfg
    }

    /// The current episode's decision (after `reset`).
    pub fn decision(&self) -> Option<&Decision> {
        self.decision.as_ref()
    }

    /// The last step's evaluation.
    pub fn last_evaluation(&self) -> Option<&Evaluation> {
        self.last.as_ref()
    }

    /// A decision for the episode kind: any first decision, or for repair episodes the first
    /// whose action origin the check rejects (drawn on the environment's own stream), with its
    /// observation written into `self.observation`.
    fn draw_episode(&mut self) -> Decision {
        if self.kind == EpisodeKind::Repair {
            for _ in 0..64 {
                let forest = self.cfg.sample_forest(&mut self.rng);
                if let Some(decision) = self.first_rejected_origin(&forest) {
                    return decision;
                }
            }
        }
        loop {
            let (_, d) = self.draw_decision();
            let (base, block) = self.observation.split_at_mut(self.cfg.observation_dim());
            observation::write(&d, &self.cfg, base);
            if self.kind != EpisodeKind::Repair {
                return d;
            }
            // The check a replan runs on the origin ([`super::replan`]).
            let accepted = d.origin_check().is_ok_and(|(_, e)| e.is_feasible());
            if !accepted && observation::write_repair(&d, block).is_ok() {
                return d;
            }
        }
    }

    /// Flies `forest` flying the action origin wherever the check accepts it, up to the first
    /// decision it rejects, with that decision's observation and repair block written; `None`
    /// when the flight reaches the goal (or gives up) first.
    fn first_rejected_origin(&mut self, forest: &Forest) -> Option<Decision> {
        let mut flight = Flight::new(&self.cfg, forest).ok()?;
        for _ in 0..self.cfg.max_replans_per_flight {
            let d = next_decision(&self.cfg, &mut flight).ok()??;
            match d.origin_check() {
                Ok((plan, e)) if e.is_feasible() => flight.set_plan(plan),
                _ => {
                    let (base, block) = self.observation.split_at_mut(self.cfg.observation_dim());
                    observation::write(&d, &self.cfg, base);
                    observation::write_repair(&d, block).ok()?;
                    return Some(d);
                }
            }
        }
        None
    }

    fn draw_decision(&mut self) -> (Flight, Decision) {
        for _ in 0..64 {
            let forest = self.cfg.sample_forest(&mut self.rng);
            if let Some(d) = first_decision(&self.cfg, &forest) {
                return d;
            }
        }
        loop {
            let forest = lone_obstacle_forest(&self.cfg, &mut self.rng);
            if let Some(d) = first_decision(&self.cfg, &forest) {
                return d;
            }
        }
    }
}

/// A forest of the configuration with one obstacle on the straight plan, inside the square 1–5 m
/// past the entry (so first sensed at the sensor's range): a decision for worlds whose forests
/// give none (density 0).
pub(crate) fn lone_obstacle_forest(cfg: &ReplannerConfig, rng: &mut StdRng) -> Forest {
    let mut forest = cfg.sample_forest(rng);
    forest.obstacles.clear();
    let dir = (forest.goal - forest.start).normalize();
    let ahead = 1.0 + 4.0 * rng.random::<f64>();
    let radius = cfg.forest.radius_range.0
        + (cfg.forest.radius_range.1 - cfg.forest.radius_range.0) * rng.random::<f64>();
    let offset = (rng.random::<f64>() - 0.5) * 2.0 * (radius + cfg.clearance());
    let c = forest.entry + dir * ahead + crate::Point::new(-dir.y, dir.x) * offset;
    forest.obstacles.push(Obstacle { center: c, radius });
    forest
}

/// The first decision a flight through `forest` meets, if it can be set up, with the flight
/// stopped there.
pub fn first_decision(cfg: &ReplannerConfig, forest: &Forest) -> Option<(Flight, Decision)> {
    let mut flight = Flight::new(cfg, forest).ok()?;
    let decision = next_decision(cfg, &mut flight).ok()??;
    Some((flight, decision))
}

/// Flies on to the next conflict: `Ok(None)` at the goal, `Err(())` when the conflict leaves no
/// control point to move (or the plan cannot be evaluated).
fn next_decision(cfg: &ReplannerConfig, flight: &mut Flight) -> Result<Option<Decision>, ()> {
    match flight.next_event().map_err(|_| ())? {
        Event::Goal => Ok(None),
        Event::Conflict { sensed, group, .. } => {
            Decision::new(&flight.plan, flight.u, &sensed, &group, cfg)
                .map(Some)
                .map_err(|_| ())
        }
    }
}

impl Env for ReplannerEnv {
    fn spec(&self) -> EnvSpec {
        let n = self.cfg.action_dim();
        EnvSpec::continuous(self.observation.len(), vec![-1.0; n], vec![1.0; n])
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.observation.len(), obs.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        let d = self.draw_episode();
        obs.copy_from_slice(&self.observation);
        self.decision = Some(d);
        self.last = None;
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", self.cfg.action_dim(), action.len())?;
        check_len("observation", self.observation.len(), obs.len())?;
        let d = self.decision.as_ref().ok_or(EnvError::NotReset)?;
        let displacements = d.displacements(action);
        let evaluation = d.evaluate(&displacements);
        obs.copy_from_slice(&self.observation);
        self.last = Some(evaluation);
        Ok(Step {
            reward: evaluation.reward(self.cfg.infeasible_reward),
            terminated: true,
            truncated: false,
        })
    }
}
