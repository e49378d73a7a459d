//! The whole-future optimum on per-axis linear models of the vehicle (docs/tracker.md, "What
//! limits tracking"): what a controller knowing the entire reference could at best score, per
//! model, with its commands within a bound.
//!
//! * [`VehicleModel::Attitude`] is the attitude-loop model of `AttitudeLqr` (position, velocity,
//!   tilt and the firmware's attitude integral per axis; `axis_model`, ZOH at the agent's step),
//!   driven by the tilt command's deviation from the model-inverting feed-forward τ_cʳ, with
//!   |τ_c| ≤ B. It takes the rate loop as ideal and drops the integral clamp, the thrust limit
//!   and the motor saturation (optimistic), and its acceleration is linear in the tilt, gτ (at
//!   30°: 5.14 m/s² where the vehicle reaches g tan 30° = 5.66). It is not a relaxation of the
//!   simulator, so its optimum is an estimate of the simulator's, not a bound on it.
//! * [`VehicleModel::Linearized`] is the same with the acceleration's slope by the tilt
//!   linearised along the reference (g / cos² τʳ for x, g / (cos² τʳ_y cos τʳ_x) for y):
//!   pessimistic where the bound binds, since tan is convex there.
//! * [`VehicleModel::Point`] is a lag-free point mass: the tilt is whatever is asked, altitude
//!   held, each axis ë = u − uʳ with uʳ = p̈ʳ + drag(ṗʳ) and |u| ≤ a_B; with a_B = g tan B / cos B
//!   every limit of the vehicle is kept or loosened, so its optimum bounds every controller that
//!   holds its tilt within ±B.
//!
//! Per trajectory and axis the optimum is the box QP of [`super::qp`] from rest on the reference,
//! the error sampled after every step as `eval tracker` samples it; the number reported is the
//! QP's certified lower bound, and its RMS over every step of every trajectory is what the
//! model's vehicle could at best score in `eval tracker`'s x, y columns.

use super::FloorError;
use super::qp::{Response, solve_box_qp};
use knotfly_envs::Env;
use knotfly_envs::env::EnvError;
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerTrajectory};
use knotfly_policies::riccati::zoh;
use knotfly_policies::tracker::attitude_lqr::{axis_model, reference_tilt_and_rate};
use nalgebra::{Matrix4, Vector4};
use rayon::prelude::*;
use serde::Serialize;

/// A per-axis error model e_{k+1} = A_k eₖ + B_k δₖ over a trajectory's steps (ZOH at the
/// agent's step), its output the position error e[0] after each step, from zero error.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisModel {
    steps: Vec<(Matrix4<f64>, Vector4<f64>)>,
}

impl AxisModel {
    /// The model of the given (A_k, B_k), one per step.
    pub fn new(steps: Vec<(Matrix4<f64>, Vector4<f64>)>) -> Self {
        Self { steps }
    }

    /// The lag-free point mass over `steps` steps of `dt`: (position, velocity) errors driven
    /// by the acceleration error.
    pub fn point_mass(dt: f64, steps: usize) -> Self {
        let mut a = Matrix4::identity();
        a[(0, 1)] = dt;
        let b = Vector4::new(0.5 * dt * dt, dt, 0.0, 0.0);
        Self::new(vec![(a, b); steps])
    }

    /// The attitude-loop model of `AttitudeLqr` (position, velocity, tilt, firmware integral)
    /// driven by the tilt command's error, its acceleration per radian of tilt `gains[k]` at
    /// step k (g in `AttitudeLqr`'s model).
    pub fn attitude_loop(cfg: &TrackerConfig, gains: &[f64]) -> Result<Self, FloorError> {
        let (a, b) = axis_model(&cfg.firmware);
        let steps = gains
            .iter()
            .map(|&gain| {
                let mut a = a.clone();
                a[(1, 2)] = gain;
                let (a, b) = zoh(&a, &b, cfg.step_dt())?;
                Ok((
                    Matrix4::from_iterator(a.iter().copied()),
                    Vector4::from_iterator(b.iter().copied()),
                ))
            })
            .collect::<Result<_, FloorError>>()?;
        Ok(Self::new(steps))
    }
}

impl Response for AxisModel {
    fn dim(&self) -> usize {
        self.steps.len()
    }

    /// The position errors e = G δ over the horizon (eₖ after step k, from zero error).
    fn forward(&self, delta: &[f64], out: &mut [f64]) {
        let mut e = Vector4::zeros();
        for ((o, d), (a, b)) in out.iter_mut().zip(delta).zip(&self.steps) {
            e = a * e + b * *d;
            *o = e[0];
        }
    }

    /// The adjoint w = Gᵀ r.
    fn adjoint(&self, r: &[f64], out: &mut [f64]) {
        let mut costate = Vector4::zeros();
        for j in (0..r.len()).rev() {
            let (a, b) = &self.steps[j];
            costate[0] += r[j];
            out[j] = b.dot(&costate);
            costate = a.transpose() * costate;
        }
    }
}

/// The vehicle a model optimum is taken for (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleModel {
    /// The lag-free point mass; its bound is on the acceleration, a_B = g tan B / cos B.
    Point,
    /// The attitude-loop model, g per radian of tilt (`AttitudeLqr`'s).
    Attitude,
    /// The attitude-loop model, its acceleration per radian linearised along the reference.
    Linearized,
}

impl VehicleModel {
    /// The box on the model's input for tilt commands within ±`tilt` rad: the tilt itself, or
    /// the point mass's a_B.
    pub fn input_limit(self, tilt: f64) -> f64 {
        match self {
            Self::Point => GRAVITY * tilt.tan() / tilt.cos(),
            Self::Attitude | Self::Linearized => tilt,
        }
    }

    /// What the reference needs over each of `steps` steps, per axis, its drag
    /// (`drag_per_mass`) included — the point mass's uʳ at the step's middle, or the attitude
    /// loop's model-inverting tilt command τ_cʳ (the attitude-model LQR's feed-forward) — and
    /// the two axes' error models.
    pub fn need_and_models(
        self,
        cfg: &TrackerConfig,
        trajectory: &TrackerTrajectory,
        steps: usize,
        drag_per_mass: f64,
    ) -> Result<(Vec<[f64; 2]>, [AxisModel; 2]), FloorError> {
        let dt = cfg.step_dt();
        if self == Self::Point {
            let need = (0..steps)
                .map(|k| {
                    let r = trajectory.reference((k as f64 + 0.5) * dt)?;
                    let drag = r.velocity * (drag_per_mass * r.velocity.norm());
                    Ok([r.acceleration.x + drag.x, r.acceleration.y + drag.y])
                })
                .collect::<Result<_, FloorError>>()?;
            return Ok((need, [0, 1].map(|_| AxisModel::point_mass(dt, steps))));
        }
        let (kp, ki) = (cfg.firmware.attitude_kp, cfg.firmware.attitude_ki);
        let mut integral = [0.0; 2];
        let mut gains = [Vec::new(), Vec::new()];
        let need = (0..steps)
            .map(|k| {
                let (tilt, rate) =
                    reference_tilt_and_rate(trajectory, k as f64 * dt, drag_per_mass)?;
                // Holding altitude, a_x = g tan θ and a_y = g tan(−φ)/cos θ at yaw 0: their
                // slopes by the axis's tilt.
                let (x, y) = match self {
                    Self::Linearized => {
                        let (cx, cy) = (tilt[0].cos(), tilt[1].cos());
                        (GRAVITY / (cx * cx), GRAVITY / (cy * cy * cx))
                    }
                    _ => (GRAVITY, GRAVITY),
                };
                gains[0].push(x);
                gains[1].push(y);
                Ok([0, 1].map(|axis| {
                    let u = tilt[axis] + (rate[axis] - ki * integral[axis]) / kp;
                    integral[axis] += dt * (u - tilt[axis]);
                    u
                }))
            })
            .collect::<Result<_, FloorError>>()?;
        let [gx, gy] = gains;
        Ok((
            need,
            [
                AxisModel::attitude_loop(cfg, &gx)?,
                AxisModel::attitude_loop(cfg, &gy)?,
            ],
        ))
    }
}

/// The settings of a model optimum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelSettings {
    pub vehicle: VehicleModel,
    /// The tilt command bound B, rad.
    pub tilt_limit: f64,
    /// Whether the reference's drag is in its need (on for the floor).
    pub drag: bool,
    /// FISTA iterations per QP.
    pub iterations: usize,
}

/// One trajectory's model optimum per axis: ½ Σ e² bounded and reached, over `steps` steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelOptimum {
    pub bound: [f64; 2],
    pub reached: [f64; 2],
    pub steps: usize,
}

/// The model optimum on trajectory `episode` of run `seed` (the trajectory `eval tracker`
/// flies as its episode `episode`).
pub fn model_optimum(
    cfg: &TrackerConfig,
    seed: u64,
    episode: u64,
    settings: &ModelSettings,
) -> Result<ModelOptimum, FloorError> {
    let mut env = TrackerEnv::new(cfg.clone(), 0)?;
    let mut obs = vec![0f32; cfg.observation_dim()];
    env.reset(Some(derive(seed, episode)), &mut obs)?;
    let trajectory = env.trajectory().cloned().ok_or(EnvError::NotReset)?;
    let steps = env.episode_steps().ok_or(EnvError::NotReset)? as usize;
    let drag_per_mass = if settings.drag {
        cfg.vehicle.drag_constant() / cfg.vehicle.mass
    } else {
        0.0
    };
    let (need, models) =
        settings
            .vehicle
            .need_and_models(cfg, &trajectory, steps, drag_per_mass)?;
    let limit = settings.vehicle.input_limit(settings.tilt_limit);
    let mut optimum = ModelOptimum {
        bound: [0.0; 2],
        reached: [0.0; 2],
        steps,
    };
    for axis in 0..2 {
        let lo: Vec<f64> = need.iter().map(|u| -limit - u[axis]).collect();
        let hi: Vec<f64> = need.iter().map(|u| limit - u[axis]).collect();
        let solution = solve_box_qp(
            &models[axis],
            &vec![0.0; steps],
            &lo,
            &hi,
            settings.iterations,
        )?;
        optimum.bound[axis] = solution.bound;
        optimum.reached[axis] = solution.value;
    }
    Ok(optimum)
}

/// A model optimum over many trajectories, as RMS position errors over every step of every
/// trajectory (the steps `eval tracker` counts for a flight to the end).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelBound {
    /// The certified lower bound on the model's RMS x, y error, cm.
    pub x_cm: f64,
    pub y_cm: f64,
    /// The RMS the QP's solution reaches on the model, cm (the optimum lies between).
    pub reached_x_cm: f64,
    pub reached_y_cm: f64,
    /// Trajectories on which the bound binds (the model cannot track them exactly).
    pub binding: u64,
}

impl ModelBound {
    /// The RMS of the per-trajectory optima.
    pub fn new(optima: &[ModelOptimum]) -> Self {
        let steps: usize = optima.iter().map(|e| e.steps).sum();
        // RMS in cm from the per-trajectory ½ Σ e².
        let rms = |half_squares: &dyn Fn(&ModelOptimum) -> f64| {
            (optima.iter().map(|e| 2.0 * half_squares(e)).sum::<f64>() / steps.max(1) as f64).sqrt()
                * 100.0
        };
        Self {
            x_cm: rms(&|e| e.bound[0]),
            y_cm: rms(&|e| e.bound[1]),
            reached_x_cm: rms(&|e| e.reached[0]),
            reached_y_cm: rms(&|e| e.reached[1]),
            binding: optima
                .iter()
                .filter(|e| e.reached[0] + e.reached[1] > 1e-12)
                .count() as u64,
        }
    }
}

/// The model optimum on the first `episodes` trajectories of run `seed`, in parallel, collected
/// in episode order (independent of the thread count).
pub fn model_bound(
    cfg: &TrackerConfig,
    seed: u64,
    episodes: u64,
    settings: &ModelSettings,
) -> Result<ModelBound, FloorError> {
    let optima: Vec<ModelOptimum> = (0..episodes)
        .into_par_iter()
        .map(|episode| model_optimum(cfg, seed, episode, settings))
        .collect::<Result<_, _>>()?;
    Ok(ModelBound::new(&optima))
}
