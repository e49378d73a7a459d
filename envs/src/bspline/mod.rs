//! Clamped B-spline curves in the plane, after Piegl & Tiller, *The NURBS Book*.
//!
//! The thesis parameterises every trajectory as a B-spline on normalised time u ∈ [0, 1]
//! (3.20)–(3.25): a clamped knot vector (first and last knots of multiplicity p+1, uniform
//! interior knots at construction, (3.24)) and control points P₀…Pₙ. This module holds
//!
//! * evaluation: FindSpan (A2.1, thesis Alg. 1), BasisFuns (A2.2, Alg. 2), curve point (Alg. 3),
//! * derivatives both ways: pointwise by DersBasisFuns (A2.3) and as a B-spline of degree p−1
//!   with control points Qᵢ = p(Pᵢ₊₁−Pᵢ)/(u_{i+p+1}−u_{i+1}) ([`BSpline::derivative_curve`]),
//! * single knot insertion by Boehm's algorithm (A5.1, thesis (3.30)–(3.31)),
//! * control-point relocation (3.27)–(3.29) and its local-support interval,
//! * straight constant-speed lines with control points at the Greville abscissae,
//! * [`Trajectory`]: real time t = u·T, the k-th real derivative being the normalised one / Tᵏ.
//!
//! Nothing here panics on bad input: constructors and evaluators return [`SplineError`].

mod basis;
mod span;
mod trajectory;

pub use span::{Coefficient, SpanCurve, SplineEvaluator, taylor_derivatives};
pub use trajectory::Trajectory;

use basis::{basis_on_span, ders_basis_funs, for_degree, knot_window};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// A point (or vector) in the plane, metres (or metres per unit of u for derivatives).
pub type Point = Vector2<f64>;

/// Highest degree supported; evaluation works on fixed-size stack arrays of this bound.
pub const MAX_DEGREE: usize = 7;
/// Smallest gap between distinct knots (the smallest normal f64, 2.2e-308): below it the
/// reciprocal of a knot span overflows and evaluation would return NaN.
pub const MIN_KNOT_GAP: f64 = f64::MIN_POSITIVE;
const ORDER: usize = MAX_DEGREE + 1;

/// What can be wrong with a spline or with a request to one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    #[error("degree {degree} is not supported (1..={max})", max = MAX_DEGREE)]
    UnsupportedDegree { degree: usize },
    #[error("{count} control points are too few for degree {degree} (need at least {})", degree + 1)]
    TooFewControlPoints { degree: usize, count: usize },
    #[error("knot vector has {got} knots, expected {expected} (control points + degree + 1)")]
    KnotCountMismatch { expected: usize, got: usize },
    #[error("knots must be non-decreasing, but knot {index} ({value}) is below its predecessor")]
    NonMonotoneKnots { index: usize, value: f64 },
    #[error(
        "knots {} and {index} are {gap:e} apart: distinct knots must be at least {MIN_KNOT_GAP:e} apart",
        index - 1
    )]
    KnotsTooClose { index: usize, gap: f64 },
    #[error(
        "knot vector must be clamped on [0, 1]: the first and last degree+1 knots must be 0 and 1"
    )]
    NotClamped,
    #[error("interior knot {value} has multiplicity {multiplicity}, more than the degree {degree}")]
    KnotMultiplicityTooHigh {
        value: f64,
        multiplicity: usize,
        degree: usize,
    },
    #[error("parameter u = {u} is outside [0, 1]")]
    ParameterOutOfRange { u: f64 },
    #[error("knot insertion needs an interior parameter in (0, 1), got {u}")]
    InsertionOutsideInterior { u: f64 },
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error("control point index {index} is out of range (the spline has {count})")]
    IndexOutOfRange { index: usize, count: usize },
    #[error("a straight line needs distinct end points")]
    DegenerateLine,
    #[error("duration {duration} s must be finite and positive")]
    InvalidDuration { duration: f64 },
}

/// A clamped B-spline curve p(u) = Σ Pᵢ B_{i,p}(u), u ∈ [0, 1] (3.20). Deserialising validates
/// like [`BSpline::new`] (also accepting what [`BSpline::derivative_curve`] returns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BSplineParts")]
pub struct BSpline {
    degree: usize,
    knots: Vec<f64>,
    control_points: Vec<Point>,
}

/// A [`BSpline`] as serialised, before validation.
#[derive(Deserialize)]
struct BSplineParts {
    degree: usize,
    knots: Vec<f64>,
    control_points: Vec<Point>,
}

impl TryFrom<BSplineParts> for BSpline {
    type Error = SplineError;

    fn try_from(parts: BSplineParts) -> Result<Self, SplineError> {
        let BSplineParts {
            degree,
            knots,
            control_points,
        } = parts;
        if degree > MAX_DEGREE {
            return Err(SplineError::UnsupportedDegree { degree });
        }
        // Derivative curves keep their parent's multiplicity-(p+1) interior knots.
        Self::validated(degree, knots, control_points, degree + 1)
    }
}

impl BSpline {
    /// A spline from its parts, validated: degree in 1..=[`MAX_DEGREE`], at least p+1 finite
    /// control points, n+p+2 finite non-decreasing knots clamped to [0, 1], distinct knots at
    /// least [`MIN_KNOT_GAP`] apart, and no interior knot of multiplicity above p.
    pub fn new(
        degree: usize,
        knots: Vec<f64>,
        control_points: Vec<Point>,
    ) -> Result<Self, SplineError> {
        if degree == 0 || degree > MAX_DEGREE {
            return Err(SplineError::UnsupportedDegree { degree });
        }
        Self::validated(degree, knots, control_points, degree)
    }

    /// Checks everything but the degree's lower bound (derivative curves may reach degree 0),
    /// allowing interior knots of multiplicity up to `max_multiplicity` (a derivative curve of
    /// degree p−1 keeps the parent's multiplicity-p knots, where it is discontinuous).
    fn validated(
        degree: usize,
        knots: Vec<f64>,
        control_points: Vec<Point>,
        max_multiplicity: usize,
    ) -> Result<Self, SplineError> {
        let count = control_points.len();
        if count < degree + 1 {
            return Err(SplineError::TooFewControlPoints { degree, count });
        }
        if knots.len() != count + degree + 1 {
            return Err(SplineError::KnotCountMismatch {
                expected: count + degree + 1,
                got: knots.len(),
            });
        }
        if knots.iter().any(|k| !k.is_finite()) {
            return Err(SplineError::NonFinite { what: "a knot" });
        }
        if control_points
            .iter()
            .any(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(SplineError::NonFinite {
                what: "a control point",
            });
        }
        if let Some(index) = (1..knots.len()).find(|&i| knots[i] < knots[i - 1]) {
            return Err(SplineError::NonMonotoneKnots {
                index,
                value: knots[index],
            });
        }
        if let Some(index) = (1..knots.len()).find(|&i| too_close(knots[i - 1], knots[i])) {
            return Err(SplineError::KnotsTooClose {
                index,
                gap: knots[index] - knots[index - 1],
            });
        }
        // Clamped: both end knots of multiplicity exactly p+1 (more would break end-point
        // interpolation, p(0) = P₀ and p(1) = Pₙ).
        let last = knots.len() - 1;
        let clamped = knots[..=degree].iter().all(|&k| k == 0.0)
            && knots[last - degree..].iter().all(|&k| k == 1.0)
            && knots[degree + 1] > 0.0
            && knots[last - degree - 1] < 1.0;
        if !clamped {
            return Err(SplineError::NotClamped);
        }
        let interior = &knots[degree + 1..knots.len() - degree - 1];
        let mut i = 0;
        while i < interior.len() {
            let multiplicity = interior[i..]
                .iter()
                .take_while(|&&k| k == interior[i])
                .count();
            if multiplicity > max_multiplicity {
                return Err(SplineError::KnotMultiplicityTooHigh {
                    value: interior[i],
                    multiplicity,
                    degree,
                });
            }
            i += multiplicity;
        }
        Ok(Self {
            degree,
            knots,
            control_points,
        })
    }

    /// Clamped spline with uniform interior knots (3.24) through the given control points.
    pub fn clamped_uniform(degree: usize, control_points: Vec<Point>) -> Result<Self, SplineError> {
        let knots = uniform_clamped_knots(degree, control_points.len());
        Self::new(degree, knots, control_points)
    }

    /// The straight segment start→end traversed at constant speed: `count` control points at
    /// the Greville abscissae ξᵢ = (u_{i+1}+…+u_{i+p})/p of the uniform clamped knot vector,
    /// Pᵢ = start + ξᵢ (end − start). The curve is then exactly p(u) = start + u (end − start).
    pub fn straight_line(
        degree: usize,
        count: usize,
        start: Point,
        end: Point,
    ) -> Result<Self, SplineError> {
        if !start.iter().chain(end.iter()).all(|c| c.is_finite()) {
            return Err(SplineError::NonFinite {
                what: "a line end point",
            });
        }
        if start == end {
            return Err(SplineError::DegenerateLine);
        }
        if degree == 0 || degree > MAX_DEGREE {
            return Err(SplineError::UnsupportedDegree { degree });
        }
        if count < degree + 1 {
            return Err(SplineError::TooFewControlPoints { degree, count });
        }
        let knots = uniform_clamped_knots(degree, count);
        let points = (0..count)
            .map(|i| {
                let xi = greville_of(&knots, degree, i);
                start + (end - start) * xi
            })
            .collect();
        Self::new(degree, knots, points)
    }

    pub fn degree(&self) -> usize {
        self.degree
    }

    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    pub fn control_points(&self) -> &[Point] {
        &self.control_points
    }

    /// Number of control points, n + 1.
    pub fn len(&self) -> usize {
        self.control_points.len()
    }

    /// Always false: a valid spline has at least p+1 control points.
    pub fn is_empty(&self) -> bool {
        self.control_points.is_empty()
    }

    /// Greville abscissa ξᵢ = (u_{i+1}+…+u_{i+p})/p of control point i.
    pub fn greville(&self, index: usize) -> Result<f64, SplineError> {
        self.check_index(index)?;
        Ok(greville_of(&self.knots, self.degree, index))
    }

    /// The interval [u_i, u_{i+p+1}) on which B_{i,p} is non-zero: moving Pᵢ changes the curve
    /// only there (local support, (3.29)).
    pub fn support(&self, index: usize) -> Result<(f64, f64), SplineError> {
        self.check_index(index)?;
        Ok((self.knots[index], self.knots[index + self.degree + 1]))
    }

    /// FindSpan (A2.1, thesis Alg. 1): the knot span index k with u ∈ [u_k, u_{k+1}), the last
    /// non-empty span for u = 1.
    pub fn find_span(&self, u: f64) -> Result<usize, SplineError> {
        check_parameter(u)?;
        Ok(find_span(&self.knots, self.degree, self.len() - 1, u))
    }

    /// BasisFuns (A2.2, thesis Alg. 2): `out[j]` = B_{span−p+j,p}(u) for j = 0..=p.
    pub fn basis_functions(&self, u: f64, out: &mut [f64; ORDER]) -> Result<usize, SplineError> {
        let span = self.find_span(u)?;
        *out = self.lower_basis_functions(self.degree, span, &[u])?[0];
        Ok(span)
    }

    /// The degree-q (q ≤ p) B-splines of this spline's knots that are nonzero on the non-empty
    /// knot span `span`, at each of `us` (in the span): `out[i][r]` = B_{span−q+r, q}(us[i]),
    /// r = 0..=q (A2.2). These are what a derivative of order p − q is a combination of
    /// ([`BSpline::derivative_coefficients`]).
    pub fn lower_basis_functions<const K: usize>(
        &self,
        q: usize,
        span: usize,
        us: &[f64; K],
    ) -> Result<[[f64; ORDER]; K], SplineError> {
        self.check_span(q, span)?;
        let window = knot_window(&self.knots, q, span);
        let mut out = [[0.0; ORDER]; K];
        if q == 0 {
            for o in &mut out {
                o[0] = 1.0;
            }
        }
        for_degree!(q, basis_on_span(&window, us, &mut out), ());
        Ok(out)
    }

    /// Ok when `span` is a non-empty knot span and q ≤ p: what the span kernels need.
    fn check_span(&self, q: usize, span: usize) -> Result<(), SplineError> {
        let knots = &self.knots;
        if q > self.degree
            || span < self.degree
            || span >= self.len()
            || knots[span + 1] <= knots[span]
        {
            return Err(SplineError::IndexOutOfRange {
                index: span,
                count: self.len(),
            });
        }
        Ok(())
    }

    /// DersBasisFuns (A2.3): `out[k][j]` = k-th derivative (in u) of B_{span−p+j,p} at u, for
    /// k = 0..=order (orders above p are zero). Returns the span.
    pub fn basis_derivatives(
        &self,
        u: f64,
        order: usize,
        out: &mut [[f64; ORDER]; ORDER],
    ) -> Result<usize, SplineError> {
        let span = self.find_span(u)?;
        ders_basis_funs(
            &self.knots,
            self.degree,
            span,
            u,
            order.min(MAX_DEGREE),
            out,
        );
        Ok(span)
    }

    /// The curve point p(u) (thesis Alg. 3).
    pub fn point(&self, u: f64) -> Result<Point, SplineError> {
        let mut basis = [0.0; ORDER];
        let span = self.basis_functions(u, &mut basis)?;
        let first = span - self.degree;
        Ok(self.control_points[first..=span]
            .iter()
            .zip(basis)
            .fold(Point::zeros(), |acc, (c, b)| acc + c * b))
    }

    /// p(u) and its normalised derivatives (3.25): `out[k]` = dᵏp/duᵏ for k < out.len(),
    /// computed pointwise with A2.3. Derivatives above the degree are zero.
    pub fn derivatives(&self, u: f64, out: &mut [Point]) -> Result<(), SplineError> {
        let order = out.len().saturating_sub(1).min(MAX_DEGREE);
        let mut ders = [[0.0; ORDER]; ORDER];
        let span = self.basis_derivatives(u, order, &mut ders)?;
        let first = span - self.degree;
        for (k, slot) in out.iter_mut().enumerate() {
            *slot = Point::zeros();
            if k > order {
                continue;
            }
            for (j, b) in ders[k][..=self.degree].iter().enumerate() {
                *slot += self.control_points[first + j] * *b;
            }
        }
        Ok(())
    }

    /// The derivative p′(u) as a B-spline of degree p−1 on the knots without their first and
    /// last entries, control points Qᵢ = p(Pᵢ₊₁−Pᵢ)/(u_{i+p+1}−u_{i+1}) (NURBS Book eq. 3.8).
    /// A degree-1 spline gives a piecewise-constant (degree-0) derivative; degree 0 has none
    /// (`UnsupportedDegree`).
    pub fn derivative_curve(&self) -> Result<BSpline, SplineError> {
        let p = self.degree;
        if p == 0 {
            return Err(SplineError::UnsupportedDegree { degree: 0 });
        }
        let q = (0..self.len() - 1)
            .map(|i| {
                let du = self.knots[i + p + 1] - self.knots[i + 1];
                if du > 0.0 {
                    (self.control_points[i + 1] - self.control_points[i]) * (p as f64 / du)
                } else {
                    Point::zeros()
                }
            })
            .collect();
        let knots = self.knots[1..self.knots.len() - 1].to_vec();
        BSpline::validated(p - 1, knots, q, p)
    }

    /// Inserts the knot ū once by Boehm's algorithm (A5.1 with r = 1; thesis (3.30)–(3.31)).
    /// The curve and all its derivatives are unchanged; the spline gains one control point.
    /// ū must be interior, (0, 1), its multiplicity must stay at most p, and it must not fall
    /// within [`MIN_KNOT_GAP`] of a different knot.
    pub fn insert_knot(&self, u_bar: f64) -> Result<BSpline, SplineError> {
        if !(u_bar > 0.0 && u_bar < 1.0) {
            return Err(SplineError::InsertionOutsideInterior { u: u_bar });
        }
        let p = self.degree;
        let k = find_span(&self.knots, p, self.len() - 1, u_bar);
        let s = self.knots.iter().filter(|&&x| x == u_bar).count();
        if s + 1 > p {
            return Err(SplineError::KnotMultiplicityTooHigh {
                value: u_bar,
                multiplicity: s + 1,
                degree: p,
            });
        }
        for (index, (a, b)) in [
            (k + 1, (self.knots[k], u_bar)),
            (k + 2, (u_bar, self.knots[k + 1])),
        ] {
            if too_close(a, b) {
                return Err(SplineError::KnotsTooClose { index, gap: b - a });
            }
        }
        let old = &self.control_points;
        let mut points = Vec::with_capacity(old.len() + 1);
        points.extend_from_slice(&old[..=k - p]);
        for i in k - p + 1..=k - s {
            let alpha = (u_bar - self.knots[i]) / (self.knots[i + p] - self.knots[i]);
            points.push(old[i] * alpha + old[i - 1] * (1.0 - alpha));
        }
        points.extend_from_slice(&old[k - s..]);
        let mut knots = Vec::with_capacity(self.knots.len() + 1);
        knots.extend_from_slice(&self.knots[..=k]);
        knots.push(u_bar);
        knots.extend_from_slice(&self.knots[k + 1..]);
        Ok(BSpline {
            degree: p,
            knots,
            control_points: points,
        })
    }

    /// The spline with control point `index` moved by `v`, P̄ᵢ = Pᵢ + V (3.27); the curve
    /// becomes p̄(u) = p(u) + V B_{i,p}(u) (3.29).
    pub fn relocated(&self, index: usize, v: Point) -> Result<BSpline, SplineError> {
        let mut moved = self.clone();
        moved.relocate(index, v)?;
        Ok(moved)
    }

    /// [`BSpline::relocated`] in place; on error the spline is unchanged.
    pub fn relocate(&mut self, index: usize, v: Point) -> Result<(), SplineError> {
        self.check_index(index)?;
        if !v.iter().all(|c| c.is_finite()) {
            return Err(SplineError::NonFinite {
                what: "a relocation vector",
            });
        }
        self.control_points[index] += v;
        Ok(())
    }

    /// The non-empty knot spans as (span index k, u_k, u_{k+1}).
    pub fn spans(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        (self.degree..self.len())
            .filter(|&k| self.knots[k + 1] > self.knots[k])
            .map(|k| (k, self.knots[k], self.knots[k + 1]))
    }

    fn check_index(&self, index: usize) -> Result<(), SplineError> {
        if index < self.len() {
            Ok(())
        } else {
            Err(SplineError::IndexOutOfRange {
                index,
                count: self.len(),
            })
        }
    }
}

/// The axis-aligned box [lo, hi] of `points` (by the convex hull property, it holds the part of
/// a curve those are the control points of).
pub fn bounding_box(points: &[Point]) -> (Point, Point) {
    points.iter().fold(
        (
            Point::repeat(f64::INFINITY),
            Point::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), q| (lo.inf(q), hi.sup(q)),
    )
}

/// The squared distance from `point` to the box [lo, hi] (0 inside): a lower bound on its
/// squared distance to whatever the box holds.
pub fn box_distance_squared(point: Point, (lo, hi): (Point, Point)) -> f64 {
    (point.sup(&lo).inf(&hi) - point).norm_squared()
}

/// Uniform clamped knot vector on [0, 1] for `count` control points of degree p (3.24).
/// Returns an empty vector when `count < degree + 1` (validation reports it).
pub fn uniform_clamped_knots(degree: usize, count: usize) -> Vec<f64> {
    if count < degree + 1 {
        return Vec::new();
    }
    let interior = count - degree - 1;
    let mut knots = vec![0.0; degree + 1];
    knots.extend((1..=interior).map(|i| i as f64 / (interior + 1) as f64));
    knots.extend(std::iter::repeat_n(1.0, degree + 1));
    knots
}

fn greville_of(knots: &[f64], degree: usize, index: usize) -> f64 {
    knots[index + 1..=index + degree].iter().sum::<f64>() / degree as f64
}

/// Whether two sorted knots are distinct but closer than [`MIN_KNOT_GAP`].
fn too_close(a: f64, b: f64) -> bool {
    b > a && b - a < MIN_KNOT_GAP
}

fn check_parameter(u: f64) -> Result<(), SplineError> {
    if (0.0..=1.0).contains(&u) {
        Ok(())
    } else {
        Err(SplineError::ParameterOutOfRange { u })
    }
}

/// A2.1 FindSpan for u ∈ [0, 1]; `n` is the last control-point index.
fn find_span(knots: &[f64], degree: usize, n: usize, u: f64) -> usize {
    if u >= knots[n + 1] {
        // u = 1: the last non-empty span.
        let mut k = n;
        while k > degree && knots[k] == knots[k + 1] {
            k -= 1;
        }
        return k;
    }
    let (mut low, mut high) = (degree, n + 1);
    let mut mid = (low + high) / 2;
    while u < knots[mid] || u >= knots[mid + 1] {
        if u < knots[mid] {
            high = mid;
        } else {
            low = mid;
        }
        mid = (low + high) / 2;
    }
    mid
}
