//! The tracking environment (thesis §4.4, docs/tracker.md): every 10 ms the agent commands roll and
//! pitch; the firmware loops ([`super::firmware`]) and the rigid body ([`super::dynamics`]) run
//! at 1 kHz in between; the vehicle must follow a random feasible trajectory
//! ([`super::trajectories`]) at 1 m.
//!
//! **Observation** of the `thesis` preset (4.20)–(4.21), 9 numbers in SI units (the PPO engine's
//! running normalisation scales them for the network); the `default` preset's is in
//! [`super::observation`], which builds both ([`TrackerConfig::observation_dim`] gives the length):
//! `[Pₓ−x, P_y−y, Ṗₓ−ẋ, Ṗ_y−ẏ, Δφ_cmd, Δθ_cmd, x, y, z]` — position errors (m), world-frame
//! velocity errors (m/s; the thesis writes the body velocities u, v, which at yaw 0 and small tilt
//! are the same), the difference of the last two actions A(t−1) − A(t−2) (rad), and the position.
//!
//! **Action** `[φ_cmd, θ_cmd]` in radians, clipped to ±[`TrackerConfig::action_limit`]
//! (non-finite components count as 0); yaw command 0 (§4.1), altitude command the trajectory's.
//!
//! **Reward (4.22)** as docs/tracker.md fixes it: r = Σᵢ (2 exp(−αᵢ |Ωᵢ|) − 1), αᵢ = ln 2 / thresholdᵢ,
//! over the four errors and the action rate ‖A(t) − A(t−1)‖/Δt in deg/s: each term is in (−1, 1]
//! and positive exactly when its error is below Table 4.2's threshold.
//!
//! **Termination.** Leaving 0 < x < 4, 0 < y < 4, 0 < z < 2 m (or a tilt beyond
//! [`TrackerConfig::max_tilt`], or a non-finite state) gives reward −100 for that step and ends
//! the episode (`terminated`). **Truncation**: the step on which t reaches the trajectory's
//! duration T is `truncated` (the agent is then bootstrapped with V(final observation)).
//!
//! **Plant mismatch** ([`super::mismatch`], none by default): the vehicle flown may differ from
//! the nominal one, receive its commands late, have lagging motors, or be seen through noise
//! ([`TrackerEnv::measured_snapshot`]); rewards and terminations use the true state.
//!
//! Everything is a function of the seed passed to [`Env::reset`].

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use super::dynamics::{RigidBodyState, VehicleParams, rk4_step};
use super::firmware::{Firmware, Setpoint, TICK_HZ};
use super::observation::{TrackerSnapshot, write_observation};
use super::references::{ReferenceSource, Schedule};
use super::trajectories::{
    FlightEnvelope, TrackerTrajectory, feasible_duration, random_trajectory,
};
use super::{TrackerConfig, TrackerConfigError};
use crate::bspline::{BSpline, Point, Trajectory};
use crate::env::{Env, EnvError, EnvSpec, Step, check_len};

/// Length of the action vector.
pub const ACTION_DIM: usize = 2;

/// The action the vehicle receives for a commanded one: each component clipped to ±`limit`,
/// a non-finite component replaced by 0 (level).
pub fn applied_action(action: [f64; 2], limit: f64) -> [f64; 2] {
    action.map(|a| {
        if a.is_finite() {
            a.clamp(-limit, limit)
        } else {
            0.0
        }
    })
}

#[derive(Clone)]
struct Episode {
    trajectory: TrackerTrajectory,
    body: RigidBodyState,
    firmware: Firmware,
    tick: u64,
    step: u64,
    last_steps: u64,
    /// A(t−1) and A(t−2).
    actions: [[f64; 2]; 2],
    over: bool,
    /// Commands on their way to the vehicle, oldest first (a command latency).
    in_flight: VecDeque<[f64; 2]>,
    /// The motors' lagged PWMs (a motor lag).
    motors: Option<[f64; 4]>,
    /// The stream of observation noise and the current sample (position, velocity), when the
    /// state is seen through noise.
    noise: Option<(StdRng, [f64; 6])>,
    /// This episode's box (the configuration's, or its schedule's).
    arena: [f64; 3],
    /// Replanned references still to come, in time order ([`super::references`]).
    pending: VecDeque<(f64, TrackerTrajectory)>,
}

impl Episode {
    /// Draws the observation noise of the current step.
    fn draw_noise(&mut self, mismatch: &super::PlantMismatch) {
        if let Some((rng, sample)) = self.noise.as_mut() {
            for (k, x) in sample.iter_mut().enumerate() {
                let sigma = if k < 3 {
                    mismatch.position_noise_m
                } else {
                    mismatch.velocity_noise_mps
                };
                *x = sigma * rng.sample::<f64, _>(StandardNormal);
            }
        }
    }
}

/// The tracker as an RL environment. A clone continues the same episode from the same state
/// (for planning ahead from it).
#[derive(Clone)]
pub struct TrackerEnv {
    cfg: TrackerConfig,
    /// The vehicle flown: `cfg.vehicle` under `cfg.plant`.
    plant: VehicleParams,
    envelope: FlightEnvelope,
    rng: StdRng,
    episode: Option<Episode>,
    /// Where episodes draw their references when not from the random splines.
    references: Option<Arc<dyn ReferenceSource>>,
}

impl TrackerEnv {
    /// A validated environment whose RNG starts from `seed`.
    pub fn new(cfg: TrackerConfig, seed: u64) -> Result<Self, TrackerConfigError> {
        cfg.validate()?;
        Ok(Self {
            envelope: FlightEnvelope::of(&cfg.vehicle),
            plant: cfg.plant.plant(&cfg.vehicle),
            cfg,
            rng: StdRng::seed_from_u64(seed),
            episode: None,
            references: None,
        })
    }

    /// The environment drawing every episode's references from `source` instead of the random
    /// splines of [`super::trajectories`] ([`super::references`]).
    pub fn with_references(mut self, source: Arc<dyn ReferenceSource>) -> Self {
        self.references = Some(source);
        self
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.cfg
    }

    /// The current episode's trajectory (after a reset).
    pub fn trajectory(&self) -> Option<&TrackerTrajectory> {
        self.episode.as_ref().map(|e| &e.trajectory)
    }

    /// Agent steps in the current episode: ⌈T / Δt⌉.
    pub fn episode_steps(&self) -> Option<u64> {
        self.episode.as_ref().map(|e| e.last_steps)
    }

    /// The state at the current step as the controllers see it: [`TrackerEnv::snapshot`] with
    /// the observation noise of a noisy plant (position and world velocity; the body velocity
    /// follows), the true state otherwise.
    pub fn measured_snapshot(&self) -> Option<TrackerSnapshot> {
        let mut s = self.snapshot()?;
        if let Some((_, n)) = self.episode.as_ref().and_then(|e| e.noise.as_ref()) {
            s.body.position += Vector3::new(n[0], n[1], n[2]);
            s.velocity += Vector3::new(n[3], n[4], n[5]);
            s.body.body_velocity = s.body.world_to_body() * s.velocity;
        }
        Some(s)
    }

    /// The state at the current step (after a reset).
    pub fn snapshot(&self) -> Option<TrackerSnapshot> {
        let e = self.episode.as_ref()?;
        let time = e.step as f64 * self.cfg.step_dt();
        let reference = e.trajectory.reference(time).ok()?;
        Some(TrackerSnapshot {
            time,
            body: e.body,
            velocity: e.body.world_velocity(),
            reference,
            last_action: e.actions[0],
        })
    }

    /// Starts an episode on a given trajectory from a given vehicle state, the firmware at rest
    /// at hover and the action history zero. Writes the first observation.
    pub fn reset_with(
        &mut self,
        trajectory: TrackerTrajectory,
        body: RigidBodyState,
        observation: &mut [f32],
    ) -> Result<(), EnvError> {
        check_len("observation", self.cfg.observation_dim(), observation.len())?;
        let last_steps = self.steps_for(&trajectory);
        let plant = &self.cfg.plant;
        let firmware = Firmware::new(self.cfg.vehicle.clone(), self.cfg.firmware.clone());
        // The nominal plant draws nothing more from the stream.
        let noise = plant
            .has_noise()
            .then(|| (StdRng::seed_from_u64(self.rng.random()), [0.0; 6]));
        let mut episode = Episode {
            trajectory,
            body,
            motors: (plant.motor_lag_s > 0.0).then(|| firmware.pwm()),
            firmware,
            tick: 0,
            step: 0,
            last_steps,
            actions: [[0.0; 2]; 2],
            over: false,
            in_flight: std::iter::repeat_n([0.0; 2], plant.latency_steps as usize).collect(),
            noise,
            arena: self.cfg.arena,
            pending: VecDeque::new(),
        };
        episode.draw_noise(plant);
        self.episode = Some(episode);
        self.write_observation(observation);
        Ok(())
    }

    /// Replaces the trajectory the current episode follows (a replanned reference of the same
    /// clock: the episode's time runs on), keeping the vehicle, the firmware and the action
    /// history, and writes the observation against the new trajectory. Before a reset it is
    /// [`EnvError::NotReset`].
    pub fn replace_trajectory(
        &mut self,
        trajectory: TrackerTrajectory,
        observation: &mut [f32],
    ) -> Result<(), EnvError> {
        check_len("observation", self.cfg.observation_dim(), observation.len())?;
        let steps = self.steps_for(&trajectory);
        let e = self.episode.as_mut().ok_or(EnvError::NotReset)?;
        e.last_steps = steps;
        e.trajectory = trajectory;
        self.write_observation(observation);
        Ok(())
    }

    /// Agent steps that fly `trajectory`: ⌈T / Δt⌉, at least 1.
    fn steps_for(&self, trajectory: &TrackerTrajectory) -> u64 {
        ((trajectory.duration() / self.cfg.step_dt() - 1e-9).ceil() as u64).max(1)
    }

    fn write_observation(&self, out: &mut [f32]) {
        let (Some(s), Some(e)) = (self.measured_snapshot(), self.episode.as_ref()) else {
            return;
        };
        // A reference that cannot be evaluated (never for a validated configuration) leaves the
        // preview as it was; the snapshot above already needed the reference now.
        let _ = write_observation(self.cfg.preset, &s, e.actions[1], &e.trajectory, out);
    }

    /// The area's diagonal at the feasible speed: the trajectory of last resort.
    fn fallback_trajectory(&self) -> Option<TrackerTrajectory> {
        let t = &self.cfg.trajectory;
        let (lo, hi) = (
            Point::new(t.area_min, t.area_min),
            Point::new(t.area_max, t.area_max),
        );
        let spline = BSpline::straight_line(t.degree, t.degree + 1, lo, hi).ok()?;
        let envelope = self.envelope.with_tilt_limit(t.tilt_limit);
        let duration = feasible_duration(&spline, &envelope, t.limit_fraction).ok()?;
        Some(TrackerTrajectory {
            path: Trajectory::new(spline, duration).ok()?,
            altitude: t.altitude,
        })
    }

    /// Reward (4.22) of errors `errors` and action rate `action_rate_deg_s` (module docs).
    pub fn reward(&self, errors: &[f64; 4], action_rate_deg_s: f64) -> f64 {
        let t = &self.cfg.thresholds;
        let thresholds = [t.position, t.position, t.velocity, t.velocity];
        errors
            .iter()
            .zip(thresholds)
            .map(|(e, th)| reward_term(*e, th))
            .sum::<f64>()
            + reward_term(action_rate_deg_s, t.action_rate_deg_s)
    }

    /// Whether `position` is strictly inside the box 0 < x < 4, 0 < y < 4, 0 < z < 2 (the
    /// configuration's; the current episode's when its schedule gave one).
    pub fn in_arena(&self, position: &Vector3<f64>) -> bool {
        let arena = self.episode.as_ref().map_or(self.cfg.arena, |e| e.arena);
        (0..3).all(|i| position[i] > 0.0 && position[i] < arena[i])
    }

    /// Starts an episode on `schedule` ([`super::references`]).
    fn reset_on(&mut self, schedule: Schedule, observation: &mut [f32]) -> Result<(), EnvError> {
        self.reset_with(schedule.first, schedule.start, observation)?;
        if let Some(e) = self.episode.as_mut() {
            e.arena = [schedule.arena[0], schedule.arena[1], self.cfg.arena[2]];
            e.pending = schedule.replans.into();
        }
        Ok(())
    }

    /// Follows the replanned references whose time has come (before the observation of the
    /// step is written).
    fn follow_replans(&mut self) {
        let dt = self.cfg.step_dt();
        let Some(e) = self.episode.as_mut() else {
            return;
        };
        let now = e.step as f64 * dt;
        while e.pending.front().is_some_and(|(t, _)| *t <= now + 1e-9) {
            if let Some((_, trajectory)) = e.pending.pop_front() {
                e.trajectory = trajectory;
            }
        }
    }
}

/// One term of (4.22): 2 exp(−α |Ω|) − 1 with α = ln 2 / threshold; positive exactly when
/// |Ω| < threshold.
pub fn reward_term(value: f64, threshold: f64) -> f64 {
    let alpha = std::f64::consts::LN_2 / threshold;
    2.0 * (-alpha * value.abs()).exp() - 1.0
}

impl Env for TrackerEnv {
    fn spec(&self) -> EnvSpec {
        let a = self.cfg.action_limit as f32;
        EnvSpec::continuous(
            self.cfg.observation_dim(),
            vec![-a; ACTION_DIM],
            vec![a; ACTION_DIM],
        )
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", self.cfg.observation_dim(), observation.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        if let Some(source) = self.references.clone() {
            for _ in 0..16 {
                if let Some(schedule) = source.draw(self.rng.random()) {
                    return self.reset_on(schedule, observation);
                }
            }
        }
        // A validated configuration always yields a valid spline; should a draw fail anyway,
        // redraw a few times and then fly the diagonal of the area rather than panic.
        let mut drawn = None;
        for _ in 0..16 {
            if let Ok(t) = random_trajectory(&self.cfg.trajectory, &self.envelope, &mut self.rng) {
                drawn = Some(t);
                break;
            }
        }
        let trajectory = match drawn {
            Some(t) => t,
            None => self.fallback_trajectory().ok_or(EnvError::NotReset)?,
        };
        let start = trajectory
            .reference(0.0)
            .map(|r| r.position)
            .unwrap_or_else(|_| Vector3::new(0.0, 0.0, trajectory.altitude));
        self.reset_with(trajectory, RigidBodyState::at_rest(start), observation)
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", ACTION_DIM, action.len())?;
        check_len("observation", self.cfg.observation_dim(), observation.len())?;
        let limit = self.cfg.action_limit;
        let dt = self.cfg.step_dt();
        let applied = applied_action([f64::from(action[0]), f64::from(action[1])], limit);
        let cfg = &self.cfg;
        let plant = &self.plant;
        let e = match self.episode.as_mut() {
            Some(e) if !e.over => e,
            _ => return Err(EnvError::NotReset),
        };
        // A command latency delivers the command sent that many steps before.
        let received = match e.in_flight.pop_front() {
            Some(late) => {
                e.in_flight.push_back(applied);
                late
            }
            None => applied,
        };
        let setpoint = Setpoint {
            roll: received[0],
            pitch: received[1],
            yaw: 0.0,
            altitude: e.trajectory.altitude,
        };
        let h = 1.0 / TICK_HZ as f64;
        let lag = 1.0 - (-h / cfg.plant.motor_lag_s).exp();
        for _ in 0..cfg.ticks_per_step {
            let mut pwm = e.firmware.tick(e.tick, &e.body, &setpoint);
            if let Some(motors) = e.motors.as_mut() {
                for (m, p) in motors.iter_mut().zip(pwm) {
                    *m += (p - *m) * lag;
                }
                pwm = *motors;
            }
            e.body = rk4_step(plant, &e.body, &pwm, h);
            e.tick += 1;
        }
        e.step += 1;
        e.actions = [applied, e.actions[0]];
        let rate = Vector2::new(applied[0] - e.actions[1][0], applied[1] - e.actions[1][1])
            .norm()
            .to_degrees()
            / dt;
        let body = e.body;
        let truncated = e.step >= e.last_steps;
        let lost = !body.is_finite()
            || body.euler.x.abs() > cfg.max_tilt
            || body.euler.y.abs() > cfg.max_tilt;
        let terminated = lost || !self.in_arena(&body.position);
        let reward = if terminated {
            self.cfg.termination_reward
        } else {
            let errors = self.snapshot().map(|s| s.errors()).unwrap_or([f64::MAX; 4]);
            self.reward(&errors, rate)
        };
        if let Some(e) = self.episode.as_mut() {
            e.over = terminated || truncated;
            e.draw_noise(&self.cfg.plant);
        }
        self.follow_replans();
        self.write_observation(observation);
        Ok(Step {
            reward,
            terminated,
            truncated: truncated && !terminated,
        })
    }
}
