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

/// [`planar_flat_state`]'s attitude and body rates for many samples at one constant yaw, with no
/// trigonometry and no square root per sample (the replanner's constraint checks call it
/// hundreds of times per candidate). In planar flight (f = (a, g)) with the yaw's axes
/// e_φ = (sin ψ, −cos ψ) and e_θ = (cos ψ, sin ψ), (3.18)–(3.19) reduce to
/// sin φ = a·e_φ / ‖f‖ and tan θ = a·e_θ / g (because ‖f‖ cos φ = √((a·e_θ)² + g²)), and
/// ‖ż_B‖² = (‖j‖²‖f‖² − (j·a)²)/‖f‖⁴. Roll and pitch are asin of their sines, which is monotonic,
/// so a limit |φ|, |θ| ≤ tilt is checked on squared sines; the angle is computed only when asked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarAttitude {
    roll_axis: nalgebra::Vector2<f64>,
    pitch_axis: nalgebra::Vector2<f64>,
}

/// What [`PlanarAttitude::at`] returns for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltAndRate {
    /// sin(max(|φ|, |θ|)), in [0, 1].
    pub tilt_sine: f64,
    /// ‖(p, q, r)‖, rad/s.
    pub body_rate: f64,
}

impl TiltAndRate {
    /// max(|φ|, |θ|) in radians.
    pub fn tilt(&self) -> f64 {
        self.tilt_sine.asin()
    }
}

impl PlanarAttitude {
    pub fn new(yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Self {
            roll_axis: nalgebra::Vector2::new(s, -c),
            pitch_axis: nalgebra::Vector2::new(c, s),
        }
    }

    /// sin²(max(|φ|, |θ|)) for acceleration `acc` (planar flight is never free fall: f has the
    /// vertical component g).
    pub fn tilt_sine_squared(&self, acc: nalgebra::Vector2<f64>) -> f64 {
        let [(roll, f2), (pitch, pitch_f2)] = self.sine_squared_parts(acc);
        (roll / f2).max(pitch / pitch_f2)
    }

    /// The gradient of the tilt max(|φ|, |θ|) with respect to the acceleration, radians per
    /// m/s²: with x = a·e_φ, y = a·e_θ, |φ| = atan(|x| / √(y² + g²)) and |θ| = atan(|y| / g),
    /// differentiated where each is the larger (0 where the tilt is 0).
    pub fn tilt_gradient(&self, acc: nalgebra::Vector2<f64>) -> nalgebra::Vector2<f64> {
        let g2 = GRAVITY * GRAVITY;
        let (x, y) = (acc.dot(&self.roll_axis), acc.dot(&self.pitch_axis));
        let [(roll, f2), (pitch, pitch_f2)] = self.sine_squared_parts(acc);
        if roll * pitch_f2 >= pitch * f2 {
            let w = (y * y + g2).sqrt();
            let sign = if x == 0.0 { 0.0 } else { x.signum() };
            (self.roll_axis * (sign * w) - self.pitch_axis * (x.abs() * y / w)) / f2
        } else {
            let sign = if y == 0.0 { 0.0 } else { y.signum() };
            self.pitch_axis * (sign * GRAVITY / (y * y + g2))
        }
    }

    /// sin²φ and sin²θ as (numerator, denominator) pairs, ((a·e_φ)², ‖f‖²) and
    /// ((a·e_θ)², (a·e_θ)² + g²), so that a caller comparing them with a limit need not divide.
    pub fn sine_squared_parts(&self, acc: nalgebra::Vector2<f64>) -> [(f64, f64); 2] {
        let g2 = GRAVITY * GRAVITY;
        let roll = acc.dot(&self.roll_axis);
        let pitch = acc.dot(&self.pitch_axis);
        [
            (roll * roll, acc.norm_squared() + g2),
            (pitch * pitch, pitch * pitch + g2),
        ]
    }

    /// An upper bound on sin²(max(|φ|, |θ|)) for every acceleration in the convex hull of
    /// `hull`: with X = max |b·e| over the hull's points for e = e_φ or e_θ, sin² ≤ X²/(X² + g²)
    /// for both (‖f‖² ≥ (a·e_φ)² + g², and x²/(x² + g²) grows with |x|).
    pub fn tilt_sine_squared_bound(&self, hull: &[nalgebra::Vector2<f64>]) -> f64 {
        let g2 = GRAVITY * GRAVITY;
        [self.roll_axis, self.pitch_axis]
            .into_iter()
            .map(|axis| {
                let x = hull.iter().map(|b| b.dot(&axis).abs()).fold(0.0, f64::max);
                x * x / (x * x + g2)
            })
            .fold(0.0, f64::max)
    }

    /// ‖(p, q, r)‖² = ‖ż_B‖² for acceleration `acc` and jerk `jerk` (r = 0 at constant yaw).
    pub fn body_rate_squared(acc: nalgebra::Vector2<f64>, jerk: nalgebra::Vector2<f64>) -> f64 {
        let f2 = acc.norm_squared() + GRAVITY * GRAVITY;
        let along = jerk.dot(&acc);
        ((jerk.norm_squared() * f2 - along * along) / (f2 * f2)).max(0.0)
    }

    /// Tilt and body rate of planar flight with acceleration `acc` and jerk `jerk`: the same
    /// quantities as [`planar_flat_state`].
    pub fn at(&self, acc: nalgebra::Vector2<f64>, jerk: nalgebra::Vector2<f64>) -> TiltAndRate {
        TiltAndRate {
            tilt_sine: self.tilt_sine_squared(acc).sqrt(),
            body_rate: Self::body_rate_squared(acc, jerk).sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_attitude_equals_the_flat_state() {
        let mut h = 3u64;
        let mut next = || {
            h = crate::seeding::mix(h);
            (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..10_000 {
            let yaw = 4.0 * next();
            let acc = nalgebra::Vector2::new(30.0 * next(), 30.0 * next());
            let jerk = nalgebra::Vector2::new(300.0 * next(), 300.0 * next());
            let flat = planar_flat_state(1.0, acc, jerk, yaw);
            let fast = PlanarAttitude::new(yaw).at(acc, jerk);
            let tilt = flat.roll.abs().max(flat.pitch.abs());
            assert!((fast.tilt() - tilt).abs() < 1e-9, "{acc} {yaw}");
            assert!(
                (fast.body_rate - flat.body_rates.norm()).abs() < 1e-9 * (1.0 + fast.body_rate)
            );
        }
    }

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
