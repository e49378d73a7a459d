//! An experiment (README "Tracker", "What limits tracking"): how well *any* controller could
//! track `eval tracker`'s trajectories with its commands within ±B (30° in the thesis), given the
//! whole future trajectory in advance. Two models of the vehicle:
//!
//! * **`point`: a lag-free point mass.** The tilt is whatever is asked, instantly; altitude held
//!   exactly; drag met along the reference. Holding altitude, the acceleration along one axis is
//!   g tan θ (x) or g tan φ / cos θ (y), so a tilt within ±B allows at most a_B = g tan B / cos B
//!   per axis (6.54 m/s² at 30°; the thrust limit is dropped). Each axis obeys ë = u − uʳ
//!   (uʳ = p̈ʳ + drag(ṗʳ), what the reference needs), |u| ≤ a_B. Every limit of the real vehicle
//!   is kept or loosened, so this optimum bounds every controller that holds its tilt within ±B.
//! * **`attitude`: the attitude-loop model** of `AttitudeLqr` (position, velocity, tilt and the
//!   firmware's attitude integral per axis; `axis_model`, ZOH at 100 Hz), driven by the tilt
//!   command's deviation from the model-inverting feed-forward τ_cʳ (drag included), with
//!   |τ_c| ≤ B (the firmware's integral clamp and the thrust limit dropped). Linear, so
//!   the model's acceleration at tilt τ is gτ (at 30°: 5.14 m/s², where the vehicle reaches
//!   g tan 30° = 5.66): B = 38.2° gives the model the vehicle's a_B of 30°.
//!
//! **The QP.** Per trajectory and axis, δ held over each 10 ms step, the error sampled after every
//! step as `eval tracker` samples it, from rest on the reference: min ½ Σₖ eₖ² (position only)
//! over the box, by FISTA with adaptive restart. The number reported is a *certified* lower bound on the QP's optimum by Lagrangian duality at the scaled residual
//! y = s r̂: g(y) = −½‖y‖² + Σⱼ min(wⱼ loⱼ, wⱼ hiⱼ), w = Gᵀy, with G mapping δ to the errors;
//! the value reached is printed beside it. The RMS over every step of every trajectory then
//! bounds the x, y columns of `eval tracker` for the model's vehicle.
//!
//!     cargo run --release -p knotfly-training --example tracker_bound -- \
//!         [episodes 500] [seed 1] [bound B, deg 30] [QP iterations 20000] \
//!         [model point|attitude] [drag in the reference's need 1|0]

use knotfly_envs::Env;
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{OBSERVATION_DIM, TrackerConfig, TrackerEnv};
use knotfly_policies::riccati::zoh;
use knotfly_policies::tracker::attitude_lqr::{axis_model, reference_tilt_and_rate};
use nalgebra::{Matrix4, Vector4};
use rayon::prelude::*;

/// A per-axis error model e_{k+1} = A eₖ + B δₖ, position error e[0] (ZOH at the agent's step).
struct Model {
    a: Matrix4<f64>,
    b: Vector4<f64>,
}

impl Model {
    /// The lag-free point mass: (position, velocity) errors driven by the acceleration error.
    fn point_mass(dt: f64) -> Self {
        let mut a = Matrix4::identity();
        a[(0, 1)] = dt;
        Self {
            a,
            b: Vector4::new(0.5 * dt * dt, dt, 0.0, 0.0),
        }
    }

    /// The attitude-loop model of `AttitudeLqr` (position, velocity, tilt, firmware integral)
    /// driven by the tilt command's error.
    fn attitude_loop(cfg: &TrackerConfig) -> Result<Self, Box<dyn std::error::Error>> {
        let (a, b) = axis_model(&cfg.firmware);
        let (a, b) = zoh(&a, &b, cfg.step_dt())?;
        Ok(Self {
            a: Matrix4::from_iterator(a.iter().copied()),
            b: Vector4::from_iterator(b.iter().copied()),
        })
    }

    /// The position errors e = G δ over the horizon (eₖ after step k, from zero error).
    fn forward(&self, delta: &[f64], out: &mut [f64]) {
        let mut e = Vector4::zeros();
        for (o, d) in out.iter_mut().zip(delta) {
            e = self.a * e + self.b * *d;
            *o = e[0];
        }
    }

    /// The adjoint w = Gᵀ r.
    fn adjoint(&self, r: &[f64], out: &mut [f64]) {
        let mut costate = Vector4::zeros();
        for j in (0..r.len()).rev() {
            costate[0] += r[j];
            out[j] = self.b.dot(&costate);
            costate = self.a.transpose() * costate;
        }
    }
}

/// min ½‖G δ‖² over the box lo ≤ δ ≤ hi: a certified lower bound on the optimum and the value
/// reached.
fn solve(model: &Model, lo: &[f64], hi: &[f64], iterations: usize) -> (f64, f64) {
    let n = lo.len();
    let project = |j: usize, v: f64| v.clamp(lo[j], hi[j]);
    let (mut r, mut w) = (vec![0.0; n], vec![0.0; n]);
    // ‖G‖² by power iteration.
    let mut x = vec![1.0; n];
    let mut lipschitz = 0.0;
    for _ in 0..100 {
        model.forward(&x, &mut r);
        model.adjoint(&r, &mut w);
        let norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        lipschitz = norm / x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x = w.iter().map(|v| v / norm).collect();
    }
    let step = 1.0 / (1.01 * lipschitz);
    let objective = |delta: &[f64], r: &mut [f64]| {
        model.forward(delta, r);
        0.5 * r.iter().map(|v| v * v).sum::<f64>()
    };
    let mut x: Vec<f64> = (0..n).map(|j| project(j, 0.0)).collect();
    let mut y = x.clone();
    let mut t = 1.0f64;
    let mut value = objective(&x, &mut r);
    for _ in 0..iterations {
        model.forward(&y, &mut r);
        model.adjoint(&r, &mut w);
        let next: Vec<f64> = (0..n).map(|j| project(j, y[j] - step * w[j])).collect();
        let next_value = objective(&next, &mut r);
        if next_value > value {
            // Adaptive restart (O'Donoghue & Candès): drop the momentum.
            t = 1.0;
            y = x.clone();
            continue;
        }
        let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        y = (0..n)
            .map(|j| next[j] + (t - 1.0) / t_next * (next[j] - x[j]))
            .collect();
        x = next;
        value = next_value;
        t = t_next;
    }
    // Dual bound at y = s r̂, s maximising g.
    let primal = objective(&x, &mut r);
    model.adjoint(&r, &mut w);
    // g(s r̂) = −½ s² ‖r̂‖² + s Σⱼ min(ŵⱼ loⱼ, ŵⱼ hiⱼ), maximised over s ≥ 0.
    let linear: f64 = (0..n).map(|j| (w[j] * lo[j]).min(w[j] * hi[j])).sum();
    let squared: f64 = r.iter().map(|v| v * v).sum();
    let dual = if linear > 0.0 && squared > 0.0 {
        linear * linear / (2.0 * squared)
    } else {
        0.0
    };
    (dual, primal)
}

type AnyError = Box<dyn std::error::Error + Send + Sync>;

/// One trajectory's result per axis: ½ Σ e² bounded and reached, over `steps` steps.
struct Optimum {
    bound: [f64; 2],
    reached: [f64; 2],
    steps: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let number = |i: usize, default: f64| {
        args.get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(default)
    };
    let episodes = number(1, 500.0) as u64;
    let seed = number(2, 1.0) as u64;
    let tilt = number(3, 30.0).to_radians();
    let iterations = number(4, 20000.0) as usize;
    let cfg = TrackerConfig::thesis();
    let dt = cfg.step_dt();
    let attitude = match args.get(5).map_or("point", String::as_str) {
        "point" => false,
        "attitude" => true,
        other => return Err(format!("model `{other}`: expected `point` or `attitude`").into()),
    };
    let (model, limit) = if attitude {
        (Model::attitude_loop(&cfg)?, tilt)
    } else {
        (Model::point_mass(dt), GRAVITY * tilt.tan() / tilt.cos())
    };
    let (kp, ki) = (cfg.firmware.attitude_kp, cfg.firmware.attitude_ki);
    // The reference's drag in its need: on (1) or off (0).
    let drag_per_mass = number(6, 1.0) * cfg.vehicle.drag_constant() / cfg.vehicle.mass;
    let started = std::time::Instant::now();
    let per_episode: Vec<Optimum> = (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let mut env = TrackerEnv::new(cfg.clone(), 0)?;
            let mut obs = [0f32; OBSERVATION_DIM];
            env.reset(Some(derive(seed, episode)), &mut obs)?;
            let trajectory = env.trajectory().cloned().ok_or("no trajectory")?;
            let steps = env.episode_steps().ok_or("no episode")? as usize;
            // What the reference needs over each step, per axis, its drag included: uʳ (point
            // mass, at the step's middle) or the model-inverting tilt command τ_cʳ (attitude
            // loop, as the attitude-model LQR's feed-forward).
            let mut integral = [0.0; 2];
            let need: Vec<[f64; 2]> = (0..steps)
                .map(|k| {
                    let t = k as f64 * dt;
                    if attitude {
                        let (tilt, rate) = reference_tilt_and_rate(&trajectory, t, drag_per_mass)?;
                        Ok([0, 1].map(|axis| {
                            let u = tilt[axis] + (rate[axis] - ki * integral[axis]) / kp;
                            integral[axis] += dt * (u - tilt[axis]);
                            u
                        }))
                    } else {
                        let r = trajectory.reference(t + 0.5 * dt)?;
                        let drag = r.velocity * (drag_per_mass * r.velocity.norm());
                        Ok([r.acceleration.x + drag.x, r.acceleration.y + drag.y])
                    }
                })
                .collect::<Result<_, AnyError>>()?;
            let mut optimum = Optimum {
                bound: [0.0; 2],
                reached: [0.0; 2],
                steps,
            };
            for axis in 0..2 {
                let lo: Vec<f64> = need.iter().map(|u| -limit - u[axis]).collect();
                let hi: Vec<f64> = need.iter().map(|u| limit - u[axis]).collect();
                (optimum.bound[axis], optimum.reached[axis]) = solve(&model, &lo, &hi, iterations);
            }
            Ok(optimum)
        })
        .collect::<Result<_, AnyError>>()
        .map_err(|e| e.to_string())?;
    let steps: usize = per_episode.iter().map(|e| e.steps).sum();
    // RMS in cm from the per-trajectory ½ Σ e².
    let rms = |half_squares: &dyn Fn(&Optimum) -> f64| {
        (per_episode
            .iter()
            .map(|e| 2.0 * half_squares(e))
            .sum::<f64>()
            / steps as f64)
            .sqrt()
            * 100.0
    };
    let binding = per_episode
        .iter()
        .filter(|e| e.reached[0] + e.reached[1] > 1e-12)
        .count();
    println!(
        "{}, commands within ±{:.1}° (bound {limit:.3} per axis), {episodes} \
         trajectories (seed {seed}), {iterations} FISTA iterations:\n  certified lower bound on \
         RMS x / y: {:.3} / {:.3} cm (primal reached {:.3} / {:.3} cm); the bound binds on {binding} \
         trajectories ({:.1} s)",
        if attitude {
            "attitude-loop model"
        } else {
            "lag-free point mass"
        },
        tilt.to_degrees(),
        rms(&|e| e.bound[0]),
        rms(&|e| e.bound[1]),
        rms(&|e| e.reached[0]),
        rms(&|e| e.reached[1]),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
