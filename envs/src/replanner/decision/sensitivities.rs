//! A relocation's constraint scores with their gradients by each displacement, through (3.29).

use super::spans::{ModifiedSpan, MovedBasis, real_time_scale};
use super::{Decision, DecisionError, Sensitivities};
use crate::bspline::{MAX_DEGREE, Point, SpanCurve, SplineError, taylor_derivatives};
use crate::replanner::score::{Scorer, StateGradient};

impl Decision {
    /// The constraint scores of the plan with the moved points displaced by `displacements`
    /// (verdict, margins and violation, as [`Decision::evaluate`] computes them) on every
    /// `stride`-th of its constraint samples per knot span (all of them for 1), with their
    /// gradients by each displacement, in one pass over the relocated spline's own span
    /// polynomials (with `evaluate`'s obstacles). By (3.29) a sample's state moves with
    /// Vⱼ by the j-th moved basis function's derivatives, so a score's gradient by Vⱼ is
    /// Σₖ Bⱼ⁽ᵏ⁾ times its gradient by the state's k-th derivative, taken where the score is
    /// decided: each margin at the sample that binds it (the nearest obstacle's normal; the
    /// binding limit's), the violation summed over the samples that break a constraint. The
    /// basis functions are evaluated only there, so a relocation that breaks little costs about
    /// one scoring.
    pub fn sensitivities(
        &self,
        displacements: &[Point],
        stride: usize,
    ) -> Result<Sensitivities, DecisionError> {
        let plan = self.apply(displacements)?;
        let (spline, t) = (&plan.spline, plan.duration());
        let scale = real_time_scale(t);
        let m = self.moved.len();
        let mut scorer = Scorer::new(&self.limits, &self.weights, self.yaw);
        let mut violation = vec![Point::zeros(); m];
        // Where each margin is decided: (span, u).
        let mut clearance_at = None;
        let mut extreme_at = [(0, 0.0); 5];
        let last = self.spans.len() - 1;
        // Each span's polynomial, and its moved basis functions once a score needs them there.
        let curves = self
            .spans
            .iter()
            .map(|span| spline.span_curve(span.span))
            .collect::<Result<Vec<_>, _>>()?;
        let mut bases = vec![None; self.spans.len()];
        for (n, (span, curve)) in self.spans.iter().zip(&curves).enumerate() {
            for u in span.samples(n == last).step_by(stride.max(1)) {
                let state = ModifiedSpan::state(curve, u, &scale);
                let (clearance, extremes, excess) = (
                    scorer.clearance_margin(),
                    scorer.extremes(),
                    scorer.violation(),
                );
                scorer.constrain(&state, &self.nearby);
                if scorer.clearance_margin() < clearance {
                    clearance_at = Some((n, u));
                }
                for (at, (now, before)) in extreme_at
                    .iter_mut()
                    .zip(scorer.extremes().into_iter().zip(extremes))
                {
                    if now != before {
                        *at = (n, u);
                    }
                }
                if scorer.violation() > excess {
                    let gradient = scorer.excess_gradient(&state, &self.nearby);
                    let basis = match bases[n] {
                        Some(b) => b,
                        None => *bases[n].insert(self.moved_basis(spline, span.span)?),
                    };
                    pull_back(&basis, curve, u, &scale, &gradient, &mut violation);
                }
            }
        }
        // A margin's gradient at the sample that decides it.
        let at_sample = |(n, u): (usize, f64), gradient: &dyn Fn(&[Point; 4]) -> StateGradient| {
            let curve = &curves[n];
            let basis = match bases[n] {
                Some(b) => b,
                None => self.moved_basis(spline, self.spans[n].span)?,
            };
            let mut out = vec![Point::zeros(); m];
            let state = ModifiedSpan::state(curve, u, &scale);
            pull_back(&basis, curve, u, &scale, &gradient(&state), &mut out);
            Ok::<_, SplineError>(out)
        };
        let clearance = match clearance_at {
            Some(at) => at_sample(at, &|state| {
                let normal = scorer.clearance_gradient(state[0], &self.nearby);
                [normal, Point::zeros(), Point::zeros(), Point::zeros()]
            })?,
            None => vec![Point::zeros(); m],
        };
        let limits = match scorer.binding_limit() {
            Some(limit) => at_sample(extreme_at[limit], &|state| {
                scorer.limit_gradient(limit, state)
            })?,
            None => vec![Point::zeros(); m],
        };
        let e = scorer.finish();
        Ok(Sensitivities {
            verdict: e.verdict,
            scores: [e.clearance_margin, e.limits_margin, e.violation],
            gradients: (0..m)
                .map(|j| [clearance[j], limits[j], violation[j]])
                .collect(),
        })
    }
}

/// Adds to `out[j]` the gradient by the j-th displacement Vⱼ of a score whose gradient by the
/// state at u of `curve`'s span is `gradient`: Σₖ Bⱼ⁽ᵏ⁾(u) times the k-th derivative's part
/// (3.29), with `basis` the moved basis functions on the span ([`Decision::moved_basis`]) and
/// `scale` from [`real_time_scale`].
fn pull_back(
    basis: &[MovedBasis; MAX_DEGREE + 1],
    curve: &SpanCurve,
    u: f64,
    scale: &[f64; 4],
    gradient: &StateGradient,
    out: &mut [Point],
) {
    let d = taylor_derivatives(basis, u - curve.start);
    for (j, o) in out.iter_mut().enumerate() {
        for (order, g) in gradient.iter().enumerate() {
            *o += g * (d[order][j] * scale[order]);
        }
    }
}
