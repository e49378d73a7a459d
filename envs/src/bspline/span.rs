//! Span polynomials: a spline's own polynomial on one knot span ([`SpanCurve`]) and that of any
//! combination of its basis functions, evaluated by Horner, and [`SplineEvaluator`], which keeps
//! each span's curve once built.

use super::basis::{for_degree, knot_window, taylor_on_span};
use super::{BSpline, ORDER, Point, SplineError};

impl BSpline {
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
        self.check_span(q, span)?;
        let window = knot_window(&self.knots, q, span);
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
