//! A spline flown in real time.

use super::{BSpline, Point, SplineError};
use serde::{Deserialize, Serialize};

/// A spline flown in real time: t = u·T for a duration T seconds. The k-th time derivative is
/// the k-th normalised derivative divided by Tᵏ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TrajectoryParts")]
pub struct Trajectory {
    pub spline: BSpline,
    duration: f64,
}

/// A [`Trajectory`] as serialised, before validation.
#[derive(Deserialize)]
struct TrajectoryParts {
    spline: BSpline,
    duration: f64,
}

impl TryFrom<TrajectoryParts> for Trajectory {
    type Error = SplineError;

    fn try_from(parts: TrajectoryParts) -> Result<Self, SplineError> {
        Self::new(parts.spline, parts.duration)
    }
}

impl Trajectory {
    pub fn new(spline: BSpline, duration: f64) -> Result<Self, SplineError> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(SplineError::InvalidDuration { duration });
        }
        Ok(Self { spline, duration })
    }

    /// Duration T in seconds.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Position and real-time derivatives at normalised time u: `out[k]` = dᵏp/dtᵏ.
    pub fn state_at(&self, u: f64, out: &mut [Point]) -> Result<(), SplineError> {
        self.spline.derivatives(u, out)?;
        let mut scale = 1.0;
        for d in out.iter_mut() {
            *d *= scale;
            scale /= self.duration;
        }
        Ok(())
    }
}
