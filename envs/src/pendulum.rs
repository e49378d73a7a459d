//! Gymnasium's `Pendulum-v1`, exactly: the sanity task every PPO user checks first.
//!
//! A frictionless pendulum of mass m = 1 kg and length l = 1 m swings under gravity g = 10 m/s²;
//! the action is the torque u ∈ [−2, 2] N·m. With θ measured from upright, one step of
//! dt = 0.05 s is (semi-implicit Euler, as Gymnasium writes it)
//!
//! ```text
//! θ̇' = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, −8, 8)      θ' = θ + θ̇'·dt
//! ```
//!
//! and the reward, computed on the state *before* the step, is
//! `−(normalize(θ)² + 0.1·θ̇² + 0.001·u²)`, so it lies in [−16.27, 0]. The observation is
//! (cos θ, sin θ, θ̇); a reset draws θ ~ U(−π, π), θ̇ ~ U(−1, 1); an episode is truncated (never
//! terminated) after 200 steps, as Gymnasium's `TimeLimit` wrapper does.

use crate::env::{Env, EnvError, EnvSpec, Step, check_len};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// Maximum torque, N·m.
pub const MAX_TORQUE: f64 = 2.0;
/// Maximum angular speed, rad/s.
pub const MAX_SPEED: f64 = 8.0;
/// Integration step, s.
pub const DT: f64 = 0.05;
/// Gravity, m/s² (Gymnasium's default `g=10.0`).
pub const GRAVITY: f64 = 10.0;
/// Gymnasium's `TimeLimit` for Pendulum-v1.
pub const MAX_EPISODE_STEPS: u32 = 200;
const MASS: f64 = 1.0;
const LENGTH: f64 = 1.0;

/// The pendulum environment.
pub struct Pendulum {
    rng: StdRng,
    theta: f64,
    theta_dot: f64,
    steps: u32,
    started: bool,
}

impl Pendulum {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            theta: 0.0,
            theta_dot: 0.0,
            steps: 0,
            started: false,
        }
    }

    /// The state (θ, θ̇).
    pub fn state(&self) -> (f64, f64) {
        (self.theta, self.theta_dot)
    }

    /// Sets the state (θ, θ̇), e.g. to replay a Gymnasium trajectory.
    pub fn set_state(&mut self, theta: f64, theta_dot: f64) {
        self.theta = theta;
        self.theta_dot = theta_dot;
        self.steps = 0;
        self.started = true;
    }

    fn write_observation(&self, observation: &mut [f32]) {
        observation[0] = self.theta.cos() as f32;
        observation[1] = self.theta.sin() as f32;
        observation[2] = self.theta_dot as f32;
    }
}

/// Gymnasium's `angle_normalize`: θ mapped to [−π, π) (Python's `%` is a floored modulo).
pub fn angle_normalize(theta: f64) -> f64 {
    (theta + PI).rem_euclid(2.0 * PI) - PI
}

impl Env for Pendulum {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(3, vec![-MAX_TORQUE as f32], vec![MAX_TORQUE as f32])
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", 3, observation.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        self.theta = self.rng.random_range(-PI..PI);
        self.theta_dot = self.rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.started = true;
        self.write_observation(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", 1, action.len())?;
        check_len("observation", 3, observation.len())?;
        if !self.started {
            return Err(EnvError::NotReset);
        }
        let u = f64::from(action[0]).clamp(-MAX_TORQUE, MAX_TORQUE);
        let (th, thdot) = (self.theta, self.theta_dot);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
        let accel = 3.0 * GRAVITY / (2.0 * LENGTH) * th.sin() + 3.0 / (MASS * LENGTH * LENGTH) * u;
        let new_thdot = (thdot + accel * DT).clamp(-MAX_SPEED, MAX_SPEED);
        self.theta = th + new_thdot * DT;
        self.theta_dot = new_thdot;
        self.steps += 1;
        self.write_observation(observation);
        Ok(Step {
            reward: -cost,
            terminated: false,
            truncated: self.steps >= MAX_EPISODE_STEPS,
        })
    }
}
