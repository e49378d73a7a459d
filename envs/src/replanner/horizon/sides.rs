//! The sides of an obstacle cluster: the lateral [`Bump`]s that carry a plan past a cluster on
//! its left or its right, and the clusters themselves ([`cluster_of`]).

use super::super::decision::closest_parameter;
use crate::bspline::{Point, SplineError, Trajectory};
use crate::forest::Obstacle;

/// A lateral shift of the initial guess at one conflict group: the free points near the base
/// plan's closest parameter to the group move by `shift` along the plan's left normal there,
/// tapering to nothing over [`taper_m`] metres before and after.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bump {
    /// The base plan's normalised time closest to the group's mean centre.
    pub at: f64,
    /// The plan's left normal there.
    pub normal: Point,
    /// Metres along `normal` (negative: to the right).
    pub shift: f64,
    /// Half the group's extent along the plan, metres.
    pub half_width: f64,
    /// The first obstacle of the cluster it passes.
    pub cluster: usize,
}

/// Length over which a [`Bump`] of `shift` metres tapers to nothing: that of a smooth lateral
/// step of `shift` at the cruise speed with about half the acceleration limit, 10 √|shift|
/// metres, and at least 4.
pub fn taper_m(shift: f64) -> f64 {
    (10.0 * shift.abs().sqrt()).max(4.0)
}
/// How far a bump clears a group's inflated discs, metres.
pub const BUMP_CLEARANCE_M: f64 = 0.2;

/// The two bumps (left, right) that carry the base plan past `group` of `obstacles`.
pub fn bumps_around(
    base: &Trajectory,
    obstacles: &[Obstacle],
    group: &[usize],
    reach_extra: f64,
    from: f64,
) -> Result<[Bump; 2], SplineError> {
    let centre = group.iter().map(|&i| obstacles[i].center).sum::<Point>() / group.len() as f64;
    let at = closest_parameter(&base.spline, centre, from)?;
    let mut state = [Point::zeros(); 2];
    base.state_at(at, &mut state)?;
    let tangent = state[1]
        .try_normalize(0.0)
        .unwrap_or_else(|| Point::new(1.0, 0.0));
    let normal = Point::new(-tangent.y, tangent.x);
    let (mut left, mut right, mut half_width) = (0.0f64, 0.0f64, 0.0f64);
    for &i in group {
        let o = obstacles[i];
        let rel = o.center - state[0];
        let reach = o.radius + reach_extra + BUMP_CLEARANCE_M;
        left = left.max(rel.dot(&normal) + reach);
        right = right.min(rel.dot(&normal) - reach);
        half_width = half_width.max(rel.dot(&tangent).abs() + reach);
    }
    let bump = |shift| Bump {
        at,
        normal,
        shift,
        half_width,
        cluster: group[0],
    };
    Ok([bump(left), bump(right)])
}

/// Adds to `points` (one per control point of `free`, of `base`) the displacement every bump
/// asks for: the bump's shift along its normal, full within its half width of the bump's centre
/// and tapering linearly to nothing over [`taper_m`] metres (before the centre, over at most the
/// room left after the first free point, so that the ramp starts where the free points start).
pub fn add_bumps(
    base: &Trajectory,
    free: &[usize],
    bumps: &[Bump],
    speed: f64,
    points: &mut [Point],
) {
    let metres_per_u = speed * base.duration();
    let first = free
        .first()
        .and_then(|&i| base.spline.greville(i).ok())
        .unwrap_or(0.0);
    for (v, &i) in points.iter_mut().zip(free) {
        let Ok(g) = base.spline.greville(i) else {
            continue;
        };
        for b in bumps {
            let along = ((g - b.at) * metres_per_u).abs();
            let room = ((b.at - first) * metres_per_u - b.half_width).max(1.0);
            let taper = match g < b.at {
                true => taper_m(b.shift).min(room),
                false => taper_m(b.shift),
            };
            let w = (1.0 - (along - b.half_width).max(0.0) / taper).max(0.0);
            v.x += b.normal.x * b.shift * w;
            v.y += b.normal.y * b.shift * w;
        }
    }
}

/// The cluster of obstacle `first` among `obstacles`: every obstacle linked to it by a chain of
/// obstacles whose discs, each grown by `reach`, overlap: no vehicle passes between two linked
/// obstacles, so a plan passes a whole cluster on one side.
pub fn cluster_of(obstacles: &[Obstacle], first: usize, reach: f64) -> Vec<usize> {
    let mut cluster = vec![first];
    let mut next = 0;
    while next < cluster.len() {
        let o = obstacles[cluster[next]];
        next += 1;
        for (j, other) in obstacles.iter().enumerate() {
            let linked = (other.center - o.center).norm() < o.radius + other.radius + 2.0 * reach;
            if linked && !cluster.contains(&j) {
                cluster.push(j);
            }
        }
    }
    cluster
}
