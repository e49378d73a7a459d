//! An experiment (docs/tracker.md, "What limits tracking"): how well a controller could track
//! `eval tracker`'s trajectories with its commands within ±B (30° in the thesis) if it knew the
//! whole future trajectory in advance, on simplified models of the vehicle and on the simulator:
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
//!   |τ_c| ≤ B. It takes the rate loop as ideal and drops the integral clamp, the thrust limit and
//!   the motor saturation (optimistic), and its acceleration is linear in the tilt, gτ (at 30°:
//!   5.14 m/s² where the vehicle reaches g tan 30° = 5.66; B = 38.2° gives the model the vehicle's
//!   a_B of 30°). Not a relaxation of the simulator, so its optimum is an estimate, not a bound.
//! * **`linearized`**: the same with the acceleration's slope by the tilt linearised along the
//!   reference (g / cos² τʳ for x, g / (cos² τʳ_y cos τʳ_x) for y) — pessimistic where the bound
//!   binds, since tan is convex there.
//! * **`simulator`: the simulator itself.** Gauss–Newton on the whole command sequence from the
//!   attitude-model LQR's flight ([`shoot`]): what it reaches is flown, so it is achievable, but
//!   a local optimum, not a bound. Here ITERATIONS are per round's QP and the last argument is the
//!   number of rounds (the bound B is the environment's own 30°).
//!
//! **The QP.** Per trajectory and axis (for `simulator`, per round, on the measured response),
//! δ held over each 10 ms step, the error sampled after every step as `eval tracker` samples it,
//! from rest on the reference: min ½ Σₖ eₖ² (position only) over the box, by FISTA with adaptive
//! restart. For the models the number reported is a *certified* lower bound on the QP's optimum,
//! by Lagrangian duality at the scaled residual y = s r̂: g(y) = −½‖y‖² + yᵀd +
//! Σⱼ min(wⱼ loⱼ, wⱼ hiⱼ), w = Gᵀy, with G mapping δ to the errors and d the errors at δ = 0; the
//! value reached is printed beside it. Its RMS over every step of every trajectory is what the
//! model's vehicle could at best score in `eval tracker`'s x, y columns.
//!
//!     cargo run --release -p knotfly-experiments --bin tracker_bound -- \
//!         [episodes 500] [seed 1] [bound B, deg 30] [QP iterations 20000] \
//!         [model point|attitude|linearized|simulator] [drag in the reference's need 1|0,
//!         or simulator rounds 5]

use knotfly_envs::Env;
use knotfly_envs::flatness::GRAVITY;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerTrajectory};
use knotfly_policies::riccati::zoh;
use knotfly_policies::tracker::attitude_lqr::{axis_model, reference_tilt_and_rate};
use knotfly_policies::tracker::{AttitudeLqr, ControllerInput, TrackerController};
use nalgebra::{Matrix4, Vector4};
use rayon::prelude::*;

/// A per-axis error model e_{k+1} = A_k eₖ + B_k δₖ over a trajectory's steps, position error
/// e[0] (ZOH at the agent's step).
struct Model {
    steps: Vec<(Matrix4<f64>, Vector4<f64>)>,
}

/// A linear map δ ↦ G δ of commands (one per step) to position errors (one per step), with
/// its adjoint.
trait Response {
    /// out = G δ.
    fn forward(&self, delta: &[f64], out: &mut [f64]);
    /// out = Gᵀ r.
    fn adjoint(&self, r: &[f64], out: &mut [f64]);
}

impl Model {
    /// The lag-free point mass: (position, velocity) errors driven by the acceleration error.
    fn point_mass(dt: f64, steps: usize) -> Self {
        let mut a = Matrix4::identity();
        a[(0, 1)] = dt;
        let b = Vector4::new(0.5 * dt * dt, dt, 0.0, 0.0);
        Self {
            steps: vec![(a, b); steps],
        }
    }

    /// The attitude-loop model of `AttitudeLqr` (position, velocity, tilt, firmware integral)
    /// driven by the tilt command's error, its acceleration per radian of tilt `gains[k]` at
    /// step k (g in `AttitudeLqr`'s model).
    fn attitude_loop(cfg: &TrackerConfig, gains: &[f64]) -> Result<Self, AnyError> {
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
            .collect::<Result<_, AnyError>>()?;
        Ok(Self { steps })
    }
}

impl Response for Model {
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

/// A causal response measured on the simulator: `columns[j][k − j]` = ∂eₖ/∂δⱼ for k ≥ j.
struct Measured {
    columns: Vec<Vec<f64>>,
}

impl Response for Measured {
    fn forward(&self, delta: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (j, (column, d)) in self.columns.iter().zip(delta).enumerate() {
            for (o, g) in out[j..].iter_mut().zip(column) {
                *o += g * d;
            }
        }
    }

    fn adjoint(&self, r: &[f64], out: &mut [f64]) {
        for (j, (o, column)) in out.iter_mut().zip(&self.columns).enumerate() {
            *o = column.iter().zip(&r[j..]).map(|(g, r)| g * r).sum();
        }
    }
}

/// min ½‖G δ + d‖² over the box lo ≤ δ ≤ hi, d = `offset` (the errors at δ = 0): a certified
/// lower bound on the optimum, the value reached, and the δ reaching it.
fn solve(
    response: &dyn Response,
    offset: &[f64],
    lo: &[f64],
    hi: &[f64],
    iterations: usize,
) -> (f64, f64, Vec<f64>) {
    let n = lo.len();
    let project = |j: usize, v: f64| v.clamp(lo[j], hi[j]);
    let (mut r, mut w) = (vec![0.0; n], vec![0.0; n]);
    // ‖G‖² by power iteration.
    let mut x = vec![1.0; n];
    let mut lipschitz = 0.0;
    for _ in 0..100 {
        response.forward(&x, &mut r);
        response.adjoint(&r, &mut w);
        let norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        lipschitz = norm / x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x = w.iter().map(|v| v / norm).collect();
    }
    let step = 1.0 / (1.01 * lipschitz);
    let residual = |delta: &[f64], r: &mut [f64]| {
        response.forward(delta, r);
        for (r, d) in r.iter_mut().zip(offset) {
            *r += d;
        }
        0.5 * r.iter().map(|v| v * v).sum::<f64>()
    };
    let mut x: Vec<f64> = (0..n).map(|j| project(j, 0.0)).collect();
    let mut y = x.clone();
    let mut t = 1.0f64;
    let mut value = residual(&x, &mut r);
    for _ in 0..iterations {
        residual(&y, &mut r);
        response.adjoint(&r, &mut w);
        let next: Vec<f64> = (0..n).map(|j| project(j, y[j] - step * w[j])).collect();
        let next_value = residual(&next, &mut r);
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
    // The dual bound at y = s r̂: g(s r̂) = −½ s² ‖r̂‖² + s (r̂ᵀd + Σⱼ min(ŵⱼ loⱼ, ŵⱼ hiⱼ)),
    // maximised over s ≥ 0.
    let primal = residual(&x, &mut r);
    response.adjoint(&r, &mut w);
    let linear: f64 = (0..n)
        .map(|j| (w[j] * lo[j]).min(w[j] * hi[j]))
        .sum::<f64>()
        + r.iter().zip(offset).map(|(r, d)| r * d).sum::<f64>();
    let squared: f64 = r.iter().map(|v| v * v).sum();
    let dual = if linear > 0.0 && squared > 0.0 {
        linear * linear / (2.0 * squared)
    } else {
        0.0
    };
    (dual, primal, x)
}

type AnyError = Box<dyn std::error::Error + Send + Sync>;

/// One trajectory's result per axis: ½ Σ e² bounded and reached, over `steps` steps.
struct Optimum {
    bound: [f64; 2],
    reached: [f64; 2],
    steps: usize,
}

/// The vehicle the optimum is taken for (module docs).
#[derive(Clone, Copy, PartialEq)]
enum Vehicle {
    /// The lag-free point mass.
    Point,
    /// The attitude-loop model, g per radian of tilt (`AttitudeLqr`'s).
    Attitude,
    /// The attitude-loop model, its acceleration per radian linearised along the reference.
    Linearized,
}

/// What the reference needs over each of `steps` steps, per axis, its drag (`drag_per_mass`)
/// included — the point mass's uʳ at the step's middle, or the attitude loop's model-inverting
/// tilt command τ_cʳ (the attitude-model LQR's feed-forward) — and the two axes' error models.
fn need_and_models(
    cfg: &TrackerConfig,
    trajectory: &TrackerTrajectory,
    steps: usize,
    vehicle: Vehicle,
    drag_per_mass: f64,
) -> Result<(Vec<[f64; 2]>, [Model; 2]), AnyError> {
    let dt = cfg.step_dt();
    if vehicle == Vehicle::Point {
        let need = (0..steps)
            .map(|k| {
                let r = trajectory.reference((k as f64 + 0.5) * dt)?;
                let drag = r.velocity * (drag_per_mass * r.velocity.norm());
                Ok([r.acceleration.x + drag.x, r.acceleration.y + drag.y])
            })
            .collect::<Result<_, AnyError>>()?;
        return Ok((need, [0, 1].map(|_| Model::point_mass(dt, steps))));
    }
    let (kp, ki) = (cfg.firmware.attitude_kp, cfg.firmware.attitude_ki);
    let mut integral = [0.0; 2];
    let mut gains = [Vec::new(), Vec::new()];
    let need = (0..steps)
        .map(|k| {
            let (tilt, rate) = reference_tilt_and_rate(trajectory, k as f64 * dt, drag_per_mass)?;
            // Holding altitude, a_x = g tan θ and a_y = g tan(−φ)/cos θ at yaw 0: their slopes
            // by the axis's tilt.
            let (x, y) = match vehicle {
                Vehicle::Linearized => {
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
        .collect::<Result<_, AnyError>>()?;
    let [gx, gy] = gains;
    Ok((
        need,
        [
            Model::attitude_loop(cfg, &gx)?,
            Model::attitude_loop(cfg, &gy)?,
        ],
    ))
}

/// Flies `commands` ([roll, pitch] per step, open loop) from `env`'s state to the episode's end:
/// the position errors (x, y; position − reference) after every step, or `None` if it left the
/// box.
fn fly(mut env: TrackerEnv, commands: &[[f32; 2]]) -> Result<Option<Vec<[f64; 2]>>, AnyError> {
    let mut obs = vec![0f32; env.config().observation_dim()];
    let mut errors = Vec::with_capacity(commands.len());
    for command in commands {
        let step = env.step(command, &mut obs)?;
        let e = env.snapshot().ok_or("no state")?.errors();
        errors.push([-e[0], -e[1]]);
        if step.terminated {
            return Ok(None);
        }
        if step.truncated {
            break;
        }
    }
    Ok(Some(errors))
}

/// One trajectory of the `simulator` mode: Σ e² per axis of the LQR's flight and of the best
/// found, over `steps` steps.
struct Shot {
    sums: [[f64; 2]; 2],
    steps: usize,
}

/// The `simulator` mode on trajectory `episode`: Gauss–Newton on the whole command sequence of
/// the simulator itself, from the attitude-model LQR's flight. Each round measures each axis's
/// response to its own command by finite differences (from a clone of the environment at the
/// step perturbed), solves the box QP on it within a trust region, and flies the correction open
/// loop, keeping it if the flight stays in the box and does better. `None` if the LQR's flight
/// left the box.
fn shoot(
    cfg: &TrackerConfig,
    seed: u64,
    episode: u64,
    rounds: usize,
    iterations: usize,
) -> Result<Option<Shot>, AnyError> {
    let mut env = TrackerEnv::new(cfg.clone(), 0)?;
    let mut obs = vec![0f32; cfg.observation_dim()];
    env.reset(Some(derive(seed, episode)), &mut obs)?;
    let start = env.clone();
    let trajectory = env.trajectory().cloned().ok_or("no trajectory")?;
    let mut lqr = AttitudeLqr::tuned(cfg)?;
    let mut commands: Vec<[f32; 2]> = Vec::new();
    loop {
        let state = env.snapshot().ok_or("no state")?;
        let [roll, pitch] = lqr.command(&ControllerInput {
            observation: &obs,
            state: &state,
            trajectory: &trajectory,
        })?;
        let command = [roll as f32, pitch as f32];
        let step = env.step(&command, &mut obs)?;
        commands.push(command);
        if step.terminated {
            return Ok(None);
        }
        if step.truncated {
            break;
        }
    }
    let Some(mut errors) = fly(start.clone(), &commands)? else {
        return Ok(None);
    };
    let sums = |e: &[[f64; 2]]| [0, 1].map(|a| e.iter().map(|e| e[a] * e[a]).sum::<f64>());
    let cost = |e: &[[f64; 2]]| sums(e)[0] + sums(e)[1];
    let lqr_sums = sums(&errors);
    let n = commands.len();
    let limit = cfg.action_limit as f32;
    // The axes' commands: x by pitch (index 1), y by −roll (index 0).
    let (index, sign) = ([1, 0], [1.0f32, -1.0]);
    let mut radius = 0.1;
    for _ in 0..rounds {
        // The environment before each step of the current flight.
        let mut before = Vec::with_capacity(n);
        let mut walk = start.clone();
        for command in &commands {
            before.push(walk.clone());
            walk.step(command, &mut obs)?;
        }
        let mut responses = Vec::with_capacity(2);
        for axis in 0..2 {
            let mut columns = Vec::with_capacity(n);
            for j in 0..n {
                let mut perturbed = commands[j..].to_vec();
                let c = perturbed[0][index[axis]];
                let h = if c + 1e-4 <= limit { 1e-4 } else { -1e-4 };
                perturbed[0][index[axis]] = c + h;
                let h = f64::from(perturbed[0][index[axis]] - c) * f64::from(sign[axis]);
                let column = match fly(before[j].clone(), &perturbed)? {
                    Some(e) => e
                        .iter()
                        .zip(&errors[j..])
                        .map(|(p, e)| (p[axis] - e[axis]) / h)
                        .collect(),
                    None => vec![0.0; n - j],
                };
                columns.push(column);
            }
            responses.push(Measured { columns });
        }
        // A trust region on the correction, |Δₖ| ≤ radius (rad): halved while the corrected
        // flight leaves the box or does worse, widened after a success.
        let mut improved = false;
        for _ in 0..5 {
            let corrections: Vec<Vec<f64>> = (0..2)
                .map(|axis| {
                    let u: Vec<f64> = commands
                        .iter()
                        .map(|c| f64::from(c[index[axis]] * sign[axis]))
                        .collect();
                    let d: Vec<f64> = errors.iter().map(|e| e[axis]).collect();
                    let lo: Vec<f64> = u
                        .iter()
                        .map(|u| (-f64::from(limit) - u).max(-radius))
                        .collect();
                    let hi: Vec<f64> = u
                        .iter()
                        .map(|u| (f64::from(limit) - u).min(radius))
                        .collect();
                    solve(&responses[axis], &d, &lo, &hi, iterations).2
                })
                .collect();
            let mut candidate = commands.clone();
            for (k, c) in candidate.iter_mut().enumerate() {
                for axis in 0..2 {
                    let v = c[index[axis]] + sign[axis] * corrections[axis][k] as f32;
                    c[index[axis]] = v.clamp(-limit, limit);
                }
            }
            if let Some(e) = fly(start.clone(), &candidate)?
                && cost(&e) < cost(&errors)
            {
                (commands, errors, improved) = (candidate, e, true);
                radius = (radius * 1.5).min(1.0);
                break;
            }
            radius *= 0.5;
        }
        if !improved {
            break;
        }
    }
    Ok(Some(Shot {
        sums: [lqr_sums, sums(&errors)],
        steps: n,
    }))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    // Positional numbers, defaults when absent; one that does not parse is an error.
    let number = |i: usize, default: f64| -> Result<f64, String> {
        args.get(i).map_or(Ok(default), |s| {
            s.parse()
                .map_err(|_| format!("argument {i}: `{s}` is not a number"))
        })
    };
    let episodes = number(1, 500.0)? as u64;
    let seed = number(2, 1.0)? as u64;
    let tilt = number(3, 30.0)?.to_radians();
    let iterations = number(4, 20000.0)? as usize;
    let cfg = TrackerConfig::thesis();
    let vehicle = match args.get(5).map_or("point", String::as_str) {
        "point" => Vehicle::Point,
        "attitude" => Vehicle::Attitude,
        "linearized" => Vehicle::Linearized,
        "simulator" => {
            let rounds = number(6, 5.0)? as usize;
            let started = std::time::Instant::now();
            let flights: Vec<Option<Shot>> = (0..episodes)
                .into_par_iter()
                .map(|episode| shoot(&cfg, seed, episode, rounds, iterations))
                .collect::<Result<_, AnyError>>()
                .map_err(|e| e.to_string())?;
            let flown: Vec<&Shot> = flights.iter().flatten().collect();
            let steps: usize = flown.iter().map(|f| f.steps).sum();
            let rms = |which: usize, axis: usize| {
                (flown.iter().map(|f| f.sums[which][axis]).sum::<f64>() / steps as f64).sqrt()
                    * 100.0
            };
            println!(
                "Gauss-Newton on the simulator's command sequence, {rounds} rounds of \
                 {iterations} FISTA iterations, {} of {episodes} trajectories (seed {seed}; the \
                 rest the LQR lost): RMS x / y, attitude-model LQR {:.2} / {:.2} cm, best found \
                 {:.2} / {:.2} cm ({:.1} s)",
                flown.len(),
                rms(0, 0),
                rms(0, 1),
                rms(1, 0),
                rms(1, 1),
                started.elapsed().as_secs_f64()
            );
            return Ok(());
        }
        other => {
            let expected = "expected `point`, `attitude` or `linearized`";
            return Err(format!("model `{other}`: {expected}").into());
        }
    };
    let limit = match vehicle {
        Vehicle::Point => GRAVITY * tilt.tan() / tilt.cos(),
        _ => tilt,
    };
    // The reference's drag in its need: on (1) or off (0).
    let drag_per_mass = number(6, 1.0)? * cfg.vehicle.drag_constant() / cfg.vehicle.mass;
    let started = std::time::Instant::now();
    let per_episode: Vec<Optimum> = (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let mut env = TrackerEnv::new(cfg.clone(), 0)?;
            let mut obs = vec![0f32; cfg.observation_dim()];
            env.reset(Some(derive(seed, episode)), &mut obs)?;
            let trajectory = env.trajectory().cloned().ok_or("no trajectory")?;
            let steps = env.episode_steps().ok_or("no episode")? as usize;
            let (need, models) = need_and_models(&cfg, &trajectory, steps, vehicle, drag_per_mass)?;
            let mut optimum = Optimum {
                bound: [0.0; 2],
                reached: [0.0; 2],
                steps,
            };
            for axis in 0..2 {
                let lo: Vec<f64> = need.iter().map(|u| -limit - u[axis]).collect();
                let hi: Vec<f64> = need.iter().map(|u| limit - u[axis]).collect();
                (optimum.bound[axis], optimum.reached[axis], _) =
                    solve(&models[axis], &vec![0.0; steps], &lo, &hi, iterations);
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
         trajectories (seed {seed}), {iterations} FISTA iterations:\n  certified lower bound on the model's \
         RMS x / y: {:.3} / {:.3} cm (primal reached {:.3} / {:.3} cm); the bound binds on {binding} \
         trajectories ({:.1} s)",
        match vehicle {
            Vehicle::Point => "lag-free point mass",
            Vehicle::Attitude => "attitude-loop model",
            Vehicle::Linearized => "attitude-loop model, linearised gain",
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
