//! The replanner as a training environment, with two kinds of episode ([`EpisodeKind`]):
//!
//! * **One decision** (the thesis, §3.4.1: "we only produce one collision situation in each
//!   scenario"): `reset` draws a forest and a mission, flies the straight plan until the sensor
//!   reveals the first conflict, and sets up that [`Decision`]; `step` applies the relocation,
//!   scores it (3.39) and ends the episode (terminated).
//! * **Flight** (beyond the thesis): the episode is a whole forest flight, one step per replan.
//!   A feasible relocation is applied and the flight goes on to its next conflict (reward
//!   −agility cost); an infeasible one ends the episode (the infeasible reward), as does a next
//!   conflict that leaves no movable control point (the infeasible reward again: the previous
//!   relocation led there) or reaching the goal. More than `max_replans_per_flight` replans is a
//!   truncation. The policy then also sees the decisions its own earlier replans create, which
//!   is the distribution closed-loop evaluation flies.
//!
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
use super::{Decision, Evaluation, ReplannerConfig, observation};
use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use crate::forest::{Forest, Obstacle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// What an episode is (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeKind {
    OneDecision,
    Flight,
    Repair,
}

impl EpisodeKind {
    /// The observation length of this kind's episodes on `cfg`.
    pub fn observation_dim(self, cfg: &ReplannerConfig) -> usize {
        match self {
            EpisodeKind::Repair => {
                cfg.observation_dim() + observation::repair_dimension(cfg.action_dim())
            }
            EpisodeKind::OneDecision | EpisodeKind::Flight => cfg.observation_dim(),
        }
    }
}

/// Most constraint excess the shaped infeasible reward counts (normalised units).
pub const MAX_SHAPED_VIOLATION: f64 = 5.0;

/// The replanner as an RL environment.
pub struct ReplannerEnv {
    cfg: ReplannerConfig,
    kind: EpisodeKind,
    /// Beyond the thesis: an infeasible relocation scores infeasible_reward − shaping ×
    /// min(violation, [`MAX_SHAPED_VIOLATION`]) instead of the constant, so the policy is pulled
    /// toward feasibility by how far it missed (0 = the thesis's constant reward).
    infeasible_shaping: f64,
    rng: StdRng,
    decision: Option<Decision>,
    /// The flight in progress (flight episodes).
    flight: Option<Flight>,
    replans: usize,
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
        Self {
            observation: vec![0.0; kind.observation_dim(&cfg)],
            cfg,
            kind,
            infeasible_shaping: 0.0,
            rng: StdRng::seed_from_u64(seed),
            decision: None,
            flight: None,
            replans: 0,
            last: None,
        }
    }

    /// Shapes the infeasible reward by the constraint excess (see the field's docs).
    pub fn with_infeasible_shaping(mut self, shaping: f64) -> Self {
        self.infeasible_shaping = if shaping.is_finite() {
            shaping.max(0.0)
        } else {
            0.0
        };
        self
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
    fn draw_episode(&mut self) -> (Flight, Decision) {
        if self.kind == EpisodeKind::Repair {
            for _ in 0..64 {
                let forest = self.cfg.sample_forest(&mut self.rng);
                if let Some(episode) = self.first_rejected_origin(&forest) {
                    return episode;
                }
            }
        }
        loop {
            let (flight, d) = self.draw_decision();
            let (base, block) = self.observation.split_at_mut(self.cfg.observation_dim());
            observation::write(&d, &self.cfg, base);
            if self.kind != EpisodeKind::Repair {
                return (flight, d);
            }
            // The check a replan runs on the origin ([`super::replan`]).
            let accepted = d.origin_check().is_ok_and(|(_, e)| e.is_feasible());
            if !accepted && observation::write_repair(&d, block).is_ok() {
                return (flight, d);
            }
        }
    }

    /// Flies `forest` flying the action origin wherever the check accepts it, up to the first
    /// decision it rejects, with that decision's observation and repair block written; `None`
    /// when the flight reaches the goal (or gives up) first.
    fn first_rejected_origin(&mut self, forest: &Forest) -> Option<(Flight, Decision)> {
        let mut flight = Flight::new(&self.cfg, forest).ok()?;
        for _ in 0..self.cfg.max_replans_per_flight {
            let d = next_decision(&self.cfg, &mut flight).ok()??;
            match d.origin_check() {
                Ok((plan, e)) if e.is_feasible() => flight.set_plan(plan),
                _ => {
                    let (base, block) = self.observation.split_at_mut(self.cfg.observation_dim());
                    observation::write(&d, &self.cfg, base);
                    observation::write_repair(&d, block).ok()?;
                    return Some((flight, d));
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
            let mut forest = self.cfg.sample_forest(&mut self.rng);
            forest.obstacles.clear();
            let dir = (forest.goal - forest.start).normalize();
            // Inside the square, 1–5 m past the entry: first sensed at the sensor's range.
            let ahead = 1.0 + 4.0 * self.rng.random::<f64>();
            let radius = self.cfg.forest.radius_range.0
                + (self.cfg.forest.radius_range.1 - self.cfg.forest.radius_range.0)
                    * self.rng.random::<f64>();
            let offset = (self.rng.random::<f64>() - 0.5) * 2.0 * (radius + self.cfg.clearance());
            let c = forest.entry + dir * ahead + crate::Point::new(-dir.y, dir.x) * offset;
            forest.obstacles.push(Obstacle { center: c, radius });
            if let Some(d) = first_decision(&self.cfg, &forest) {
                return d;
            }
        }
    }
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
        EnvSpec {
            observation_dim: self.observation.len(),
            action_dim: n,
            action_low: vec![-1.0; n],
            action_high: vec![1.0; n],
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.observation.len(), obs.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        let (flight, d) = self.draw_episode();
        obs.copy_from_slice(&self.observation);
        self.decision = Some(d);
        self.flight = (self.kind == EpisodeKind::Flight).then_some(flight);
        self.replans = 0;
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
        let reward = if evaluation.is_feasible() {
            evaluation.reward(self.cfg.infeasible_reward)
        } else {
            self.cfg.infeasible_reward
                - self.infeasible_shaping * evaluation.violation.clamp(0.0, MAX_SHAPED_VIOLATION)
        };
        let end = Step {
            reward,
            terminated: true,
            truncated: false,
        };
        let Some(flight) = self.flight.as_mut() else {
            return Ok(end);
        };
        // Flight episodes: apply the accepted relocation and fly on to the next decision.
        let plan = match (evaluation.is_feasible(), d.apply(&displacements)) {
            (true, Ok(plan)) => plan,
            _ => return Ok(end),
        };
        flight.set_plan(plan);
        self.replans += 1;
        match next_decision(&self.cfg, flight) {
            Ok(None) => Ok(end),
            Err(()) => Ok(Step {
                reward: reward + self.cfg.infeasible_reward,
                ..end
            }),
            Ok(Some(next)) => {
                observation::write(&next, &self.cfg, &mut self.observation);
                obs.copy_from_slice(&self.observation);
                self.decision = Some(next);
                Ok(Step {
                    reward,
                    terminated: false,
                    truncated: self.replans >= self.cfg.max_replans_per_flight,
                })
            }
        }
    }
}
