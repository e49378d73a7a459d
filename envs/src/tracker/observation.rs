//! The observations of the tracker's presets (docs/tracker.md, "Presets").
//!
//! **`thesis`**: (4.20)–(4.21) in SI units, as [`observation`] builds it.
//!
//! **`default`**, [`DEFAULT_OBSERVATION_DIM`] = 21 numbers, each divided by a fixed scale
//! ([`scale`]) so that its typical magnitude is O(1):
//!
//! | index | value | scale |
//! |---|---|---|
//! | 0, 1 | Pₓ − x, P_y − y (4.20) | 0.1 m |
//! | 2, 3 | Ṗₓ − ẋ, Ṗ_y − ẏ (4.20) | 0.5 m/s |
//! | 4, 5 | A(t−1) − A(t−2), roll and pitch (4.21) | 0.1 rad |
//! | 6 | z | 1 m |
//! | 7, 8 | P̈ₓ, P̈_y, the reference acceleration (4.12) | 5 m/s² |
//! | 9 + 4k … 12 + 4k | Pₓ(t+hₖ) − x, P_y(t+hₖ) − y, Ṗₓ(t+hₖ) − ẋ, Ṗ_y(t+hₖ) − ẏ | 0.5 m, 1 m/s |
//!
//! with hₖ = 0.1, 0.2, 0.3 s ([`PREVIEW_HORIZONS`]): the reference ahead minus the vehicle's
//! position and velocity now (past the trajectory's end the reference holds its final point,
//! [`TrackerTrajectory::reference`]). The absolute x and y of (4.21) are left out: a tracker
//! must not depend on where in the box it flies. The scales: Table 4.2's position threshold is
//! 4 cm and good trackers err by ≈ 10 cm, the velocity threshold is 0.5 m/s; 0.1 rad is one
//! step at about Table 4.2's 600 °/s; g·tan 30° ≈ 5.7 m/s² bounds the reference acceleration;
//! at the trajectories' speeds (≈ 1–2 m/s typical) the reference moves 0.1–0.6 m and changes its
//! velocity by up to ≈ 1.5 m/s in 0.3 s.

use super::TrackerPreset;
use super::dynamics::RigidBodyState;
use super::trajectories::Reference;
use super::trajectories::TrackerTrajectory;
use crate::bspline::SplineError;
use nalgebra::Vector3;

/// Length of the `thesis` preset's observation vector (4.21).
pub const OBSERVATION_DIM: usize = 9;

/// The full state of the simulation at an agent step, for classical controllers and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSnapshot {
    /// Time since the start of the episode, s.
    pub time: f64,
    pub body: RigidBodyState,
    /// World-frame velocity, m/s.
    pub velocity: Vector3<f64>,
    /// The reference at `time`.
    pub reference: Reference,
    /// The last applied (clipped) action A(t−1), rad.
    pub last_action: [f64; 2],
}

impl TrackerSnapshot {
    /// The four tracked errors (Pₓ−x, P_y−y, Ṗₓ−ẋ, Ṗ_y−ẏ) of (4.20).
    pub fn errors(&self) -> [f64; 4] {
        [
            self.reference.position.x - self.body.position.x,
            self.reference.position.y - self.body.position.y,
            self.reference.velocity.x - self.velocity.x,
            self.reference.velocity.y - self.velocity.y,
        ]
    }
}

/// The observation (4.21) of a state (module docs): `snapshot.last_action` is A(t−1),
/// `action_before_last` is A(t−2). Non-finite values (a diverged state, which terminates the
/// episode) are written as 0 so a network never sees NaN. The environment and the embedding
/// API (`knotfly_policies::Tracker`) both build their observations here.
pub fn observation(
    snapshot: &TrackerSnapshot,
    action_before_last: [f64; 2],
) -> [f32; OBSERVATION_DIM] {
    let [ex, ey, evx, evy] = snapshot.errors();
    let a = snapshot.last_action;
    let p = snapshot.body.position;
    let values = [
        ex,
        ey,
        evx,
        evy,
        a[0] - action_before_last[0],
        a[1] - action_before_last[1],
        p.x,
        p.y,
        p.z,
    ];
    values.map(|v| if v.is_finite() { v as f32 } else { 0.0 })
}

/// Length of the `default` observation.
pub const DEFAULT_OBSERVATION_DIM: usize = 9 + 4 * PREVIEW_HORIZONS.len();

/// The preview's look-ahead times, s.
pub const PREVIEW_HORIZONS: [f64; 3] = [0.1, 0.2, 0.3];

/// The `default` observation's scales (module docs): each value is divided by its scale.
pub mod scale {
    /// Position errors now, m.
    pub const POSITION: f64 = 0.1;
    /// Velocity errors now, m/s.
    pub const VELOCITY: f64 = 0.5;
    /// The action difference A(t−1) − A(t−2), rad.
    pub const ACTION_CHANGE: f64 = 0.1;
    /// Altitude, m.
    pub const ALTITUDE: f64 = 1.0;
    /// Reference acceleration, m/s².
    pub const ACCELERATION: f64 = 5.0;
    /// Previewed reference position minus the position now, m.
    pub const PREVIEW_POSITION: f64 = 0.5;
    /// Previewed reference velocity minus the velocity now, m/s.
    pub const PREVIEW_VELOCITY: f64 = 1.0;
}

/// The `default` observation (module docs) of the vehicle in `snapshot` flying `trajectory`;
/// `snapshot.last_action` is A(t−1), `action_before_last` A(t−2). Non-finite values are written
/// as 0, as in the thesis's observation.
pub fn default_observation(
    snapshot: &TrackerSnapshot,
    action_before_last: [f64; 2],
    trajectory: &TrackerTrajectory,
) -> Result<[f32; DEFAULT_OBSERVATION_DIM], SplineError> {
    let [ex, ey, evx, evy] = snapshot.errors();
    let a = snapshot.last_action;
    let p = snapshot.body.position;
    let v = snapshot.velocity;
    let acc = snapshot.reference.acceleration;
    let mut values = [0.0; DEFAULT_OBSERVATION_DIM];
    values[..9].copy_from_slice(&[
        ex / scale::POSITION,
        ey / scale::POSITION,
        evx / scale::VELOCITY,
        evy / scale::VELOCITY,
        (a[0] - action_before_last[0]) / scale::ACTION_CHANGE,
        (a[1] - action_before_last[1]) / scale::ACTION_CHANGE,
        p.z / scale::ALTITUDE,
        acc.x / scale::ACCELERATION,
        acc.y / scale::ACCELERATION,
    ]);
    for (k, h) in PREVIEW_HORIZONS.iter().enumerate() {
        let r = trajectory.reference(snapshot.time + h)?;
        values[9 + 4 * k..13 + 4 * k].copy_from_slice(&[
            (r.position.x - p.x) / scale::PREVIEW_POSITION,
            (r.position.y - p.y) / scale::PREVIEW_POSITION,
            (r.velocity.x - v.x) / scale::PREVIEW_VELOCITY,
            (r.velocity.y - v.y) / scale::PREVIEW_VELOCITY,
        ]);
    }
    Ok(values.map(|v| if v.is_finite() { v as f32 } else { 0.0 }))
}

/// Writes `preset`'s observation into `out` (whose length must be
/// [`TrackerPreset::observation_dim`]; extra or missing entries are not touched).
pub fn write_observation(
    preset: TrackerPreset,
    snapshot: &TrackerSnapshot,
    action_before_last: [f64; 2],
    trajectory: &TrackerTrajectory,
    out: &mut [f32],
) -> Result<(), SplineError> {
    let fill = |out: &mut [f32], values: &[f32]| {
        for (o, v) in out.iter_mut().zip(values) {
            *o = *v;
        }
    };
    match preset {
        TrackerPreset::Thesis => fill(out, &observation(snapshot, action_before_last)),
        TrackerPreset::Default => fill(
            out,
            &default_observation(snapshot, action_before_last, trajectory)?,
        ),
    }
    Ok(())
}
