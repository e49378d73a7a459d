//! The Crazyflie's on-board low-level control as the thesis uses it (§3.6, Fig. 3.23; §4.1),
//! in the legacy firmware's units: angles in degrees, rates in deg/s, motor commands in 16-bit
//! PWM counts.
//!
//! * attitude PI at 250 Hz (3.54)–(3.55): K_P = 3.5, K_I = 2.0 (integral limited to ±20 deg·s as
//!   in the legacy `pid.h`) → roll/pitch rate setpoints p_d, q_d in deg/s;
//! * rate P at 500 Hz (3.56)–(3.57): K_P = 70 → Δφ, Δθ in PWM counts;
//! * yaw: §4.1 keeps "the desired yaw angle fixed as zero", so a yaw attitude PI at 250 Hz with
//!   the legacy firmware's yaw gains (K_P = 6, K_I = 1, integral limit ±360 deg·s; the thesis
//!   quotes only the roll/pitch ones) turns the yaw error into r_d, and the yaw-rate PI at 500 Hz
//!   (3.58): K_P = 70, K_I = 16.7 (integral limited to ±166.7) acts on r_d − r. Without the angle
//!   loop, torque left over when the mixer saturates makes the yaw drift by tens of degrees;
//! * each rate output saturated to the firmware's signed 16-bit range;
//! * the X mixer (3.59) around the base PWM ω_base, every motor clipped to [0, 65535];
//! * altitude: a PID on the altitude error giving a vertical acceleration command, turned into
//!   collective thrust m (g + a_z) / (cos φ cos θ) and then into ω_base through the inverse thrust
//!   map. The thesis says only "a PID controller"; the gains put a triple closed-loop pole at
//!   −6 rad/s, and the tilt compensation (a standard choice; cos φ cos θ floored at 0.5) keeps the
//!   altitude when the tracker banks. It runs at 250 Hz with the attitude loop.
//!
//! The loops are scheduled from a 1 kHz tick: the attitude and altitude loops on every 4th tick,
//! the rate loop and mixer on every 2nd; outputs are held in between (zero-order hold).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::dynamics::{PWM_MAX, RigidBodyState, VehicleParams};
use crate::flatness::GRAVITY;

/// The physics tick rate the loops are scheduled from, Hz.
pub const TICK_HZ: u64 = 1000;
/// Ticks between attitude (and altitude) updates: 250 Hz.
pub const ATTITUDE_DIVIDER: u64 = 4;
/// Ticks between rate-loop and mixer updates: 500 Hz.
pub const RATE_DIVIDER: u64 = 2;

/// Gains and limits of the low-level loops (firmware units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FirmwareGains {
    /// Roll/pitch attitude K_P, (deg/s)/deg (3.54)–(3.55).
    pub attitude_kp: f64,
    /// Roll/pitch attitude K_I, (deg/s)/(deg·s).
    pub attitude_ki: f64,
    /// Bound on the attitude integral, deg·s.
    pub attitude_integral_limit: f64,
    /// Yaw attitude K_P, (deg/s)/deg, K_I, (deg/s)/(deg·s), and integral bound, deg·s.
    pub yaw_kp: f64,
    pub yaw_ki: f64,
    pub yaw_integral_limit: f64,
    /// Roll/pitch rate K_P, PWM/(deg/s) (3.56)–(3.57).
    pub rate_kp: f64,
    /// Yaw rate K_P, PWM/(deg/s) (3.58).
    pub yaw_rate_kp: f64,
    /// Yaw rate K_I, PWM/(deg/s·s) (3.58).
    pub yaw_rate_ki: f64,
    /// Bound on the yaw-rate integral, deg.
    pub yaw_rate_integral_limit: f64,
    /// Altitude PID gains on the altitude error: (m/s²)/m, (m/s²)/(m·s), (m/s²)/(m/s).
    pub altitude_kp: f64,
    pub altitude_ki: f64,
    pub altitude_kd: f64,
    /// Bound on the altitude integral, m·s.
    pub altitude_integral_limit: f64,
}

impl FirmwareGains {
    /// The legacy firmware's gains the thesis quotes, and the altitude PID of the module docs.
    pub fn thesis() -> Self {
        Self {
            attitude_kp: 3.5,
            attitude_ki: 2.0,
            attitude_integral_limit: 20.0,
            yaw_kp: 6.0,
            yaw_ki: 1.0,
            yaw_integral_limit: 360.0,
            rate_kp: 70.0,
            yaw_rate_kp: 70.0,
            yaw_rate_ki: 16.7,
            yaw_rate_integral_limit: 166.7,
            // (s + 6)³ = s³ + 18 s² + 108 s + 216.
            altitude_kp: 108.0,
            altitude_ki: 216.0,
            altitude_kd: 18.0,
            altitude_integral_limit: 0.5,
        }
    }
}

/// What the loops are asked to hold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Setpoint {
    /// Roll command φ_cmd, rad.
    pub roll: f64,
    /// Pitch command θ_cmd, rad.
    pub pitch: f64,
    /// Yaw command ψ_cmd, rad.
    pub yaw: f64,
    /// Altitude, m.
    pub altitude: f64,
}

/// The loops' memory: integrators and held outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Firmware {
    gains: FirmwareGains,
    params: VehicleParams,
    attitude_integral: [f64; 3],
    yaw_rate_integral: f64,
    altitude_integral: f64,
    /// Held roll/pitch/yaw rate setpoints, deg/s.
    rate_setpoint: [f64; 3],
    /// Held ω_base, PWM.
    base_pwm: f64,
    /// Held motor commands, PWM.
    pwm: [f64; 4],
}

impl Firmware {
    /// Loops at rest, motors at hover.
    pub fn new(params: VehicleParams, gains: FirmwareGains) -> Self {
        let hover = params.hover_pwm();
        Self {
            gains,
            params,
            attitude_integral: [0.0; 3],
            yaw_rate_integral: 0.0,
            altitude_integral: 0.0,
            rate_setpoint: [0.0; 3],
            base_pwm: hover,
            pwm: [hover; 4],
        }
    }

    /// Clears the integrators and returns the motors to hover.
    pub fn reset(&mut self) {
        *self = Self::new(self.params.clone(), self.gains.clone());
    }

    /// The motor commands currently held, PWM.
    pub fn pwm(&self) -> [f64; 4] {
        self.pwm
    }

    /// Runs the loops due at 1 kHz tick `tick` and returns the motor PWMs to hold until the next
    /// tick.
    // `u64::is_multiple_of` needs Rust 1.87; the workspace's MSRV is 1.85.
    #[allow(clippy::manual_is_multiple_of)]
    pub fn tick(&mut self, tick: u64, state: &RigidBodyState, setpoint: &Setpoint) -> [f64; 4] {
        let dt_att = ATTITUDE_DIVIDER as f64 / TICK_HZ as f64;
        let dt_rate = RATE_DIVIDER as f64 / TICK_HZ as f64;
        if tick % ATTITUDE_DIVIDER == 0 {
            self.attitude_loop(state, setpoint, dt_att);
            self.altitude_loop(state, setpoint, dt_att);
        }
        if tick % RATE_DIVIDER == 0 {
            self.rate_loop_and_mixer(state, dt_rate);
        }
        self.pwm
    }

    /// (3.54)–(3.55): p_d, q_d = K_P e + K_I ∫e on the roll and pitch errors in degrees; r_d
    /// likewise from the yaw error (wrapped to ±180°) with the yaw gains.
    fn attitude_loop(&mut self, state: &RigidBodyState, sp: &Setpoint, dt: f64) {
        let g = &self.gains;
        let yaw_error = (sp.yaw - state.euler.z).to_degrees();
        let errors = [
            (sp.roll - state.euler.x).to_degrees(),
            (sp.pitch - state.euler.y).to_degrees(),
            yaw_error - 360.0 * (yaw_error / 360.0).round(),
        ];
        let gains = [
            (g.attitude_kp, g.attitude_ki, g.attitude_integral_limit),
            (g.attitude_kp, g.attitude_ki, g.attitude_integral_limit),
            (g.yaw_kp, g.yaw_ki, g.yaw_integral_limit),
        ];
        for (axis, (e, (kp, ki, limit))) in errors.into_iter().zip(gains).enumerate() {
            let i = (self.attitude_integral[axis] + e * dt).clamp(-limit, limit);
            self.attitude_integral[axis] = i;
            self.rate_setpoint[axis] = kp * e + ki * i;
        }
    }

    /// The altitude PID and its tilt-compensated collective thrust → ω_base.
    fn altitude_loop(&mut self, state: &RigidBodyState, sp: &Setpoint, dt: f64) {
        let g = &self.gains;
        let e = sp.altitude - state.position.z;
        let climb = state.world_velocity().z;
        self.altitude_integral = (self.altitude_integral + e * dt)
            .clamp(-g.altitude_integral_limit, g.altitude_integral_limit);
        let a_z =
            g.altitude_kp * e + g.altitude_ki * self.altitude_integral - g.altitude_kd * climb;
        let tilt = (state.euler.x.cos() * state.euler.y.cos()).max(0.5);
        let thrust = (self.params.mass * (GRAVITY + a_z) / tilt).max(0.0);
        self.base_pwm = self.params.pwm_for_thrust(thrust / 4.0);
    }

    /// (3.56)–(3.58) and the mixer (3.59).
    fn rate_loop_and_mixer(&mut self, state: &RigidBodyState, dt: f64) {
        let g = &self.gains;
        let rates: Vector3<f64> = state.body_rates.map(f64::to_degrees);
        let d_roll = saturate_i16(g.rate_kp * (self.rate_setpoint[0] - rates.x));
        let d_pitch = saturate_i16(g.rate_kp * (self.rate_setpoint[1] - rates.y));
        let e_yaw = self.rate_setpoint[2] - rates.z;
        self.yaw_rate_integral = (self.yaw_rate_integral + e_yaw * dt)
            .clamp(-g.yaw_rate_integral_limit, g.yaw_rate_integral_limit);
        let d_yaw = saturate_i16(g.yaw_rate_kp * e_yaw + g.yaw_rate_ki * self.yaw_rate_integral);
        self.pwm = mix(self.base_pwm, d_roll, d_pitch, d_yaw);
    }
}

/// The X mixer (3.59), each motor clipped to [0, 65535].
pub fn mix(base: f64, d_roll: f64, d_pitch: f64, d_yaw: f64) -> [f64; 4] {
    let (r, p) = (d_roll / 2.0, d_pitch / 2.0);
    [
        base - r - p - d_yaw,
        base + r - p + d_yaw,
        base + r + p - d_yaw,
        base - r + p + d_yaw,
    ]
    .map(|m| m.clamp(0.0, PWM_MAX))
}

fn saturate_i16(v: f64) -> f64 {
    v.clamp(-32768.0, 32767.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::dynamics::rk4_step;

    fn fly(
        setpoint: Setpoint,
        seconds: f64,
        mut record: impl FnMut(f64, &RigidBodyState),
    ) -> RigidBodyState {
        let params = VehicleParams::crazyflie();
        let mut fw = Firmware::new(params.clone(), FirmwareGains::thesis());
        let mut s = RigidBodyState::at_rest(Vector3::new(2.0, 2.0, 1.0));
        let ticks = (seconds * TICK_HZ as f64) as u64;
        for k in 0..ticks {
            let pwm = fw.tick(k, &s, &setpoint);
            s = rk4_step(&params, &s, &pwm, 1.0 / TICK_HZ as f64);
            record((k + 1) as f64 / TICK_HZ as f64, &s);
        }
        s
    }

    #[test]
    fn hover_setpoint_holds_hover() {
        let sp = Setpoint {
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.0,
            altitude: 1.0,
        };
        let s = fly(sp, 2.0, |_, _| {});
        assert!((s.position - Vector3::new(2.0, 2.0, 1.0)).norm() < 1e-9);
        assert!(s.euler.norm() < 1e-9);
    }

    #[test]
    fn roll_step_settles_without_oscillation() {
        for (roll_deg, axis) in [(10.0, 0), (-20.0, 0), (15.0, 1)] {
            let target = f64::to_radians(roll_deg);
            let sp = Setpoint {
                roll: if axis == 0 { target } else { 0.0 },
                pitch: if axis == 1 { target } else { 0.0 },
                yaw: 0.0,
                altitude: 1.0,
            };
            let mut trace = Vec::new();
            fly(sp, 5.0, |t, s| trace.push((t, s.euler[axis], s.position.z)));
            let err: Vec<f64> = trace
                .iter()
                .map(|&(_, a, _)| (a - target) / target)
                .collect();
            // The legacy gains make a slow loop: the P part rises with τ ≈ 1/K_P ≈ 0.3 s, the
            // integral adds one overshoot that decays with the PI zero (K_I/K_P ≈ 0.57 rad/s).
            // Within 15 % of the step after 0.6 s, within 2 % after 5 s.
            let at = |t: f64| err[(t * TICK_HZ as f64) as usize - 1];
            for &e in &err[600..] {
                assert!(e.abs() < 0.15, "{roll_deg}: error {e} after 0.6 s");
            }
            assert!(at(5.0).abs() < 0.02, "{roll_deg}: {}", at(5.0));
            // No oscillation: the error changes sign at most once (one overshoot, no ringing)
            // and the overshoot stays under 12 % of the step.
            let crossings = err.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
            assert!(crossings <= 1, "{roll_deg}: {crossings} sign changes");
            let overshoot = err.iter().cloned().fold(0.0_f64, f64::max);
            assert!(overshoot < 0.12, "{roll_deg}: overshoot {overshoot}");
            // The altitude loop holds the height while banked.
            for &(_, _, z) in &trace {
                assert!((z - 1.0).abs() < 0.05, "{roll_deg}: altitude {z}");
            }
        }
    }

    #[test]
    fn mixer_clips_to_pwm_range() {
        let m = mix(60000.0, 20000.0, 0.0, 0.0);
        assert_eq!(m, [50000.0, PWM_MAX, PWM_MAX, 50000.0]);
        let m = mix(1000.0, 0.0, 4000.0, 0.0);
        assert_eq!(m, [0.0, 0.0, 3000.0, 3000.0]);
    }
}
