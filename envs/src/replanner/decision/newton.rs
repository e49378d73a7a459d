//! Newton steps toward the feasible set (beyond the thesis; docs/replanner.md, "Policy-guided
//! search"): from a relocation that breaks the constraints, step the displacements along the
//! gradient of the summed constraint excess v (through the moved basis functions, (3.29)) until
//! the scoring accepts them.

use super::spans::{ModifiedSpan, MovedBasis, real_time_scale};
use super::{Decision, DecisionError, Verdict};
use crate::bspline::{BSpline, MAX_DEGREE, Point, SpanCurve, SplineError};
use crate::forest::Obstacle;
use crate::replanner::score::{Scorer, StateGradient, obstacles_near};

/// How far past the Newton step on v each step goes. v is zero on the whole feasible set, so
/// the plain step (κ = 1) aims at its border and a broken sample elsewhere keeps it out; κ = 2
/// aims as far inside. Measured on the shipped policy's rejected means (`default`, ρ = 0.1,
/// seed 1, 500 crossings, 4 steps): κ 1.2 / 1.5 / 2 / 3 fly 80.2 / 82.0 / 83.0 / 82.2 %.
pub const NEWTON_OVERSHOOT: f64 = 2.0;

impl Decision {
    /// Up to `steps` Newton steps on the summed constraint excess v from the displacements
    /// `start` (world frame, one per moved point): each moves them by −κ v ∇v / |∇v|²
    /// ([`NEWTON_OVERSHOOT`]), with v and ∇v on the constraint samples of the spans that the
    /// check cannot prove feasible from their hulls. Stops early where the scoring accepts the
    /// displacements or v stops moving with them; returns the last. The result is a proposal:
    /// only [`Decision::score_plan`] of its plan decides.
    pub fn newton_repair(
        &self,
        start: &[Point],
        steps: usize,
    ) -> Result<Vec<Point>, DecisionError> {
        let mut displacements = start.to_vec();
        // The moved basis functions on a span depend on the knots alone: once per span.
        let mut bases = vec![None; self.spans.len()];
        for _ in 0..steps {
            let (verdict, excess, gradient) =
                self.excess_with_gradient(&displacements, &mut bases)?;
            let norm2: f64 = gradient.iter().map(|g| g.norm_squared()).sum();
            if verdict == Verdict::Accepted || !excess.is_finite() || norm2 <= 0.0 {
                break;
            }
            let scale = NEWTON_OVERSHOOT * excess / norm2;
            let next: Vec<Point> = displacements
                .iter()
                .zip(&gradient)
                .map(|(d, g)| d - g * scale)
                .collect();
            // A step too large to represent ends the search where it is.
            if next.iter().any(|d| !(d.x.is_finite() && d.y.is_finite())) {
                break;
            }
            displacements = next;
        }
        Ok(displacements)
    }

    /// The verdict and the summed constraint excess of the displacements, with the excess's
    /// gradient by each displacement, from the relocated spline itself as
    /// [`Decision::score_plan`] checks it: a knot span its Bézier hulls prove feasible adds no
    /// excess; on the others every constraint sample that breaks a constraint adds its
    /// excess's gradient by the state, pulled back through the moved basis functions'
    /// derivatives (3.29). `bases` keeps each span's moved basis functions between calls.
    fn excess_with_gradient(
        &self,
        displacements: &[Point],
        bases: &mut [Option<[MovedBasis; MAX_DEGREE + 1]>],
    ) -> Result<(Verdict, f64, Vec<Point>), DecisionError> {
        let plan = self.apply(displacements)?;
        let (spline, t) = (&plan.spline, plan.duration());
        let scale = real_time_scale(t);
        let obstacles = self.obstacles_for(spline);
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        let mut gradient = vec![Point::zeros(); self.moved.len()];
        let mut near = Vec::new();
        let last = self.spans.len() - 1;
        for (n, span) in self.spans.iter().enumerate() {
            let (curve, clear, dynamic) = prove_span(
                spline,
                span.span,
                t,
                obstacles,
                self.limits.clearance,
                &mut scorer,
                &mut near,
            )?;
            if clear && dynamic {
                continue;
            }
            // A kind the hulls prove adds no excess: only the other one is scored.
            let near: &[Obstacle] = if clear { &[] } else { &near };
            let mut moments = Moments::default();
            for u in span.samples(n == last) {
                let before = scorer.violation();
                let state = if dynamic {
                    scorer.clearance(curve.point(u), near);
                    None
                } else {
                    let state = ModifiedSpan::state(&curve, u, &scale);
                    scorer.constrain(&state, near);
                    Some(state)
                };
                if scorer.violation() > before {
                    let state = state.unwrap_or_else(|| ModifiedSpan::state(&curve, u, &scale));
                    let by_state = scorer.excess_gradient(&state, near);
                    moments.add(u - curve.start, &by_state, &scale);
                }
            }
            if moments.any {
                let basis = match bases[n] {
                    Some(b) => b,
                    None => *bases[n].insert(self.moved_basis(spline, span.span)?),
                };
                moments.pull_back(&basis, &mut gradient);
            }
        }
        let e = scorer.finish();
        Ok((e.verdict, e.violation, gradient))
    }
}

/// One knot span's share of a gradient by the moved displacements, gathered as moments of the
/// span's polynomial basis. A moved basis function is Σ_c b_c x^c on the span (x = u − u_span),
/// so its k-th derivative is Σ_c b_c c!/(c − k)! x^(c − k), and the pull-back Σ_samples Σ_k
/// g_k(u) s_k B⁽ᵏ⁾(u) (3.29; s_k the real-time scale) equals Σ_c b_c M_c with
/// M_c = Σ_samples Σ_k g_k s_k c!/(c − k)! x^(c − k): the samples add to M alone, and the basis
/// functions are met once per span.
#[derive(Default)]
struct Moments {
    m: [Point; MAX_DEGREE + 1],
    any: bool,
}

impl Moments {
    /// Adds one sample at x = u − u_span whose score's gradient by the state is `by_state`.
    fn add(&mut self, x: f64, by_state: &StateGradient, scale: &[f64; 4]) {
        let h: [Point; 4] = std::array::from_fn(|k| by_state[k] * scale[k]);
        let mut power = [1.0; MAX_DEGREE + 1];
        for c in 1..=MAX_DEGREE {
            power[c] = power[c - 1] * x;
        }
        for (c, m) in self.m.iter_mut().enumerate() {
            // c!/(c − k)!, the k-th derivative's factor on x^c.
            let mut falling = 1.0;
            for (k, hk) in h.iter().enumerate().take(c.min(3) + 1) {
                *m += hk * (falling * power[c - k]);
                falling *= (c - k) as f64;
            }
        }
        self.any = true;
    }

    /// Adds the moments' gradient by each moved displacement to `out`, through the moved basis
    /// functions' coefficients on the span (lane j: the j-th moved point).
    fn pull_back(&self, basis: &[MovedBasis; MAX_DEGREE + 1], out: &mut [Point]) {
        for (j, o) in out.iter_mut().enumerate() {
            for (m, b) in self.m.iter().zip(basis) {
                *o += m * b[j];
            }
        }
    }
}

/// Knot span `k` of `spline` (a plan lasting `t` s): its polynomial, the `obstacles` whose disc
/// inflated by `clearance` can come near it (into `near`), and whether its Bézier hulls prove the clearance and the dynamic
/// limits on it ([`Scorer::certify_clearance`], [`Scorer::certify_dynamics`], which take the
/// proved bounds into the scorer's margins). [`Decision::score_plan`] writes the same out.
fn prove_span(
    spline: &BSpline,
    k: usize,
    t: f64,
    obstacles: &[Obstacle],
    clearance: f64,
    scorer: &mut Scorer,
    near: &mut Vec<Obstacle>,
) -> Result<(SpanCurve, bool, bool), SplineError> {
    let curve = spline.span_curve(k)?;
    let bounds = scorer.span_bounds(&curve, t);
    obstacles_near(obstacles, clearance, (bounds.lo, bounds.hi), near);
    let clear = scorer.certify_clearance(&bounds, near);
    let dynamic = scorer.certify_dynamics(&bounds);
    Ok((curve, clear, dynamic))
}
