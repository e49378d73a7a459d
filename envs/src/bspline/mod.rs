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

/// Calls `$kernel::<P, P + 1, generics…>(args)` for the degree `$p` in 1..=[`MAX_DEGREE`] (a compile-time P, so
/// that the kernel's loops unroll), or evaluates `$otherwise` for any other degree.
macro_rules! for_degree {
    ($p:expr, $kernel:ident $([$($generic:ty),*])? ($($arg:expr),*), $otherwise:expr) => {
        match $p {
            1 => $kernel::<1, 2 $($(, $generic)*)?>($($arg),*),
            2 => $kernel::<2, 3 $($(, $generic)*)?>($($arg),*),
            3 => $kernel::<3, 4 $($(, $generic)*)?>($($arg),*),
            4 => $kernel::<4, 5 $($(, $generic)*)?>($($arg),*),
            5 => $kernel::<5, 6 $($(, $generic)*)?>($($arg),*),
            6 => $kernel::<6, 7 $($(, $generic)*)?>($($arg),*),
            7 => $kernel::<7, 8 $($(, $generic)*)?>($($arg),*),
            _ => $otherwise,
        }
    };
}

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
        let window = knot_window(&self.knots, self.degree, span);
        let mut constant = [0.0; ORDER];
        constant[0] = 1.0;
        *out = for_degree!(self.degree, basis_on_span(&window, u), constant);
        Ok(span)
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

    /// The curve's own polynomial on the non-empty knot span `span` ([`SpanCurve`]): its
    /// Taylor expansion at u_span ([`BSpline::span_polynomial`] of its control points), in O(p²)
    /// work.
    pub fn span_curve(&self, span: usize) -> Result<SpanCurve, SplineError> {
        let p = self.degree;
        let mut points = [Point::zeros(); ORDER];
        if span >= p && span < self.len() {
            for (q, c) in points.iter_mut().zip(&self.control_points[span - p..=span]) {
                *q = *c;
            }
        }
        Ok(SpanCurve {
            span,
            start: self.knots[span],
            end: self.knots[span + 1],
            degree: p,
            coefficients: self.span_polynomial(p, span, points)?,
        })
    }

    /// The Taylor coefficients cₘ (x = u − u_span) on the non-empty knot span `span` of
    /// Σᵣ bᵣ B_{span−q+r, q}(u), r = 0..=q, a combination of the degree-q B-splines of this
    /// spline's knots (q ≤ p): the curve itself for q = p and bᵣ = P_{span−p+r}
    /// ([`BSpline::span_curve`]), or of a derivative
    /// ([`BSpline::derivative_coefficients`]). From the derivative control points of the combination
    /// (A3.3) and the basis functions of every lower degree at u_span (A2.2's triangle), as A3.4
    /// combines them; degree-specific kernels, so that the loops unroll.
    pub fn span_polynomial<T: Coefficient>(
        &self,
        q: usize,
        span: usize,
        combination: [T; ORDER],
    ) -> Result<[T; ORDER], SplineError> {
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
        let window = knot_window(knots, q, span);
        Ok(for_degree!(
            q,
            taylor_on_span[T](&window, combination),
            combination
        ))
    }

    /// The `order`-th u-derivative of Σᵢ cᵢ B_{i,p}, i = first … first + n − 1, a combination of
    /// this spline's basis functions (any coefficients: points, scalars, packed vectors), as a
    /// combination of the degree-(p − order) B-splines: `out[j]` is the weight of
    /// B_{first+order+j, p−order}, j < n − order. A3.3's recurrence,
    /// (Σᵢ cᵢ B_{i,q})′ = Σᵢ q (cᵢ₊₁ − cᵢ)/(u_{i+q+1} − u_{i+1}) B_{i+1,q−1}, without the terms the
    /// combination's two ends add: the result holds on every knot span k whose basis functions
    /// all lie in it (first ≤ k − p, k ≤ first + n − 1).
    pub fn derivative_coefficients<T: Coefficient>(
        &self,
        order: usize,
        first: usize,
        coefficients: &[T],
    ) -> Result<Vec<T>, SplineError> {
        let p = self.degree;
        if order > p {
            return Err(SplineError::UnsupportedDegree { degree: order });
        }
        if first + coefficients.len() > self.len() {
            return Err(SplineError::IndexOutOfRange {
                index: first + coefficients.len(),
                count: self.len(),
            });
        }
        let mut out = coefficients.to_vec();
        for step in 0..order {
            let (q, start) = (p - step, first + step);
            for j in 0..out.len().saturating_sub(1) {
                let du = self.knots[start + j + q + 1] - self.knots[start + j + 1];
                // A zero difference belongs to a B_{·,q−1} that vanishes everywhere.
                out[j] = if du > 0.0 {
                    (out[j + 1] - out[j]) * (q as f64 / du)
                } else {
                    out[j] * 0.0
                };
            }
            out.pop();
        }
        Ok(out)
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

/// The curve on one knot span k as a polynomial: p(u) = Σₘ cₘ xᵐ, x = u − u_k, with
/// cₘ = p⁽ᵐ⁾(u_k)/m! ([`BSpline::span_curve`]). Exact on the span; a sample costs a Horner
/// evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpanCurve {
    pub span: usize,
    /// The span [u_k, u_{k+1}).
    pub start: f64,
    pub end: f64,
    degree: usize,
    /// c₀ … c_p, then zeros: Horner over the whole array gives bit for bit what it gives over
    /// the first p + 1 (each leading zero step yields an exact 0), with a loop of fixed length
    /// that unrolls.
    coefficients: [Point; ORDER],
}

impl SpanCurve {
    /// p(u).
    pub fn point(&self, u: f64) -> Point {
        let x = u - self.start;
        self.coefficients
            .iter()
            .rev()
            .fold(Point::zeros(), |acc, c| acc * x + c)
    }

    /// p(u) and its first three u-derivatives.
    pub fn derivatives(&self, u: f64) -> [Point; 4] {
        taylor_derivatives(&self.coefficients, u - self.start)
    }

    /// The degree.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The Bézier control points b₀…b_p of the curve on [start, end] (the first p+1 entries):
    /// p(u) = Σₖ bₖ C(p,k) tᵏ(1−t)ᵖ⁻ᵏ, t = (u − start)/(end − start), so the span lies in
    /// their convex hull, a tighter one than the B-spline control points'. From the Taylor
    /// coefficients: bₖ = Σ_{i≤k} C(k,i)/C(p,i) cᵢ Lⁱ, L = end − start.
    pub fn bezier(&self) -> [Point; ORDER] {
        let p = self.degree;
        let length = self.end - self.start;
        let mut scaled = self.coefficients;
        let mut power = 1.0;
        for c in scaled.iter_mut().take(p + 1) {
            *c *= power;
            power *= length;
        }
        let mut out = [Point::zeros(); ORDER];
        for (k, b) in out.iter_mut().enumerate().take(p + 1) {
            for (i, c) in scaled.iter().enumerate().take(k + 1) {
                *b += c * (BINOMIAL[k][i] / BINOMIAL[p][i]);
            }
        }
        out
    }
}

/// BINOMIAL[n][k] = C(n, k) for n < ORDER (Pascal's triangle).
const BINOMIAL: [[f64; ORDER]; ORDER] = {
    let mut t = [[0.0; ORDER]; ORDER];
    let mut n = 0;
    while n < ORDER {
        t[n][0] = 1.0;
        let mut k = 1;
        while k <= n {
            t[n][k] = t[n - 1][k - 1] + t[n - 1][k];
            k += 1;
        }
        n += 1;
    }
    t
};

/// Evaluates one spline at many parameters through [`SpanCurve`]s, each span's built the first
/// time it is needed and then kept: sweeping u, searching back and forth across knots, or the
/// stages of one replan sharing an evaluator, cost one [`BSpline::span_curve`] per span visited
/// and a Horner evaluation per point.
#[derive(Debug, Clone)]
pub struct SplineEvaluator<'a> {
    spline: &'a BSpline,
    /// built[k]: 1 + the index in `curves` of knot span k's curve, 0 while not built (sized on
    /// first use).
    built: Vec<usize>,
    curves: Vec<SpanCurve>,
    /// The index in `curves` of the curve used last.
    recent: usize,
}

/// Span curves a [`SplineEvaluator`] makes room for at once.
const SPAN_CURVES_RESERVED: usize = 32;

impl<'a> SplineEvaluator<'a> {
    pub fn new(spline: &'a BSpline) -> Self {
        Self {
            spline,
            built: Vec::new(),
            curves: Vec::new(),
            recent: 0,
        }
    }

    /// The spline evaluated.
    pub fn spline(&self) -> &'a BSpline {
        self.spline
    }

    /// The curve on the non-empty knot span `k` ([`BSpline::span_curve`]), built once.
    pub fn span(&mut self, k: usize) -> Result<&SpanCurve, SplineError> {
        if self.built.is_empty() {
            self.built = vec![0; self.spline.len()];
            // A replan builds about twenty.
            self.curves
                .reserve(SPAN_CURVES_RESERVED.min(self.spline.len()));
        }
        let index = match self.built.get(k) {
            Some(&slot) if slot > 0 => slot - 1,
            _ => {
                let curve = self.spline.span_curve(k)?;
                self.curves.push(curve);
                self.built[k] = self.curves.len();
                self.curves.len() - 1
            }
        };
        self.recent = index;
        Ok(&self.curves[index])
    }

    fn span_at(&mut self, u: f64) -> Result<&SpanCurve, SplineError> {
        // The span FindSpan would give: [start, end), or the last span's end u = 1.
        let holds = |c: &SpanCurve| c.start <= u && (u < c.end || (u == 1.0 && c.end == 1.0));
        if self.curves.get(self.recent).is_some_and(holds) {
            return Ok(&self.curves[self.recent]);
        }
        let k = self.spline.find_span(u)?;
        self.span(k)
    }

    /// p(u).
    pub fn point(&mut self, u: f64) -> Result<Point, SplineError> {
        Ok(self.span_at(u)?.point(u))
    }

    /// p(u) and its first three u-derivatives.
    pub fn derivatives(&mut self, u: f64) -> Result<[Point; 4], SplineError> {
        Ok(self.span_at(u)?.derivatives(u))
    }
}

/// f(x), f′(x), f″(x), f‴(x) of f(x) = Σₘ cₘ xᵐ (for instance a [`BSpline::span_polynomial`]
/// at x = u − u_span) by repeated synthetic division (Horner).
pub fn taylor_derivatives<T: Coefficient>(c: &[T], x: f64) -> [T; 4] {
    let top = c[c.len() - 1];
    let zero = top * 0.0;
    let (mut d0, mut d1, mut d2, mut d3) = (top, zero, zero, zero);
    for &cm in c[..c.len() - 1].iter().rev() {
        d3 = d3 * x + d2;
        d2 = d2 * x + d1;
        d1 = d1 * x + d0;
        d0 = d0 * x + cm;
    }
    [d0, d1, d2 * 2.0, d3 * 6.0]
}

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

/// The knots a degree-p basis on knot span `span` depends on, u_{span−p+1} … u_{span+p}, as
/// `window[j]` = u_{span−p+1+j} (so u_{span+e} = window[p − 1 + e]).
fn knot_window(knots: &[f64], p: usize, span: usize) -> [f64; 2 * ORDER] {
    let mut window = [0.0; 2 * ORDER];
    if p > 0 {
        for (w, k) in window.iter_mut().zip(&knots[span + 1 - p..=span + p]) {
            *w = *k;
        }
    }
    window
}

/// `out[l][e]` = 1/(u_{span+e+1} − u_{span+e+1−l}) for 0 ≤ e < l ≤ P, from a [`knot_window`]:
/// the knot differences both A2.2 and A3.3 divide by. Each spans [u_span, u_span+1], so none is
/// zero on a non-empty span.
fn reciprocals<const P: usize, const N: usize>(window: &[f64; 2 * ORDER]) -> [[f64; N]; N] {
    let mut inverse = [[0.0; N]; N];
    for l in 1..=P {
        for e in 0..l {
            inverse[l][e] = 1.0 / (window[P + e] - window[P + e - l]);
        }
    }
    inverse
}

/// AllBasisFuns (P&T §3, A2.2's recurrence): `out[q][r]` = B_{span−q+r, q}(u) for every degree
/// q ≤ P, from a [`knot_window`] and its [`reciprocals`]. `AT_START`: u is the span's start
/// u_span, where B_{span,q}(u_span) = 0 for q ≥ 1, so the recurrence skips the products with
/// those zeros (the same values).
fn basis_triangle<const P: usize, const N: usize, const AT_START: bool>(
    window: &[f64; 2 * ORDER],
    inverse: &[[f64; N]; N],
    u: f64,
) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    out[0][0] = 1.0;
    for q in 1..=P {
        let mut saved = 0.0;
        // At the start, out[q − 1][q − 1] = 0 for q ≥ 2: its term would only carry `saved` on.
        let live = if AT_START && q >= 2 { q - 1 } else { q };
        for r in 0..live {
            // right + left = u_{span+r+1} − u_{span+r+1−q}.
            let (right, left) = (window[P + r] - u, u - window[P + r - q]);
            let temp = out[q - 1][r] * inverse[q][r];
            out[q][r] = saved + right * temp;
            saved = left * temp;
        }
        out[q][live] = saved;
    }
    out
}

/// The degree-P basis functions nonzero on a knot span at u, from its [`knot_window`] (A2.2).
fn basis_on_span<const P: usize, const N: usize>(
    window: &[f64; 2 * ORDER],
    u: f64,
) -> [f64; ORDER] {
    let mut out = [0.0; ORDER];
    out[..N].copy_from_slice(
        &basis_triangle::<P, N, false>(window, &reciprocals::<P, N>(window), u)[P],
    );
    out
}

/// The Taylor coefficients at u_span of Σᵢ bᵢ B_{span−P+i, P} on knot span `span`
/// ([`BSpline::span_polynomial`]), from its [`knot_window`] and `points[i]` = bᵢ, i ≤ P (for the
/// curve, its control points P_{span−P+i}):
///
/// * lower[q][r] = B_{span−q+r, q}(u_span) for every degree q ≤ P ([`basis_triangle`]);
/// * the m-th derivative's control points, updated in place (A3.3):
///   Q⁽ᵐ⁾ᵢ = (P−m+1)(Q⁽ᵐ⁻¹⁾ᵢ₊₁ − Q⁽ᵐ⁻¹⁾ᵢ)/(u_{span+i+1} − u_{span+i+m−P});
/// * p⁽ᵐ⁾(u_span) = Σᵢ Q⁽ᵐ⁾ᵢ B_{·, P−m}(u_span) (A3.4), and cₘ = p⁽ᵐ⁾(u_span)/m!.
fn taylor_on_span<const P: usize, const N: usize, T: Coefficient>(
    window: &[f64; 2 * ORDER],
    mut points: [T; ORDER],
) -> [T; ORDER] {
    let inverse = reciprocals::<P, N>(window);
    let lower = basis_triangle::<P, N, true>(window, &inverse, window[P - 1]);
    let zero = points[0] * 0.0;
    let mut coefficients = [zero; ORDER];
    let mut factorial = 1.0;
    for m in 0..=P {
        let l = P - m + 1;
        if m > 0 {
            for i in 0..l {
                points[i] = (points[i + 1] - points[i]) * (l as f64 * inverse[l][i]);
            }
            factorial *= m as f64;
        }
        // B_{span, P−m}(u_span) = 0 unless P − m = 0: the last term only counts for m = P.
        let terms = if m == P { 1 } else { l - 1 };
        let mut derivative = zero;
        for i in 0..terms {
            derivative = derivative + points[i] * lower[P - m][i];
        }
        coefficients[m] = derivative * (1.0 / factorial);
    }
    coefficients
}

/// What a polynomial's coefficients can be: a point, a scalar, or several scalars at once.
pub trait Coefficient:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<f64, Output = Self>
{
}

impl<T> Coefficient for T where
    T: Copy
        + std::ops::Add<Output = T>
        + std::ops::Sub<Output = T>
        + std::ops::Mul<f64, Output = T>
{
}

/// A2.3 DersBasisFuns: `ders[k][j]` = k-th derivative of B_{span−p+j,p}(u), k ≤ order.
/// Works on stack arrays only (no allocation), so it can run in a control loop. The knot
/// differences' reciprocals are taken once, so the derivative recurrences only multiply.
fn ders_basis_funs(
    knots: &[f64],
    p: usize,
    span: usize,
    u: f64,
    order: usize,
    ders: &mut [[f64; ORDER]; ORDER],
) {
    let mut ndu = [[0.0; ORDER]; ORDER];
    // inverse[j][r] = 1 / ndu[j][r] on the lower triangle (the knot differences).
    let mut inverse = [[0.0; ORDER]; ORDER];
    let mut left = [0.0; ORDER];
    let mut right = [0.0; ORDER];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = u - knots[span + 1 - j];
        right[j] = knots[span + j] - u;
        let mut saved = 0.0;
        for r in 0..j {
            // Lower triangle: knot differences; upper triangle: basis functions.
            ndu[j][r] = right[r + 1] + left[j - r];
            inverse[j][r] = 1.0 / ndu[j][r];
            let temp = ndu[r][j - 1] * inverse[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    for row in ders.iter_mut() {
        *row = [0.0; ORDER];
    }
    for j in 0..=p {
        ders[0][j] = ndu[j][p];
    }
    let order = order.min(p);
    let mut a = [[0.0; ORDER]; 2];
    for r in 0..=p {
        let (mut s1, mut s2) = (0usize, 1usize);
        a[0][0] = 1.0;
        for k in 1..=order {
            let mut d = 0.0;
            let rk = r as isize - k as isize;
            let pk = p - k;
            if r >= k {
                a[s2][0] = a[s1][0] * inverse[pk + 1][rk as usize];
                d = a[s2][0] * ndu[rk as usize][pk];
            }
            let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
            let j2 = if r as isize - 1 <= pk as isize {
                k - 1
            } else {
                p - r
            };
            for j in j1..=j2 {
                let idx = (rk + j as isize) as usize;
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) * inverse[pk + 1][idx];
                d += a[s2][j] * ndu[idx][pk];
            }
            if r <= pk {
                a[s2][k] = -a[s1][k - 1] * inverse[pk + 1][r];
                d += a[s2][k] * ndu[r][pk];
            }
            ders[k][r] = d;
            std::mem::swap(&mut s1, &mut s2);
        }
    }
    // Multiply row k by p!/(p−k)!.
    let mut factor = p as f64;
    for (k, row) in ders.iter_mut().enumerate().take(order + 1).skip(1) {
        for d in &mut row[..=p] {
            *d *= factor;
        }
        factor *= (p - k) as f64;
    }
}
