//! The replanner's world (thesis §3.2.2, §3.4.1, §3.5): a square arena with a Poisson forest of
//! vertical cylinders, random start and goal, and the vehicle's narrow sector sensor.
//!
//! * Obstacle count ~ Poisson(ρ · area) (3.37), centres uniform in the arena, radii uniform.
//! * Start and goal uniform in the arena with ‖goal − start‖ ≥ a minimum distance, so the
//!   straight initial plan has a random heading (the thesis's generalisation argument, §3.5).
//! * No obstacle is placed within `keep_clear` of the start or the goal (a flight that starts
//!   inside an obstacle is not a test of the replanner), nor inside the `start_view` sector ahead
//!   of the start (the flight begins at cruise speed, so an obstacle already close ahead at t = 0
//!   would test the start, not the replanner); such draws are redrawn, keeping the Poisson count.
//! * The sensor sees an obstacle when any part of its disc lies inside the sector of half-angle
//!   fov/2 about the velocity direction and radius `range`.

use crate::bspline::Point;
use rand::Rng;
use rand_distr::{Distribution, Poisson};
use serde::{Deserialize, Serialize};

/// A vertical cylinder, seen from above as a disc.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub center: Point,
    pub radius: f64,
}

impl Obstacle {
    pub fn new(x: f64, y: f64, radius: f64) -> Self {
        Self {
            center: Point::new(x, y),
            radius,
        }
    }

    /// True when all three numbers are finite and the radius is non-negative.
    pub fn is_valid(&self) -> bool {
        self.center.iter().all(|c| c.is_finite()) && self.radius.is_finite() && self.radius >= 0.0
    }
}

/// How forests are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForestConfig {
    /// Side of the square arena [0, side]², metres.
    pub arena_side: f64,
    /// Obstacle density ρ, obstacles per m².
    pub density: f64,
    /// Obstacle radius range [min, max], metres.
    pub radius_range: (f64, f64),
    /// Minimum start–goal distance, metres.
    pub min_start_goal_distance: f64,
    /// No obstacle edge comes closer than this to the start or the goal, metres.
    pub keep_clear: f64,
    /// No obstacle lies in this sector at the start, looking toward the goal. A property of the
    /// world, not of the vehicle's sensor, so every preset flies the same forests.
    pub start_view: Sensor,
}

/// One scenario: the obstacles and the mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forest {
    pub obstacles: Vec<Obstacle>,
    pub start: Point,
    pub goal: Point,
}

impl ForestConfig {
    /// Draws a forest and a mission from `rng`.
    pub fn sample(&self, rng: &mut impl Rng) -> Forest {
        let side = self.arena_side;
        let uniform_point = |rng: &mut dyn rand::RngCore| {
            Point::new(rng.random::<f64>() * side, rng.random::<f64>() * side)
        };
        let (start, goal) = loop {
            let (s, g) = (uniform_point(rng), uniform_point(rng));
            if (g - s).norm() >= self.min_start_goal_distance {
                break (s, g);
            }
        };
        let mean = self.density * side * side;
        let count = if mean > 0.0 {
            Poisson::new(mean)
                .map(|d| d.sample(rng) as usize)
                .unwrap_or(0)
        } else {
            0
        };
        let (r_min, r_max) = self.radius_range;
        let obstacles = (0..count)
            .map(|_| {
                loop {
                    let radius = r_min + (r_max - r_min) * rng.random::<f64>();
                    let center = uniform_point(rng);
                    let clear = |p: Point| (center - p).norm() - radius >= self.keep_clear;
                    let o = Obstacle { center, radius };
                    let hidden = !self.start_view.senses(start, goal - start, &o);
                    if clear(start) && clear(goal) && hidden {
                        break o;
                    }
                }
            })
            .collect();
        Forest {
            obstacles,
            start,
            goal,
        }
    }
}

/// A forward-looking sector sensor (§3.2.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Total field of view, degrees.
    pub fov_deg: f64,
    /// Range, metres.
    pub range: f64,
}

impl Sensor {
    /// True when any part of the obstacle's disc lies inside the sector with its apex at
    /// `position`, centred on the direction of `velocity`. A zero velocity senses nothing.
    pub fn senses(&self, position: Point, velocity: Point, obstacle: &Obstacle) -> bool {
        let speed = velocity.norm();
        if speed <= 0.0 || !speed.is_finite() {
            return false;
        }
        let forward = velocity / speed;
        let left = Point::new(-forward.y, forward.x);
        let rel = obstacle.center - position;
        // Obstacle centre in the sensor frame: x forward, y left.
        let local = Point::new(rel.dot(&forward), rel.dot(&left));
        distance_to_sector(local, 0.5 * self.fov_deg.to_radians(), self.range) < obstacle.radius
    }

    /// The obstacles of `obstacles` sensed from `position` flying along `velocity`.
    pub fn sense<'a>(
        &'a self,
        position: Point,
        velocity: Point,
        obstacles: &'a [Obstacle],
    ) -> impl Iterator<Item = (usize, &'a Obstacle)> + 'a {
        obstacles
            .iter()
            .enumerate()
            .filter(move |(_, o)| self.senses(position, velocity, o))
    }
}

/// Euclidean distance from `q` (sensor frame) to the closed sector {r ≤ range, |bearing| ≤ half}
/// with its apex at the origin. Zero inside. The sector is convex for half ≤ 90°.
fn distance_to_sector(q: Point, half: f64, range: f64) -> f64 {
    let r = q.norm();
    let bearing = q.y.atan2(q.x);
    if bearing.abs() <= half {
        // Inside the wedge: only the arc can be the nearest boundary.
        return (r - range).max(0.0);
    }
    // Outside the wedge: nearest point is on one of the two edge segments.
    let edge = |sign: f64| {
        let dir = Point::new(half.cos(), sign * half.sin());
        let t = q.dot(&dir).clamp(0.0, range);
        (q - dir * t).norm()
    };
    edge(1.0).min(edge(-1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    const SENSOR: Sensor = Sensor {
        fov_deg: 20.0,
        range: 4.0,
    };

    fn senses_at(x: f64, y: f64, r: f64) -> bool {
        SENSOR.senses(
            Point::zeros(),
            Point::new(10.0, 0.0),
            &Obstacle::new(x, y, r),
        )
    }

    #[test]
    fn range_boundary() {
        // Disc edge just inside / just outside 4 m straight ahead.
        assert!(senses_at(4.0 + 0.2 - 1e-6, 0.0, 0.2));
        assert!(!senses_at(4.0 + 0.2 + 1e-6, 0.0, 0.2));
    }

    #[test]
    fn fov_boundary() {
        // An obstacle at 3 m range, just inside / outside the 10° half-angle edge.
        let half = 10f64.to_radians();
        let dir = Point::new(half.cos(), half.sin());
        let normal = Point::new(-half.sin(), half.cos());
        let r = 0.2;
        let inside = dir * 3.0 + normal * (r - 1e-6);
        let outside = dir * 3.0 + normal * (r + 1e-6);
        assert!(senses_at(inside.x, inside.y, r));
        assert!(!senses_at(outside.x, outside.y, r));
        // Mirror on the right edge.
        assert!(senses_at(inside.x, -inside.y, r));
        assert!(!senses_at(outside.x, -outside.y, r));
    }

    #[test]
    fn behind_and_heading() {
        assert!(!senses_at(-1.0, 0.0, 0.3));
        // Flying along +y, an obstacle ahead on +y is sensed.
        let o = Obstacle::new(0.0, 2.0, 0.2);
        assert!(SENSOR.senses(Point::zeros(), Point::new(0.0, 3.0), &o));
        assert!(!SENSOR.senses(Point::zeros(), Point::new(3.0, 0.0), &o));
        assert!(!SENSOR.senses(Point::zeros(), Point::zeros(), &o));
    }

    #[test]
    fn forest_respects_its_config() {
        let cfg = ForestConfig {
            arena_side: 20.0,
            density: 0.1,
            radius_range: (0.15, 0.35),
            min_start_goal_distance: 16.0,
            keep_clear: 1.0,
            start_view: SENSOR,
        };
        let mut rng = StdRng::seed_from_u64(3);
        let mut total = 0;
        for _ in 0..200 {
            let f = cfg.sample(&mut rng);
            assert!((f.goal - f.start).norm() >= 16.0);
            for o in &f.obstacles {
                assert!((0.15..=0.35).contains(&o.radius));
                assert!((0.0..=20.0).contains(&o.center.x) && (0.0..=20.0).contains(&o.center.y));
                assert!((o.center - f.start).norm() - o.radius >= 1.0);
                assert!(!SENSOR.senses(f.start, f.goal - f.start, o));
            }
            total += f.obstacles.len();
        }
        let mean = total as f64 / 200.0;
        // Poisson(40): the mean of 200 draws is within 40 ± 4·√(40/200).
        assert!(
            (mean - 40.0).abs() < 4.0 * (40.0f64 / 200.0).sqrt(),
            "mean {mean}"
        );
    }
}
