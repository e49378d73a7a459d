//! An experiment beyond the shipped controllers (docs/tracker.md): a box-constrained linear MPC
//! on the attitude-loop model of `knotfly_policies::tracker::attitude_lqr`.
//!
//! Each axis's error state e = (p − pʳ, v − vʳ, τ − τʳ, ξ̂ − ξʳ) evolves by the ZOH model
//! e_{k+1} = A e_k + B δu_k, where δu_k is the command's deviation from the model-inverting
//! feed-forward τ_cʳ(t + kΔt). Over a horizon of N steps the MPC minimises
//! Σ e_kᵀ Q e_k + R δu_k² (+ e_Nᵀ P e_N, P from the DARE) subject to |τ_cʳ + δu_k| ≤ 30°, a
//! box-constrained QP solved by FISTA (projected accelerated gradient) from the previous
//! solution, shifted. With N = 1 (or no active bound) it is the attitude-model LQR itself; the
//! gain is that it sees the bound coming and leans into it earlier.
//!
//!     cargo run --release -p knotfly-experiments --bin tracker_mpc -- \
//!         [episodes 100] [seed 1000] [horizon 30] [iterations 300] [p 0.3346] [v 1.793]
//!
//! (p, v: the acceptable position and velocity errors behind Q, as in `AttitudeLqrConfig`).

use knotfly_envs::tracker::TrackerConfig;
use knotfly_policies::tracker::attitude_lqr::{AxisDesign, reference_tilt_and_rate};
use knotfly_policies::tracker::{
    AttitudeLqrConfig, ControllerError, ControllerInput, TrackerController,
};
use knotfly_training::tracker::eval::evaluate_tracker;
use knotfly_training::tracker::report::TrackerSummary;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

/// The condensed QP of one axis, shared by every controller instance.
struct Qp {
    /// H = ΓᵀQ̄Γ + R I (N × N) and F = ΓᵀQ̄Φ (N × 4): cost ½ δuᵀHδu + (F e₀)ᵀδu.
    hessian: DMatrix<f64>,
    linear: DMatrix<f64>,
    /// The largest eigenvalue of H (FISTA's step is 1/L).
    lipschitz: f64,
    horizon: usize,
    iterations: usize,
    dt: f64,
    kp: f64,
    ki: f64,
    action_limit: f64,
    integral_limit: f64,
}

impl Qp {
    fn new(
        task: &TrackerConfig,
        weights: &AttitudeLqrConfig,
        horizon: usize,
        iterations: usize,
    ) -> Result<Self, ControllerError> {
        let dt = task.step_dt();
        let design = AxisDesign::new(weights, &task.firmware, dt)?;
        let (_, terminal) = design.lqr()?;
        let (ad, bd, q) = (&design.a, &design.b, &design.q);
        // e_k = A^k e₀ + Σ_{j<k} A^{k−1−j} B δu_j for k = 1..N, stacked.
        let mut powers = vec![DMatrix::identity(4, 4)];
        for k in 0..horizon {
            powers.push(ad * &powers[k]);
        }
        let mut phi = DMatrix::zeros(4 * horizon, 4);
        let mut gamma = DMatrix::zeros(4 * horizon, horizon);
        let mut q_bar = DMatrix::zeros(4 * horizon, 4 * horizon);
        for k in 0..horizon {
            phi.view_mut((4 * k, 0), (4, 4)).copy_from(&powers[k + 1]);
            for j in 0..=k {
                gamma
                    .view_mut((4 * k, j), (4, 1))
                    .copy_from(&(&powers[k - j] * bd));
            }
            let w = if k + 1 == horizon { &terminal } else { q };
            q_bar.view_mut((4 * k, 4 * k), (4, 4)).copy_from(w);
        }
        let hessian = gamma.transpose() * &q_bar * &gamma
            + DMatrix::identity(horizon, horizon) * weights.r_tilt;
        let linear = gamma.transpose() * &q_bar * &phi;
        let lipschitz = hessian.clone().symmetric_eigenvalues().max();
        Ok(Self {
            hessian,
            linear,
            lipschitz,
            horizon,
            iterations,
            dt,
            kp: task.firmware.attitude_kp,
            ki: task.firmware.attitude_ki,
            action_limit: task.action_limit,
            integral_limit: task.firmware.attitude_integral_limit.to_radians(),
        })
    }

    /// FISTA on min ½ xᵀHx + fᵀx, lo ≤ x ≤ hi, from `start` (projected onto the box).
    fn solve(&self, f: &DVector<f64>, lo: &[f64], hi: &[f64], start: &[f64]) -> Vec<f64> {
        let n = self.horizon;
        let project = |k: usize, v: f64| v.clamp(lo[k], hi[k]);
        let mut x: Vec<f64> = (0..n).map(|k| project(k, start[k])).collect();
        let mut y = x.clone();
        let mut t = 1.0f64;
        for _ in 0..self.iterations {
            let gradient = &self.hessian * DVector::from_column_slice(&y) + f;
            let next: Vec<f64> = (0..n)
                .map(|k| project(k, y[k] - gradient[k] / self.lipschitz))
                .collect();
            let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
            y = (0..n)
                .map(|k| next[k] + (t - 1.0) / t_next * (next[k] - x[k]))
                .collect();
            x = next;
            t = t_next;
        }
        x
    }
}

#[derive(Clone)]
struct Mpc {
    qp: Arc<Qp>,
    /// ξʳ and ξ̂ per axis, as in the attitude-model LQR.
    reference_integral: [f64; 2],
    integral_estimate: [f64; 2],
    /// The previous solution per axis (warm start).
    previous: [Vec<f64>; 2],
}

impl TrackerController for Mpc {
    fn name(&self) -> &str {
        "mpc-attitude"
    }

    fn reset(&mut self) {
        self.reference_integral = [0.0; 2];
        self.integral_estimate = [0.0; 2];
        self.previous = [vec![0.0; self.qp.horizon], vec![0.0; self.qp.horizon]];
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let qp = Arc::clone(&self.qp);
        let s = input.state;
        let end = input.trajectory.duration();
        let preview: Vec<([f64; 2], [f64; 2])> = (0..qp.horizon)
            .map(|k| {
                let t = (s.time + k as f64 * qp.dt).min(end);
                reference_tilt_and_rate(input.trajectory, t, 0.0)
            })
            .collect::<Result<_, _>>()?;
        let tilt = [s.body.euler.y, -s.body.euler.x];
        let mut command = [0.0; 2];
        for axis in 0..2 {
            // The feed-forward along the horizon, integrating ξʳ forward.
            let mut integral = self.reference_integral[axis];
            let feedforward: Vec<f64> = preview
                .iter()
                .map(|(tilt_ref, rate)| {
                    let u = tilt_ref[axis] + (rate[axis] - qp.ki * integral) / qp.kp;
                    integral += qp.dt * (u - tilt_ref[axis]);
                    u
                })
                .collect();
            let error = DVector::from_vec(vec![
                s.body.position[axis] - s.reference.position[axis],
                s.velocity[axis] - s.reference.velocity[axis],
                tilt[axis] - preview[0].0[axis],
                self.integral_estimate[axis] - self.reference_integral[axis],
            ]);
            let f = &qp.linear * error;
            let lo: Vec<f64> = feedforward.iter().map(|u| -qp.action_limit - u).collect();
            let hi: Vec<f64> = feedforward.iter().map(|u| qp.action_limit - u).collect();
            let mut start = self.previous[axis][1..].to_vec();
            start.push(0.0);
            let deviation = qp.solve(&f, &lo, &hi, &start);
            let c = (feedforward[0] + deviation[0]).clamp(-qp.action_limit, qp.action_limit);
            command[axis] = c;
            self.previous[axis] = deviation;
            self.reference_integral[axis] += qp.dt * (feedforward[0] - preview[0].0[axis]);
            self.integral_estimate[axis] = (self.integral_estimate[axis]
                + qp.dt * (c - tilt[axis]))
                .clamp(-qp.integral_limit, qp.integral_limit);
        }
        Ok([-command[1], command[0]])
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let number = |i: usize, default: f64| {
        args.get(i)
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(default)
    };
    let episodes = number(1, 100.0) as u64;
    let seed = number(2, 1000.0) as u64;
    let horizon = (number(3, 30.0) as usize).max(1);
    let iterations = number(4, 300.0) as usize;
    let task = TrackerConfig::thesis();
    let weights = AttitudeLqrConfig {
        q_position: number(5, 0.3346).powi(-2),
        q_velocity: number(6, 1.793).powi(-2),
        ..AttitudeLqrConfig::tuned()
    };
    let qp = Arc::new(Qp::new(&task, &weights, horizon, iterations)?);
    let mpc = Mpc {
        previous: [vec![0.0; horizon], vec![0.0; horizon]],
        qp,
        reference_integral: [0.0; 2],
        integral_estimate: [0.0; 2],
    };
    let make = || Ok(Box::new(mpc.clone()) as Box<dyn TrackerController>);
    let started = std::time::Instant::now();
    let results = evaluate_tracker(&task, make, episodes, seed, None)?;
    let s = TrackerSummary::new("mpc-attitude", task.preset, seed, &results);
    println!(
        "mpc-attitude, horizon {horizon}, {iterations} iterations, {episodes} trajectories (seed {seed}): \
         x {:.2} / y {:.2} cm, vx {:.3} / vy {:.3} m/s, {} terminated ({:.1} s)",
        s.rms.x_cm,
        s.rms.y_cm,
        s.rms.vx_mps,
        s.rms.vy_mps,
        s.terminated,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
