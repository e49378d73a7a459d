//! The replanner's world (thesis §3.2.2, §3.4.1, §3.5; docs/replanner.md, "World"): a forest
//! crossing. A square of Poisson-distributed vertical cylinders, and a straight mission that
//! crosses it.
//!
//! * Obstacle count ~ Poisson(ρ · side²) (3.37), centres uniform in the square, radii uniform.
//!   Nothing is cleared around the path.
//! * A random heading and lateral offset give a straight *chord* through the square at least
//!   `min_chord` long (the thesis's ‖goal − start‖ ≥ 16 m and random headings, §3.5).
//! * The start lies on the chord's line before its entry, `run_up` metres from the square
//!   (measured to the square, so oblique entries keep the distance), so the vehicle enters at
//!   cruise speed and first senses every obstacle at its sensor's full range. The goal lies
//!   `run_out` metres beyond the chord's exit: a goal the vehicle passes through, not one it stops
//!   at inside the forest.
//! * The heading, the offset and the obstacles are drawn first, and the run-up and run-out use no
//!   random numbers, so one seed gives every preset the same forest and the same chord.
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

/// How forests and crossings are drawn (docs/replanner.md, "World").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForestConfig {
    /// Side of the square forest [0, side]², metres.
    pub side: f64,
    /// Obstacle density ρ, obstacles per m².
    pub density: f64,
    /// Obstacle radius range [min, max], metres.
    pub radius_range: (f64, f64),
    /// Shortest chord through the square, metres (below the square's diagonal).
    pub min_chord: f64,
    /// Distance from the start to the square, metres.
    pub run_up: f64,
    /// Distance along the chord's line from its exit to the goal, metres.
    pub run_out: f64,
}

/// The largest forest side, metres, and the most obstacles a forest may expect (ρ · side²):
/// past them a configuration is refused, before any forest is drawn.
pub const MAX_SIDE_M: f64 = 1000.0;
pub const MAX_EXPECTED_OBSTACLES: f64 = 100_000.0;

/// One scenario: the obstacles and the crossing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forest {
    /// Side of the square [0, side]² the obstacles stand in, metres.
    pub side: f64,
    pub obstacles: Vec<Obstacle>,
    pub start: Point,
    /// Where the straight mission enters the square.
    pub entry: Point,
    /// Where it leaves the square.
    pub exit: Point,
    pub goal: Point,
}

/// A forest configuration value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("forest field `{field}` has an invalid value {value}: {requirement}")]
pub struct ForestConfigError {
    pub field: &'static str,
    pub value: f64,
    pub requirement: &'static str,
}

impl ForestConfig {
    /// The square's diagonal, the longest chord there is.
    pub fn diagonal(&self) -> f64 {
        self.side * std::f64::consts::SQRT_2
    }

    /// Checks every field; names the first bad one.
    pub fn validate(&self) -> Result<(), ForestConfigError> {
        let (r_min, r_max) = self.radius_range;
        let expected = self.density * self.side * self.side;
        let checks = [
            (
                "side",
                self.side,
                self.side.is_finite() && self.side > 0.0 && self.side <= MAX_SIDE_M,
                "must be finite, positive and at most 1000 m (MAX_SIDE_M)",
            ),
            (
                "density",
                self.density,
                self.density.is_finite() && self.density >= 0.0,
                "must be finite and non-negative",
            ),
            (
                "density",
                self.density,
                expected <= MAX_EXPECTED_OBSTACLES,
                "with the side, expects more than 100000 obstacles (MAX_EXPECTED_OBSTACLES)",
            ),
            (
                "radius_range.0",
                r_min,
                r_min.is_finite() && r_min >= 0.0,
                "must be finite and non-negative",
            ),
            (
                "radius_range.1",
                r_max,
                r_max.is_finite() && r_max >= r_min,
                "must be finite and at least radius_range.0",
            ),
            (
                "min_chord",
                self.min_chord,
                self.min_chord.is_finite()
                    && self.min_chord > 0.0
                    && self.min_chord < self.diagonal(),
                "must be positive and shorter than the square's diagonal",
            ),
            (
                "run_up",
                self.run_up,
                self.run_up.is_finite() && self.run_up >= 0.0,
                "must be finite and non-negative",
            ),
            (
                "run_out",
                self.run_out,
                self.run_out.is_finite() && self.run_out >= 0.0,
                "must be finite and non-negative",
            ),
        ];
        for (field, value, ok, requirement) in checks {
            if !ok {
                return Err(ForestConfigError {
                    field,
                    value,
                    requirement,
                });
            }
        }
        Ok(())
    }

    /// Draws a forest and a crossing from `rng` (the configuration must be valid). The chord is
    /// drawn first (a uniform heading and a uniform lateral offset, redrawn together until the
    /// chord is at least `min_chord`), then the obstacles; the start and the goal follow from the
    /// chord without random numbers.
    pub fn sample(&self, rng: &mut impl Rng) -> Forest {
        let side = self.side;
        let centre = Point::new(0.5 * side, 0.5 * side);
        let (direction, entry, exit) = loop {
            let heading = rng.random::<f64>() * std::f64::consts::TAU;
            let direction = Point::new(heading.cos(), heading.sin());
            let normal = Point::new(-direction.y, direction.x);
            // Offsets whose line meets the square: the square's half-extent along the normal.
            let reach = 0.5 * side * (direction.x.abs() + direction.y.abs());
            let offset = (2.0 * rng.random::<f64>() - 1.0) * reach;
            if let Some((entry, exit)) = clip_to_square(centre + normal * offset, direction, side)
                && (exit - entry).norm() >= self.min_chord
            {
                break (direction, entry, exit);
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
                let radius = r_min + (r_max - r_min) * rng.random::<f64>();
                let center = Point::new(rng.random::<f64>() * side, rng.random::<f64>() * side);
                Obstacle { center, radius }
            })
            .collect();
        let back = run_up_length(entry, -direction, side, self.run_up);
        Forest {
            side,
            obstacles,
            start: entry - direction * back,
            entry,
            exit,
            goal: exit + direction * self.run_out,
        }
    }
}

impl Forest {
    /// Whether `p` lies in the closed square [0, side]².
    pub fn contains(&self, p: Point) -> bool {
        (0.0..=self.side).contains(&p.x) && (0.0..=self.side).contains(&p.y)
    }

    /// Euclidean distance from `p` to the square (0 inside).
    pub fn distance_to_square(&self, p: Point) -> f64 {
        distance_to_square(p, self.side)
    }
}

/// Euclidean distance from `p` to the square [0, side]².
fn distance_to_square(p: Point, side: f64) -> f64 {
    let outside = |c: f64| (-c).max(c - side).max(0.0);
    Point::new(outside(p.x), outside(p.y)).norm()
}

/// The segment of the line q + t·d (d a unit vector) inside the square [0, side]², entry first
/// (Liang–Barsky clipping); `None` when the line misses it.
fn clip_to_square(q: Point, d: Point, side: f64) -> Option<(Point, Point)> {
    let (mut enter, mut leave) = (f64::NEG_INFINITY, f64::INFINITY);
    for (origin, step) in [(q.x, d.x), (q.y, d.y)] {
        if step.abs() < 1e-15 {
            if !(0.0..=side).contains(&origin) {
                return None;
            }
            continue;
        }
        let (a, b) = ((0.0 - origin) / step, (side - origin) / step);
        enter = enter.max(a.min(b));
        leave = leave.min(a.max(b));
    }
    (enter < leave).then(|| (q + d * enter, q + d * leave))
}

/// How far to go from `entry` (on the square's boundary) along the unit vector `back`, which
/// points out of the square, to be `distance` from the square. The distance to a convex set is
/// convex along a line and zero at the entry, so it grows monotonically: bracket, then bisect.
fn run_up_length(entry: Point, back: Point, side: f64, distance: f64) -> f64 {
    if distance <= 0.0 {
        return 0.0;
    }
    let reach = |t: f64| distance_to_square(entry + back * t, side);
    let mut high = distance;
    while reach(high) < distance {
        high *= 2.0;
    }
    let mut low = 0.0;
    for _ in 0..100 {
        let mid = 0.5 * (low + high);
        if reach(mid) < distance {
            low = mid;
        } else {
            high = mid;
        }
    }
    high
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
        self.view(position, velocity)
            .is_some_and(|view| view.senses(obstacle))
    }

    /// The sector from `position` looking along `velocity`, set up once for every obstacle it
    /// is asked about; `None` for a zero (or non-finite) velocity, which senses nothing.
    pub fn view(&self, position: Point, velocity: Point) -> Option<SensorView> {
        self.sector().view(position, velocity)
    }

    /// The sector's shape, its angles' trigonometry computed once for every view of it.
    pub fn sector(&self) -> Sector {
        let half = 0.5 * self.fov_deg.to_radians();
        Sector {
            range: self.range,
            half,
            cos_half: half.cos(),
            sin_half: half.sin(),
            tan_half: half.tan(),
        }
    }

    /// The obstacles of `obstacles` sensed from `position` flying along `velocity`.
    pub fn sense<'a>(
        &'a self,
        position: Point,
        velocity: Point,
        obstacles: &'a [Obstacle],
    ) -> impl Iterator<Item = (usize, &'a Obstacle)> + 'a {
        let view = self.view(position, velocity);
        obstacles
            .iter()
            .enumerate()
            .filter(move |(_, o)| view.as_ref().is_some_and(|v| v.senses(o)))
    }
}

/// The sensor's sector, apex and heading aside ([`Sensor::sector`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sector {
    range: f64,
    /// Half the field of view, radians, and its cosine, sine and tangent.
    half: f64,
    cos_half: f64,
    sin_half: f64,
    tan_half: f64,
}

impl Sector {
    /// The sector from `position` looking along `velocity` ([`Sensor::view`]).
    pub fn view(&self, position: Point, velocity: Point) -> Option<SensorView> {
        let speed = velocity.norm();
        if speed <= 0.0 || !speed.is_finite() {
            return None;
        }
        let forward = velocity / speed;
        Some(SensorView {
            position,
            forward,
            left: Point::new(-forward.y, forward.x),
            sector: *self,
        })
    }
}

/// The sensor's sector from one position and heading ([`Sensor::view`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorView {
    position: Point,
    forward: Point,
    left: Point,
    sector: Sector,
}

/// How far from a wedge's edge, relatively, [`SensorView::in_wedge`] decides by comparing
/// slopes: a million million times the rounding of the arctangent and the tangent it stands for.
const WEDGE_MARGIN: f64 = 1e-9;

impl SensorView {
    /// True when any part of the obstacle's disc lies inside the sector.
    pub fn senses(&self, obstacle: &Obstacle) -> bool {
        let rel = obstacle.center - self.position;
        // The sector lies inside the disc of radius `range` about its apex, so a disc whose
        // centre is farther than range + radius (with a margin far above rounding) cannot touch
        // it: most of a forest, at a fraction of the sector test's cost.
        if !self.in_reach(obstacle) {
            return false;
        }
        // Obstacle centre in the sensor frame: x forward, y left.
        let local = Point::new(rel.dot(&self.forward), rel.dot(&self.left));
        // Beside the wedge, at least the radius (and a margin far above rounding) from the line
        // of the edge on its side, hence from the sector: not sensed, without the distance.
        let beside = local.y.abs() * self.sector.cos_half - local.x * self.sector.sin_half;
        if beside > obstacle.radius + 1e-9 {
            return false;
        }
        self.distance_to_sector(local) < obstacle.radius
    }

    /// Whether the obstacle's disc lies within the sensor's reach (the range plus its radius,
    /// with the margin [`SensorView::senses`] allows): only such an obstacle can be sensed.
    pub fn in_reach(&self, obstacle: &Obstacle) -> bool {
        let reach = self.sector.range + obstacle.radius + 1e-9;
        (obstacle.center - self.position).norm_squared() <= reach * reach
    }

    /// How far the obstacle's centre lies beyond the farthest it could be sensed from (the
    /// range plus its radius, and the margin [`SensorView::senses`] allows), metres: positive,
    /// and it is not sensed until the sensor has moved at least that far.
    pub fn gap(&self, obstacle: &Obstacle) -> f64 {
        (obstacle.center - self.position).norm() - (self.sector.range + obstacle.radius + 1e-9)
    }

    /// Euclidean distance from `q` (sensor frame) to the closed sector {r ≤ range, |bearing| ≤
    /// half} with its apex at the origin. Zero inside. The sector is convex for half ≤ 90°.
    fn distance_to_sector(&self, q: Point) -> f64 {
        if self.in_wedge(q) {
            // Inside the wedge: only the arc can be the nearest boundary.
            return (q.norm() - self.sector.range).max(0.0);
        }
        // Outside the wedge: nearest point is on one of the two edge segments.
        let edge = |sign: f64| {
            let dir = Point::new(self.sector.cos_half, sign * self.sector.sin_half);
            let t = q.dot(&dir).clamp(0.0, self.sector.range);
            (q - dir * t).norm()
        };
        edge(1.0).min(edge(-1.0))
    }

    /// |atan2(q.y, q.x)| ≤ half. Away from the wedge's edges the slopes decide it (|y| against
    /// x tan half, with [`WEDGE_MARGIN`] to spare; behind the apex, any bearing is past 90°);
    /// near them, and for the degenerate points, the arctangent itself does, so the answer is
    /// always the arctangent's.
    fn in_wedge(&self, q: Point) -> bool {
        if q.x > 1e-200 && q.x.is_finite() && q.y.is_finite() {
            let (across, edge) = (q.y.abs(), q.x * self.sector.tan_half);
            if across < edge * (1.0 - WEDGE_MARGIN) {
                return true;
            }
            if across > edge * (1.0 + WEDGE_MARGIN) {
                return false;
            }
        } else if q.x < 0.0 && self.sector.half < std::f64::consts::FRAC_PI_2 - WEDGE_MARGIN {
            return false;
        }
        q.y.atan2(q.x).abs() <= self.sector.half
    }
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
    fn the_wedge_test_is_the_arctangents_everywhere_and_at_its_edges() {
        use rand::Rng;
        let mut rng = StdRng::seed_from_u64(11);
        for fov_deg in [20.0, 90.0, 179.0, 180.0] {
            let sensor = Sensor {
                fov_deg,
                range: 20.0,
            };
            let view = sensor.view(Point::zeros(), Point::new(1.0, 0.0)).unwrap();
            let half = 0.5 * f64::to_radians(fov_deg);
            let mut points: Vec<Point> = (0..20_000)
                .map(|_| Point::new(rng.random_range(-30.0..30.0), rng.random_range(-30.0..30.0)))
                .collect();
            // On the edges themselves, a few ulps either side, and the degenerate points.
            for k in 0..2000 {
                let r = 0.01 + 0.01 * k as f64;
                let wobble = (k as f64 - 1000.0) * 1e-18;
                let edge = Point::new((half + wobble).cos(), (half + wobble).sin()) * r;
                points.extend([edge, Point::new(edge.x, -edge.y)]);
            }
            points.extend([
                Point::zeros(),
                Point::new(0.0, 1.0),
                Point::new(-1.0, 0.0),
                Point::new(1e-300, 1e-310),
                Point::new(-1e-300, 0.0),
            ]);
            for q in points {
                let by_arctangent = q.y.atan2(q.x).abs() <= half;
                assert_eq!(view.in_wedge(q), by_arctangent, "fov {fov_deg}, {q:?}");
            }
        }
    }

    fn config() -> ForestConfig {
        ForestConfig {
            side: 20.0,
            density: 0.1,
            radius_range: (0.15, 0.35),
            min_chord: 16.0,
            run_up: 5.0,
            run_out: 8.0,
        }
    }

    #[test]
    fn crossings_respect_their_config() {
        let cfg = config();
        let mut rng = StdRng::seed_from_u64(3);
        let mut total = 0;
        for _ in 0..200 {
            let f = cfg.sample(&mut rng);
            assert!((f.exit - f.entry).norm() >= 16.0);
            assert!(f.distance_to_square(f.entry) < 1e-9 && f.distance_to_square(f.exit) < 1e-9);
            assert!((f.distance_to_square(f.start) - 5.0).abs() < 1e-9);
            assert!(((f.goal - f.exit).norm() - 8.0).abs() < 1e-9);
            // start, entry, exit and goal in this order on one line.
            let d = (f.goal - f.start).normalize();
            let along = |p: Point| (p - f.start).dot(&d);
            assert!(along(f.entry) > 0.0 && along(f.exit) > along(f.entry));
            assert!(((f.exit - f.start).normalize() - d).norm() < 1e-9);
            for o in &f.obstacles {
                assert!((0.15..=0.35).contains(&o.radius));
                assert!(f.contains(o.center));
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

    #[test]
    fn run_up_and_run_out_do_not_change_the_forest() {
        let long = ForestConfig {
            run_up: 12.0,
            run_out: 3.0,
            ..config()
        };
        for seed in 0..50 {
            let a = config().sample(&mut StdRng::seed_from_u64(seed));
            let b = long.sample(&mut StdRng::seed_from_u64(seed));
            assert_eq!(
                (&a.obstacles, a.entry, a.exit),
                (&b.obstacles, b.entry, b.exit)
            );
            assert!((b.distance_to_square(b.start) - 12.0).abs() < 1e-9);
        }
    }

    #[test]
    fn validation_names_the_field() {
        let bad = |f: fn(&mut ForestConfig)| {
            let mut cfg = config();
            f(&mut cfg);
            cfg.validate().unwrap_err().field
        };
        assert_eq!(bad(|c| c.run_up = -1.0), "run_up");
        assert_eq!(bad(|c| c.run_out = f64::NAN), "run_out");
        assert_eq!(bad(|c| c.min_chord = 28.3), "min_chord");
        assert_eq!(bad(|c| c.side = 0.0), "side");
        assert!(config().validate().is_ok());
    }
}
