//! A classical controller beyond the thesis: a box-constrained linear MPC on the attitude-loop
//! model of [`super::attitude_lqr`] (docs/tracker.md, "Classical controllers").
//!
//! **Model.** Per horizontal axis, the error state e = (p − pʳ, v − vʳ, τ − τʳ, ξ̂ − ξʳ) of the
//! attitude-model LQR (the legacy attitude PI (3.54)–(3.55) with an ideal rate loop, discretised by
//! zero-order hold at the agent's 100 Hz) evolves by e_{k+1} = A e_k + B δu_k, where δu_k is the
//! command's deviation from the model-inverting feed-forward τ_cʳ(t + kΔt) (the reference's tilt
//! from the inverse map (3.50)–(3.53) of its acceleration, led by the loop's inverse).
//!
//! **Problem.** Over a horizon of N steps the MPC minimises
//! Σ_{k=1}^{N−1} e_kᵀ Q e_k + e_Nᵀ P e_N + Σ_{k=0}^{N−1} R δu_k² (P the DARE's solution,
//! [`crate::riccati::dlqr`]) subject to |τ_cʳ(t + kΔt) + δu_k| ≤ the action bound (±30° on the
//! thesis's task). Condensed, it is the box QP min ½ δuᵀ H δu + (F e₀)ᵀ δu, solved by FISTA
//! (projected accelerated gradient, step 1/λ_max(H)) from the previous solution shifted by one
//! step. Only δu₀ is applied. With N = 1 (or no bound active) it is the attitude-model LQR; the
//! gain is that it sees the bound coming along the reference's next N Δt and leans into it early.
//!
//! The command is always inside the box: FISTA's iterates are projections onto it.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

use super::attitude_lqr::{AxisDesign, FirmwareIntegrals, reference_tilt_and_rate};
use super::{AttitudeLqrConfig, ControllerError, ControllerInput, TrackerController};
use crate::checkpoint::MPC_BASE;
use knotfly_envs::tracker::TrackerConfig;

/// Weights and solver settings of [`Mpc`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcConfig {
    /// Q and R of the attitude-loop model, as for the attitude-model LQR (its
    /// `drag_feedforward` adds the reference's drag to the feed-forward's acceleration).
    pub weights: AttitudeLqrConfig,
    /// Horizon N, agent steps.
    pub horizon: usize,
    /// FISTA iterations per command.
    pub iterations: usize,
}

impl MpcConfig {
    /// The shipped settings (docs/recorded/tracker-mpc.md): horizon 30 steps (0.3 s), 300 FISTA
    /// iterations, the attitude-model LQR's weights with the acceptable position error lowered
    /// from 0.3346 m to 0.2 m (chosen on 100 tuning trajectories of seed 1000).
    pub fn tuned() -> Self {
        Self {
            weights: AttitudeLqrConfig {
                q_position: 0.2f64.powi(-2),
                ..AttitudeLqrConfig::tuned()
            },
            horizon: 30,
            iterations: 300,
        }
    }

    fn validate(&self) -> Result<(), ControllerError> {
        self.weights.validate()?;
        let fields = [
            ("horizon", self.horizon as f64, self.horizon >= 1),
            ("iterations", self.iterations as f64, self.iterations >= 1),
        ];
        super::check_fields(&fields)
    }
}

/// The condensed QP of one axis (the same for both), shared by every copy of a controller.
#[derive(Debug)]
struct Qp {
    /// H = ΓᵀQ̄Γ + R I (N × N) and F = ΓᵀQ̄Φ (N × 4): cost ½ δuᵀHδu + (F e₀)ᵀδu.
    hessian: DMatrix<f64>,
    linear: DMatrix<f64>,
    /// The largest eigenvalue of H (FISTA's step is 1/L).
    lipschitz: f64,
    horizon: usize,
    iterations: usize,
}

impl Qp {
    fn new(
        design: &AxisDesign,
        horizon: usize,
        iterations: usize,
    ) -> Result<Self, ControllerError> {
        let (_, terminal) = design.lqr()?;
        let (ad, bd, q) = (&design.a, &design.b, &design.q);
        let r = design.r[(0, 0)];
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
        let hessian = gamma.transpose() * &q_bar * &gamma + DMatrix::identity(horizon, horizon) * r;
        let linear = gamma.transpose() * &q_bar * &phi;
        let lipschitz = hessian.clone().symmetric_eigenvalues().max();
        if !(lipschitz.is_finite() && lipschitz > 0.0) {
            return Err(ControllerError::NonFinite {
                what: "MPC Hessian's largest eigenvalue",
            });
        }
        Ok(Self {
            hessian,
            linear,
            lipschitz,
            horizon,
            iterations,
        })
    }

    /// FISTA on min ½ xᵀHx + fᵀx, lo ≤ x ≤ hi, from `start` (projected onto the box). The
    /// iteration allocates nothing (one Hessian product into a reused buffer per step, the same `gemm` as `&H * y`).
    fn solve(&self, f: &DVector<f64>, lo: &[f64], hi: &[f64], start: &[f64]) -> Vec<f64> {
        let n = self.horizon;
        let project = |k: usize, v: f64| v.clamp(lo[k], hi[k]);
        let mut x: Vec<f64> = (0..n).map(|k| project(k, start[k])).collect();
        let mut y = DVector::from_column_slice(&x);
        let mut gradient = DVector::zeros(n);
        let mut t = 1.0f64;
        for _ in 0..self.iterations {
            gradient.gemm(1.0, &self.hessian, &y, 0.0);
            let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
            let momentum = (t - 1.0) / t_next;
            for k in 0..n {
                let next = project(k, y[k] - (gradient[k] + f[k]) / self.lipschitz);
                y[k] = next + momentum * (next - x[k]);
                x[k] = next;
            }
            t = t_next;
        }
        x
    }
}

/// The constrained MPC on the attitude-loop model (module docs).
#[derive(Debug, Clone)]
pub struct Mpc {
    cfg: MpcConfig,
    qp: Arc<Qp>,
    dt: f64,
    kp: f64,
    ki: f64,
    action_limit: f64,
    /// ρ C_D A_eff / 2m when the drag is fed forward, else 0; 1/m.
    drag_per_mass: f64,
    /// ξʳ and ξ̂, as in the attitude-model LQR.
    integrals: FirmwareIntegrals,
    /// The previous solution per axis (warm start).
    previous: [Vec<f64>; 2],
}

impl Mpc {
    /// Builds the condensed QP for `task` (its firmware gains, agent rate and action bound).
    pub fn new(cfg: MpcConfig, task: &TrackerConfig) -> Result<Self, ControllerError> {
        cfg.validate()?;
        let dt = task.step_dt();
        let design = AxisDesign::new(&cfg.weights, &task.firmware, dt)?;
        let qp = Arc::new(Qp::new(&design, cfg.horizon, cfg.iterations)?);
        let drag_per_mass = if cfg.weights.drag_feedforward {
            task.vehicle.drag_constant() / task.vehicle.mass
        } else {
            0.0
        };
        Ok(Self {
            previous: [vec![0.0; cfg.horizon], vec![0.0; cfg.horizon]],
            cfg,
            qp,
            dt,
            kp: task.firmware.attitude_kp,
            ki: task.firmware.attitude_ki,
            action_limit: task.action_limit,
            drag_per_mass,
            integrals: FirmwareIntegrals::new(task),
        })
    }

    /// The shipped settings ([`MpcConfig::tuned`]).
    pub fn tuned(task: &TrackerConfig) -> Result<Self, ControllerError> {
        Self::new(MpcConfig::tuned(), task)
    }

    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }
}

impl TrackerController for Mpc {
    fn name(&self) -> &str {
        MPC_BASE
    }

    fn reset(&mut self) {
        let n = self.qp.horizon;
        self.integrals.reset();
        self.previous = [vec![0.0; n], vec![0.0; n]];
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let qp = Arc::clone(&self.qp);
        let s = input.state;
        let end = input.trajectory.duration();
        let preview: Vec<([f64; 2], [f64; 2])> = (0..qp.horizon)
            .map(|k| {
                let t = (s.time + k as f64 * self.dt).min(end);
                reference_tilt_and_rate(input.trajectory, t, self.drag_per_mass)
            })
            .collect::<Result<_, _>>()?;
        let tilt = [s.body.euler.y, -s.body.euler.x];
        let lim = self.action_limit;
        let mut command = [0.0; 2];
        for axis in 0..2 {
            // The feed-forward along the horizon, integrating ξʳ forward.
            let mut integral = self.integrals.reference[axis];
            let feedforward: Vec<f64> = preview
                .iter()
                .map(|(tilt_ref, rate)| {
                    let u = tilt_ref[axis] + (rate[axis] - self.ki * integral) / self.kp;
                    integral += self.dt * (u - tilt_ref[axis]);
                    u
                })
                .collect();
            let error = DVector::from_vec(vec![
                s.body.position[axis] - s.reference.position[axis],
                s.velocity[axis] - s.reference.velocity[axis],
                tilt[axis] - preview[0].0[axis],
                self.integrals.error(axis),
            ]);
            let f = &qp.linear * error;
            let lo: Vec<f64> = feedforward.iter().map(|u| -lim - u).collect();
            let hi: Vec<f64> = feedforward.iter().map(|u| lim - u).collect();
            let mut start = self.previous[axis][1..].to_vec();
            start.push(0.0);
            let deviation = qp.solve(&f, &lo, &hi, &start);
            let c = (feedforward[0] + deviation[0]).clamp(-lim, lim);
            if !c.is_finite() {
                return Err(ControllerError::NonFinite {
                    what: "MPC command",
                });
            }
            command[axis] = c;
            self.previous[axis] = deviation;
            self.integrals
                .advance(axis, feedforward[0], preview[0].0[axis], c, tilt[axis]);
        }
        Ok([-command[1], command[0]])
    }

    /// The firmware integrates the command it receives: ξ̂ follows the command sent, (φ, θ) =
    /// (−u_y, u_x).
    fn sent(&mut self, command: [f64; 2]) {
        self.integrals.resend(0, command[1]);
        self.integrals.resend(1, -command[0]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_config_is_a_typed_error() {
        let task = TrackerConfig::thesis();
        let zero_horizon = MpcConfig {
            horizon: 0,
            ..MpcConfig::tuned()
        };
        assert!(matches!(
            Mpc::new(zero_horizon, &task),
            Err(ControllerError::Config {
                field: "horizon",
                ..
            })
        ));
        let mut bad_weights = MpcConfig::tuned();
        bad_weights.weights.r_tilt = -1.0;
        assert!(matches!(
            Mpc::new(bad_weights, &task),
            Err(ControllerError::Config {
                field: "r_tilt",
                ..
            })
        ));
    }

    #[test]
    fn the_integral_estimate_follows_the_command_sent() {
        let task = TrackerConfig::thesis();
        let mut mpc = Mpc::tuned(&task).unwrap();
        mpc.integrals.advance(0, 0.1, 0.05, 0.2, 0.1);
        mpc.integrals.advance(1, 0.0, 0.0, -0.1, 0.0);
        let own = mpc.integrals.estimate;
        // Its own command, (φ, θ) = (−u_y, u_x): nothing changes.
        mpc.sent([0.1, 0.2]);
        assert_eq!(mpc.integrals.estimate, own);
        // 0.05 rad more pitch and 0.02 rad more roll reached the firmware.
        mpc.sent([0.12, 0.25]);
        let dt = task.step_dt();
        assert!((mpc.integrals.estimate[0] - (own[0] + dt * 0.05)).abs() < 1e-12);
        assert!((mpc.integrals.estimate[1] - (own[1] - dt * 0.02)).abs() < 1e-12);
        assert_eq!(mpc.integrals.reference, [dt * 0.05, 0.0]);
    }

    #[test]
    fn the_qp_is_convex() {
        let task = TrackerConfig::thesis();
        let mpc = Mpc::tuned(&task).unwrap();
        let eigen = mpc.qp.hessian.clone().symmetric_eigenvalues();
        assert!(eigen.min() > 0.0, "{eigen}");
        assert_eq!(mpc.qp.hessian.nrows(), 30);
    }
}
