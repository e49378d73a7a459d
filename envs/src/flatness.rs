//! Differential flatness of the quadrotor (thesis §3.2.1): thrust, attitude and body rates from
//! the flat outputs (x, y, z, ψ) and their derivatives, for a constant yaw ψ.
//!
//! With f = (ẍ, ÿ, z̈ + g) the specific-force vector the rotors must produce:
//! * thrust U₁ = m‖f‖ (3.17),
//! * roll φ = asin((ẍ sinψ − ÿ cosψ)/‖f‖) (3.18), pitch θ = asin((ẍ cosψ + ÿ sinψ)/(‖f‖ cosφ))
//!   (3.19, with the sign of the ÿ term as the rotation matrix of (3.3)–(3.4) gives it; the
//!   printed "−" is a typo),
//! * body rates from jerk: the thrust direction z_B = f/‖f‖ moves with ż_B = (j − (j·z_B) z_B)/‖f‖,
//!   so p = −ż_B·y_B, q = ż_B·x_B, and r = ψ̇ (z_W·z_B) = 0 for constant yaw (Mellinger & Kumar
//!   2011).

use nalgebra::Vector3;

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// Thrust, attitude and body rates that fly a given acceleration and jerk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatState {
    /// Collective thrust U₁, newtons (3.17).
    pub thrust: f64,
    /// Roll φ, radians (3.18).
    pub roll: f64,
    /// Pitch θ, radians (3.19).
    pub pitch: f64,
    /// Body rates (p, q, r), rad/s.
    pub body_rates: Vector3<f64>,
}

impl FlatState {
    /// The angle between the thrust axis and the vertical, radians.
    pub fn tilt(&self) -> f64 {
        (self.roll.cos() * self.pitch.cos()).clamp(-1.0, 1.0).acos()
    }
}

/// Flat state for mass `mass`, acceleration `acc` and jerk `jerk` (world frame, z up) at
/// constant yaw `yaw`. Free fall (f = 0) has no defined attitude; it returns zero angles and rates.
pub fn flat_state(mass: f64, acc: Vector3<f64>, jerk: Vector3<f64>, yaw: f64) -> FlatState {
    let f = acc + Vector3::new(0.0, 0.0, GRAVITY);
    let norm = f.norm();
    if norm <= f64::EPSILON {
        return FlatState {
            thrust: 0.0,
            roll: 0.0,
            pitch: 0.0,
            body_rates: Vector3::zeros(),
        };
    }
    let (sin_yaw, cos_yaw) = yaw.sin_cos();
    let roll = ((acc.x * sin_yaw - acc.y * cos_yaw) / norm)
        .clamp(-1.0, 1.0)
        .asin();
    let pitch = ((acc.x * cos_yaw + acc.y * sin_yaw) / (norm * roll.cos()))
        .clamp(-1.0, 1.0)
        .asin();
    let z_b = f / norm;
    let x_c = Vector3::new(cos_yaw, sin_yaw, 0.0);
    let y_b = z_b.cross(&x_c).normalize();
    let x_b = y_b.cross(&z_b);
    let z_b_dot = (jerk - z_b * jerk.dot(&z_b)) / norm;
    FlatState {
        thrust: mass * norm,
        roll,
        pitch,
        body_rates: Vector3::new(-z_b_dot.dot(&y_b), z_b_dot.dot(&x_b), 0.0),
    }
}

/// [`flat_state`] for planar flight at constant altitude (z̈ = z⃛ = 0).
pub fn planar_flat_state(
    mass: f64,
    acc: nalgebra::Vector2<f64>,
    jerk: nalgebra::Vector2<f64>,
    yaw: f64,
) -> FlatState {
    flat_state(
        mass,
        Vector3::new(acc.x, acc.y, 0.0),
        Vector3::new(jerk.x, jerk.y, 0.0),
        yaw,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_level_with_weight_thrust() {
        let s = flat_state(0.5, Vector3::zeros(), Vector3::zeros(), 0.3);
        assert!((s.thrust - 0.5 * GRAVITY).abs() < 1e-12);
        assert!(s.roll.abs() < 1e-12 && s.pitch.abs() < 1e-12);
        assert!(s.body_rates.norm() < 1e-12);
    }

    #[test]
    fn constant_forward_acceleration_tilts_by_atan_a_over_g() {
        for a in [0.5, 3.0, 15.0] {
            // Yaw 0, acceleration along +x: pure pitch.
            let s = flat_state(1.0, Vector3::new(a, 0.0, 0.0), Vector3::zeros(), 0.0);
            assert!((s.pitch - (a / GRAVITY).atan()).abs() < 1e-12, "a = {a}");
            assert!(s.roll.abs() < 1e-12);
            // Acceleration along +y at yaw 0: pure roll, negative (right-hand rule about x).
            let s = flat_state(1.0, Vector3::new(0.0, a, 0.0), Vector3::zeros(), 0.0);
            assert!((s.roll + (a / GRAVITY).atan()).abs() < 1e-12, "a = {a}");
            assert!(s.pitch.abs() < 1e-12);
            assert!((s.tilt() - (a / GRAVITY).atan()).abs() < 1e-12);
            assert!((s.thrust - (a * a + GRAVITY * GRAVITY).sqrt()).abs() < 1e-12);
        }
    }

    #[test]
    fn body_rate_equals_tilt_rate_for_planar_jerk() {
        // a_x(t) = j t: the tilt is atan(j t / g); its rate at t = 0 is j / g about the y axis.
        let j = 5.0;
        let s = flat_state(1.0, Vector3::zeros(), Vector3::new(j, 0.0, 0.0), 0.0);
        assert!((s.body_rates.y - j / GRAVITY).abs() < 1e-12);
        assert!(s.body_rates.x.abs() < 1e-12);
        // Finite difference of the pitch confirms it away from t = 0.
        let (t, h) = (0.4, 1e-6);
        let pitch =
            |t: f64| flat_state(1.0, Vector3::new(j * t, 0.0, 0.0), Vector3::zeros(), 0.0).pitch;
        let fd = (pitch(t + h) - pitch(t - h)) / (2.0 * h);
        let s = flat_state(
            1.0,
            Vector3::new(j * t, 0.0, 0.0),
            Vector3::new(j, 0.0, 0.0),
            0.0,
        );
        assert!((s.body_rates.y - fd).abs() < 1e-6);
    }
}
