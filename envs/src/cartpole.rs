//! Gymnasium's `CartPole-v1`, exactly: the discrete-action sanity task (Barto, Sutton & Anderson
//! 1983; Gymnasium's `classic_control/cartpole.py`).
//!
//! A pole of mass m = 0.1 kg and half-length l = 0.5 m is hinged on a cart of mass M = 1 kg that
//! moves on a frictionless track under gravity g = 9.8 m/s². The action is discrete, `Discrete(2)`:
//! index 0 pushes the cart left, 1 right, with F = ∓10 N (passed to [`Env::step`] as `[0.0]` or
//! `[1.0]`). With the state (x, ẋ, θ, θ̇), θ from upright, one step of τ = 0.02 s is
//! (Florian 2007, "Correct equations for the dynamics of the cart-pole system", as Gymnasium
//! writes them)
//!
//! ```text
//! temp = (F + m l θ̇² sin θ) / (M + m)
//! θ̈   = (g sin θ − cos θ · temp) / (l (4/3 − m cos²θ / (M + m)))
//! ẍ   = temp − m l θ̈ cos θ / (M + m)
//! ```
//!
//! integrated by explicit Euler (Gymnasium's default `kinematics_integrator = "euler"`): the
//! positions advance with the *old* velocities, x' = x + τẋ, ẋ' = ẋ + τẍ, θ' = θ + τθ̇,
//! θ̇' = θ̇ + τθ̈. The reward is 1 for every step, the terminating one included. The episode
//! terminates when |x'| > 2.4 m or |θ'| > 12° (2π·12/360 rad) and is truncated after 500 steps,
//! as Gymnasium's `TimeLimit` does for v1. A reset draws all four state components from
//! U(−0.05, 0.05). The state is f64 (Gymnasium 1.x keeps it float64), the observation is the
//! state rounded to f32. Stepping a terminated episode before the next reset is an error
//! (Gymnasium calls it undefined behaviour and warns).

use crate::env::{Env, EnvError, EnvSpec, Step, check_len, discrete_index};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Gravity, m/s².
pub const GRAVITY: f64 = 9.8;
/// Cart mass, kg.
pub const MASS_CART: f64 = 1.0;
/// Pole mass, kg.
pub const MASS_POLE: f64 = 0.1;
/// Half the pole's length, m.
pub const HALF_LENGTH: f64 = 0.5;
/// Magnitude of the push, N.
pub const FORCE_MAG: f64 = 10.0;
/// Integration step, s.
pub const TAU: f64 = 0.02;
/// |x| beyond this terminates the episode, m.
pub const X_THRESHOLD: f64 = 2.4;
/// |θ| beyond this terminates the episode: 12°, written as Gymnasium does, rad.
pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// Gymnasium's `TimeLimit` for CartPole-v1.
pub const MAX_EPISODE_STEPS: u32 = 500;
/// A reset draws each state component from U(−RESET_BOUND, RESET_BOUND).
pub const RESET_BOUND: f64 = 0.05;
/// The number of actions (push left, push right).
pub const ACTIONS: usize = 2;

/// The cart-pole environment.
pub struct CartPole {
    rng: StdRng,
    /// (x, ẋ, θ, θ̇).
    state: [f64; 4],
    steps: u32,
    /// Reset and not terminated since.
    running: bool,
}

impl CartPole {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            state: [0.0; 4],
            steps: 0,
            running: false,
        }
    }

    /// The state (x, ẋ, θ, θ̇).
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Sets the state and starts a fresh episode from it, e.g. to replay a Gymnasium trajectory.
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.steps = 0;
        self.running = true;
    }

    fn write_observation(&self, observation: &mut [f32]) {
        for (o, &s) in observation.iter_mut().zip(&self.state) {
            *o = s as f32;
        }
    }
}

/// One Euler step of τ from `state` under the push of `action` (0 left, 1 right).
pub fn euler_step(state: [f64; 4], action: usize) -> [f64; 4] {
    let [x, x_dot, theta, theta_dot] = state;
    let force = if action == 1 { FORCE_MAG } else { -FORCE_MAG };
    let (sin, cos) = (theta.sin(), theta.cos());
    let total_mass = MASS_POLE + MASS_CART;
    let polemass_length = MASS_POLE * HALF_LENGTH;
    let temp = (force + polemass_length * theta_dot * theta_dot * sin) / total_mass;
    let theta_acc = (GRAVITY * sin - cos * temp)
        / (HALF_LENGTH * (4.0 / 3.0 - MASS_POLE * cos * cos / total_mass));
    let x_acc = temp - polemass_length * theta_acc * cos / total_mass;
    [
        x + TAU * x_dot,
        x_dot + TAU * x_acc,
        theta + TAU * theta_dot,
        theta_dot + TAU * theta_acc,
    ]
}

impl Env for CartPole {
    fn spec(&self) -> EnvSpec {
        EnvSpec::discrete(4, ACTIONS)
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", 4, observation.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        for s in &mut self.state {
            *s = self.rng.random_range(-RESET_BOUND..RESET_BOUND);
        }
        self.steps = 0;
        self.running = true;
        self.write_observation(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        let action = discrete_index(action, ACTIONS)?;
        check_len("observation", 4, observation.len())?;
        if !self.running {
            return Err(EnvError::NotReset);
        }
        self.state = euler_step(self.state, action);
        self.steps += 1;
        let [x, _, theta, _] = self.state;
        let terminated = !(-X_THRESHOLD..=X_THRESHOLD).contains(&x)
            || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta);
        self.running = !terminated;
        self.write_observation(observation);
        Ok(Step {
            reward: 1.0,
            terminated,
            truncated: self.steps >= MAX_EPISODE_STEPS,
        })
    }
}
