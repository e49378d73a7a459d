//! The Crazyflie 2.1 as a rigid body (thesis §4.2, (4.1)–(4.6)) with quadratic drag and motor
//! thrust from PWM, integrated by classical fourth-order Runge–Kutta.
//!
//! Frames: world x, y horizontal, z **up**; body x forward, z along the thrust. The attitude is
//! the Z-Y-X Euler triple (φ, θ, ψ) of (4.1), so positive pitch tilts the thrust towards +x and
//! positive roll towards −y (as in [`crate::flatness`]).
//!
//! **Motor layout.** The thesis gives the X mixer (3.59) but no geometry. The four motors sit on
//! the diagonals at `arm` metres from the centre, numbered so that (3.59) turns positive Δφ, Δθ,
//! Δψ into positive moments about body x, y, z: m1 front-right (+x, −y), m2 front-left (+x, +y),
//! m3 rear-left (−x, +y), m4 rear-right (−x, −y); the reaction torque of m2 and m4 is +z, of m1
//! and m3 −z, with torque-to-thrust ratio [`TORQUE_TO_THRUST`].
//!
//! **PWM → thrust.** Per motor f(pwm) = s · (2.130295e-11 pwm² + 1.032633e-6 pwm + 5.484560e-4) N
//! for pwm ∈ [0, 65535]: the quadratic is the Crazyflie 2.0 system identification of Förster
//! (ETH 2015) as reported by Luis & Le Ny (2016, Polytechnique Montréal, thesis ref. 63); the
//! scale s makes 4 f(65535) equal Table 4.1's T_max = 0.41202 N (the 42 g Bitcraze quote the
//! thesis uses for its feasibility limits (4.15)–(4.17)), so the simulator and the trajectory
//! limits agree about the vehicle. Thrust responds to PWM instantly (no motor lag).
//!
//! **Drag.** F_D = −½ ρ C_D A_eff ‖v‖ v in the world frame, v the world velocity: the drag term of
//! (4.13)–(4.15) as a vector, so the vehicle's top speed is the v_forward,max of (4.17).
//!
//! **Integrator.** RK4 with the motor thrusts held constant over the step (zero-order hold, as the
//! 500 Hz rate loop holds its PWM). The tracker steps it at 1 kHz.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::flatness::GRAVITY;

/// Highest PWM command of the legacy firmware (16-bit).
pub const PWM_MAX: f64 = 65535.0;

/// Coefficients (c₂, c₁, c₀) of the identified thrust polynomial f(pwm) = c₂ pwm² + c₁ pwm + c₀
/// in newtons (Luis & Le Ny 2016, after Förster 2015).
pub const THRUST_POLY: [f64; 3] = [2.130295e-11, 1.032633e-6, 5.484560e-4];

/// Yaw reaction torque per newton of rotor thrust, metres (Luis & Le Ny 2016: 0.005964552).
pub const TORQUE_TO_THRUST: f64 = 0.005964552;

/// Physical parameters of the vehicle (docs/tracker.md, Table 4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    /// Mass, kg.
    pub mass: f64,
    /// Centre-to-motor distance, m.
    pub arm: f64,
    /// Principal inertias (I_xx, I_yy, I_zz), kg·m² (4.5).
    pub inertia: [f64; 3],
    /// Total maximum thrust T_max, N (Table 4.1).
    pub max_thrust: f64,
    /// Air density ρ, kg/m³.
    pub air_density: f64,
    /// Drag coefficient C_D.
    pub drag_coefficient: f64,
    /// Effective area A_eff, m².
    pub effective_area: f64,
}

impl VehicleParams {
    /// The Crazyflie 2.1 of docs/tracker.md and Table 4.1.
    pub fn crazyflie() -> Self {
        Self {
            mass: 0.034,
            arm: 0.046,
            inertia: [16.57e-6, 16.66e-6, 29.26e-6],
            max_thrust: 0.41202,
            air_density: 1.225,
            drag_coefficient: 0.9,
            effective_area: 8.1e-3,
        }
    }

    /// k in F_D = −k ‖v‖ v: ½ ρ C_D A_eff, kg/m.
    pub fn drag_constant(&self) -> f64 {
        0.5 * self.air_density * self.drag_coefficient * self.effective_area
    }

    /// Scale s of the thrust polynomial so that four motors at full PWM give T_max.
    pub fn thrust_scale(&self) -> f64 {
        self.max_thrust / (4.0 * poly(PWM_MAX))
    }

    /// Thrust of one motor at a PWM command (clamped to [0, 65535]), N.
    pub fn motor_thrust(&self, pwm: f64) -> f64 {
        self.thrust_scale() * poly(pwm.clamp(0.0, PWM_MAX))
    }

    /// The PWM at which one motor gives `thrust` newtons (the inverse of [`Self::motor_thrust`]),
    /// clamped to [0, 65535].
    pub fn pwm_for_thrust(&self, thrust: f64) -> f64 {
        let [c2, c1, c0] = THRUST_POLY;
        let target = thrust / self.thrust_scale() - c0;
        if target <= 0.0 {
            return 0.0;
        }
        let pwm = (-c1 + (c1 * c1 + 4.0 * c2 * target).sqrt()) / (2.0 * c2);
        pwm.clamp(0.0, PWM_MAX)
    }

    /// Per-motor PWM of hover: four equal thrusts carrying the weight.
    pub fn hover_pwm(&self) -> f64 {
        self.pwm_for_thrust(self.mass * GRAVITY / 4.0)
    }

    /// Collective thrust and body moments (F_z, M_x, M_y, M_z) from the four motor PWMs, in the
    /// layout of the module docs.
    pub fn wrench(&self, pwm: &[f64; 4]) -> (f64, Vector3<f64>) {
        let f = pwm.map(|p| self.motor_thrust(p));
        let l = self.arm / std::f64::consts::SQRT_2;
        let total = f.iter().sum();
        let moments = Vector3::new(
            l * (f[1] + f[2] - f[0] - f[3]),
            l * (f[2] + f[3] - f[0] - f[1]),
            TORQUE_TO_THRUST * (f[1] + f[3] - f[0] - f[2]),
        );
        (total, moments)
    }
}

fn poly(pwm: f64) -> f64 {
    let [c2, c1, c0] = THRUST_POLY;
    (c2 * pwm + c1) * pwm + c0
}

/// The rigid-body state of (4.2)–(4.6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RigidBodyState {
    /// World position (x, y, z), m.
    pub position: Vector3<f64>,
    /// Body-frame velocity (u, v, w), m/s.
    pub body_velocity: Vector3<f64>,
    /// Euler angles (φ, θ, ψ), rad.
    pub euler: Vector3<f64>,
    /// Body rates (p, q, r), rad/s.
    pub body_rates: Vector3<f64>,
}

impl RigidBodyState {
    /// At rest, level, yaw 0, at `position`.
    pub fn at_rest(position: Vector3<f64>) -> Self {
        Self {
            position,
            body_velocity: Vector3::zeros(),
            euler: Vector3::zeros(),
            body_rates: Vector3::zeros(),
        }
    }

    /// R_o^b of (4.1): world → body.
    pub fn world_to_body(&self) -> Matrix3<f64> {
        world_to_body(&self.euler)
    }

    /// World-frame velocity R_b^o (u, v, w) (4.3).
    pub fn world_velocity(&self) -> Vector3<f64> {
        self.world_to_body().transpose() * self.body_velocity
    }

    /// Every component finite.
    pub fn is_finite(&self) -> bool {
        [
            self.position,
            self.body_velocity,
            self.euler,
            self.body_rates,
        ]
        .iter()
        .all(|v| v.iter().all(|c| c.is_finite()))
    }

    fn axpy(&self, h: f64, d: &Derivative) -> Self {
        Self {
            position: self.position + d.position * h,
            body_velocity: self.body_velocity + d.body_velocity * h,
            euler: self.euler + d.euler * h,
            body_rates: self.body_rates + d.body_rates * h,
        }
    }
}

/// R_o^b of (4.1) for Euler angles (φ, θ, ψ).
pub fn world_to_body(euler: &Vector3<f64>) -> Matrix3<f64> {
    let (sp, cp) = euler.x.sin_cos();
    let (st, ct) = euler.y.sin_cos();
    let (ss, cs) = euler.z.sin_cos();
    Matrix3::new(
        ct * cs,
        ct * ss,
        -st,
        sp * st * cs - cp * ss,
        sp * st * ss + cp * cs,
        sp * ct,
        cp * st * cs + sp * ss,
        cp * st * ss - sp * cs,
        cp * ct,
    )
}

/// Time derivative of every state component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivative {
    pub position: Vector3<f64>,
    pub body_velocity: Vector3<f64>,
    pub euler: Vector3<f64>,
    pub body_rates: Vector3<f64>,
}

/// The equations of motion (4.2)–(4.6) plus quadratic drag, for collective thrust `thrust` (N,
/// along body z) and body moments `moments` (N·m).
pub fn derivative(
    params: &VehicleParams,
    state: &RigidBodyState,
    thrust: f64,
    moments: &Vector3<f64>,
) -> Derivative {
    let r_ob = state.world_to_body();
    let v_world = r_ob.transpose() * state.body_velocity;
    let drag_world = -params.drag_constant() * v_world.norm() * v_world;
    let w = state.body_rates;
    // (4.2), with drag rotated into the body frame.
    let body_acc = Vector3::new(0.0, 0.0, thrust / params.mass)
        - r_ob * Vector3::new(0.0, 0.0, GRAVITY)
        + r_ob * drag_world / params.mass
        - w.cross(&state.body_velocity);
    // (4.4)–(4.5).
    let j = Vector3::from(params.inertia);
    let jw = j.component_mul(&w);
    let rate_acc = (moments - w.cross(&jw)).component_div(&j);
    // (4.6), valid for θ ≠ ±π/2.
    let (sp, cp) = state.euler.x.sin_cos();
    let (st, ct) = state.euler.y.sin_cos();
    let euler_dot = Vector3::new(
        w.x + (sp * w.y + cp * w.z) * st / ct,
        cp * w.y - sp * w.z,
        (sp * w.y + cp * w.z) / ct,
    );
    Derivative {
        // (4.3).
        position: v_world,
        body_velocity: body_acc,
        euler: euler_dot,
        body_rates: rate_acc,
    }
}

/// One classical RK4 step of `dt` seconds with the motor PWMs held constant.
pub fn rk4_step(
    params: &VehicleParams,
    state: &RigidBodyState,
    pwm: &[f64; 4],
    dt: f64,
) -> RigidBodyState {
    let (thrust, moments) = params.wrench(pwm);
    let f = |s: &RigidBodyState| derivative(params, s, thrust, &moments);
    let k1 = f(state);
    let k2 = f(&state.axpy(0.5 * dt, &k1));
    let k3 = f(&state.axpy(0.5 * dt, &k2));
    let k4 = f(&state.axpy(dt, &k3));
    let sum = Derivative {
        position: k1.position + 2.0 * (k2.position + k3.position) + k4.position,
        body_velocity: k1.body_velocity
            + 2.0 * (k2.body_velocity + k3.body_velocity)
            + k4.body_velocity,
        euler: k1.euler + 2.0 * (k2.euler + k3.euler) + k4.euler,
        body_rates: k1.body_rates + 2.0 * (k2.body_rates + k3.body_rates) + k4.body_rates,
    };
    state.axpy(dt / 6.0, &sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thrust_map_round_trips_and_reaches_t_max() {
        let p = VehicleParams::crazyflie();
        assert!((4.0 * p.motor_thrust(PWM_MAX) - p.max_thrust).abs() < 1e-15);
        for pwm in [0.0, 1000.0, 30000.0, 50000.0, PWM_MAX] {
            let back = p.pwm_for_thrust(p.motor_thrust(pwm));
            assert!((back - pwm).abs() < 1e-6, "{pwm} -> {back}");
        }
        let hover = p.hover_pwm();
        assert!(hover > 0.0 && hover < PWM_MAX);
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let p = VehicleParams::crazyflie();
        let start = RigidBodyState::at_rest(Vector3::new(1.0, 2.0, 1.0));
        let h = p.hover_pwm();
        let mut s = start;
        for _ in 0..10_000 {
            s = rk4_step(&p, &s, &[h; 4], 1e-3);
        }
        assert!((s.position - start.position).norm() < 1e-9, "{:?}", s);
        assert!(s.body_velocity.norm() < 1e-9);
        assert!(s.euler.norm() < 1e-9 && s.body_rates.norm() < 1e-9);
    }

    #[test]
    fn top_speed_is_v_forward_max() {
        // Hold the flatness attitude for forward flight at full thrust; drag limits the speed to
        // (4.17)'s v_forward,max ≈ 7.36 m/s.
        let p = VehicleParams::crazyflie();
        let k = p.drag_constant();
        let horizontal = (p.max_thrust.powi(2) - (p.mass * GRAVITY).powi(2)).sqrt();
        let v_max = (horizontal / k).sqrt();
        assert!((v_max - 7.36).abs() < 0.01, "{v_max}");
        // Integrate the translational part with the thrust vector fixed.
        let pitch = (horizontal / (p.mass * GRAVITY)).atan();
        let mut s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, 1.0));
        s.euler.y = pitch;
        let moments = Vector3::zeros();
        for _ in 0..20_000 {
            let d = derivative(&p, &s, p.max_thrust, &moments);
            s = s.axpy(1e-3, &d);
        }
        let v = s.world_velocity();
        assert!((v.x - v_max).abs() < 1e-3 * v_max, "{v:?}");
        assert!(v.z.abs() < 1e-2, "{v:?}");
    }

    #[test]
    fn mixer_layout_gives_positive_moments() {
        let p = VehicleParams::crazyflie();
        let h = p.hover_pwm();
        let d = 1000.0;
        // (3.59) with Δφ = 2d: m1 −d, m2 +d, m3 +d, m4 −d.
        let (_, m) = p.wrench(&[h - d, h + d, h + d, h - d]);
        assert!(m.x > 0.0 && m.y.abs() < 1e-12 && m.z.abs() < 1e-9);
        let (_, m) = p.wrench(&[h - d, h - d, h + d, h + d]);
        assert!(m.y > 0.0 && m.x.abs() < 1e-12 && m.z.abs() < 1e-9);
        let (_, m) = p.wrench(&[h - d, h + d, h - d, h + d]);
        assert!(m.z > 0.0 && m.x.abs() < 1e-12 && m.y.abs() < 1e-12);
    }
}
