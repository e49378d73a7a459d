//! The one-decision training environment (thesis §3.4.1: "we only produce one collision
//! situation in each scenario"). `reset` draws a forest and a mission, flies the straight plan
//! until the sensor reveals the first conflict, and sets up that [`Decision`]; `step` applies the
//! relocation, scores it (3.39) and ends the episode (terminated). Forests whose first conflict
//! leaves no control point the safety rule lets move are redrawn: no action could matter there.
//! With density 0 (or after 64 forests with no usable conflict) one obstacle is placed on the
//! straight plan, 60–90 % of the sensor range ahead of the point where it is first seen, so
//! `reset` always returns a decision.

use super::flight::{Event, Flight};
use super::{Decision, Evaluation, ReplannerConfig, observation};
use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use crate::forest::{Forest, Obstacle};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The replanner as an RL environment: one decision per episode.
pub struct ReplannerEnv {
    cfg: ReplannerConfig,
    rng: StdRng,
    decision: Option<Decision>,
    last: Option<Evaluation>,
}

impl ReplannerEnv {
    pub fn new(cfg: ReplannerConfig, seed: u64) -> Self {
        Self {
            cfg,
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

    fn draw_decision(&mut self) -> Decision {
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
            let ahead = self.cfg.sensor.range * (0.6 + 0.3 * self.rng.random::<f64>());
            let radius = self.cfg.forest.radius_range.0
                + (self.cfg.forest.radius_range.1 - self.cfg.forest.radius_range.0)
                    * self.rng.random::<f64>();
            let offset = (self.rng.random::<f64>() - 0.5) * 2.0 * (radius + self.cfg.clearance());
            let along = 2.0 + ahead;
            let c = forest.start + dir * along + crate::Point::new(-dir.y, dir.x) * offset;
            forest.obstacles.push(Obstacle { center: c, radius });
            if let Some(d) = first_decision(&self.cfg, &forest) {
                return d;
            }
        }
    }
}

/// The first decision a flight through `forest` meets, if it can be set up.
pub fn first_decision(cfg: &ReplannerConfig, forest: &Forest) -> Option<Decision> {
    let mut flight = Flight::new(cfg, forest).ok()?;
    match flight.next_event().ok()? {
        Event::Goal => None,
        Event::Conflict { sensed, group, .. } => {
            Decision::new(&flight.plan, flight.u, &sensed, &group, cfg).ok()
        }
    }
}

impl Env for ReplannerEnv {
    fn spec(&self) -> EnvSpec {
        let n = self.cfg.action_dim();
        EnvSpec {
            observation_dim: self.cfg.observation_dim(),
            action_dim: n,
            action_low: vec![-1.0; n],
            action_high: vec![1.0; n],
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.cfg.observation_dim(), obs.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        let d = self.draw_decision();
        observation::write(&d, &self.cfg, obs);
        self.decision = Some(d);
        self.last = None;
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", self.cfg.action_dim(), action.len())?;
        check_len("observation", self.cfg.observation_dim(), obs.len())?;
        let d = self.decision.as_ref().ok_or(EnvError::NotReset)?;
        let evaluation = d.evaluate(&d.displacements(action));
        observation::write(d, &self.cfg, obs);
        self.last = Some(evaluation);
        Ok(Step {
            reward: evaluation.reward(self.cfg.infeasible_reward),
            terminated: true,
            truncated: false,
        })
    }
}
