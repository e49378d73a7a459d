//! The box QP of the whole-future floor (docs/tracker.md, "What limits tracking"):
//! min ½‖G δ + d‖² over lo ≤ δ ≤ hi, for a linear map G of one command per step to one position
//! error per step, solved by FISTA with adaptive restart, with a certified lower bound on its
//! optimum by Lagrangian duality.

use super::FloorError;

/// A linear map δ ↦ G δ of commands (one per step) to position errors (one per step), with its
/// adjoint. Both slices of a call have [`Response::dim`] entries.
pub trait Response {
    /// Steps of the horizon: the length of δ and of G δ.
    fn dim(&self) -> usize;
    /// out = G δ.
    fn forward(&self, delta: &[f64], out: &mut [f64]);
    /// out = Gᵀ r.
    fn adjoint(&self, r: &[f64], out: &mut [f64]);
}

/// A causal response measured on the simulator: `columns[j][k − j]` = ∂eₖ/∂δⱼ for k ≥ j (so
/// column j has `dim − j` entries).
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    columns: Vec<Vec<f64>>,
}

impl Measured {
    /// The response of `columns` (column j: the errors from step j on per unit of command j);
    /// an error if column j does not have `columns.len() − j` entries.
    pub fn new(columns: Vec<Vec<f64>>) -> Result<Self, FloorError> {
        let n = columns.len();
        match columns.iter().enumerate().find(|(j, c)| c.len() != n - j) {
            Some((j, c)) => Err(FloorError::QpLength {
                what: "measured response column",
                found: c.len(),
                expected: n - j,
            }),
            None => Ok(Self { columns }),
        }
    }
}

impl Response for Measured {
    fn dim(&self) -> usize {
        self.columns.len()
    }

    fn forward(&self, delta: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (j, (column, d)) in self.columns.iter().zip(delta).enumerate() {
            for (o, g) in out[j..].iter_mut().zip(column) {
                *o += g * d;
            }
        }
    }

    fn adjoint(&self, r: &[f64], out: &mut [f64]) {
        for (j, (o, column)) in out.iter_mut().zip(&self.columns).enumerate() {
            *o = column.iter().zip(&r[j..]).map(|(g, r)| g * r).sum();
        }
    }
}

/// What [`solve_box_qp`] found: the optimum lies in [`bound`, `value`].
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    /// A certified lower bound on the optimum of ½‖G δ + d‖² over the box.
    pub bound: f64,
    /// ½‖G δ + d‖² at the δ returned.
    pub value: f64,
    /// The best δ found, inside the box.
    pub delta: Vec<f64>,
}

/// Power-iteration steps for ‖G‖².
const POWER_ITERATIONS: usize = 100;

/// min ½‖G δ + d‖² over the box lo ≤ δ ≤ hi, d = `offset` (the errors at δ = 0), by
/// `iterations` steps of FISTA from the projection of δ = 0, with adaptive restart (O'Donoghue &
/// Candès: the momentum is dropped whenever a step would raise the cost, so the value never
/// rises).
///
/// The lower bound is the Lagrangian dual at the scaled final residual y = s r̂:
/// g(y) = −½‖y‖² + yᵀd + Σⱼ min(wⱼ loⱼ, wⱼ hiⱼ), w = Gᵀy, maximised over s ≥ 0 in closed form.
/// An error if the lengths differ from `response.dim()` or a box entry is empty or not finite.
pub fn solve_box_qp(
    response: &dyn Response,
    offset: &[f64],
    lo: &[f64],
    hi: &[f64],
    iterations: usize,
) -> Result<QpSolution, FloorError> {
    let n = response.dim();
    for (what, v) in [("offset", offset), ("lower bound", lo), ("upper bound", hi)] {
        if v.len() != n {
            return Err(FloorError::QpLength {
                what,
                found: v.len(),
                expected: n,
            });
        }
    }
    if let Some(index) =
        (0..n).find(|&j| !(lo[j].is_finite() && hi[j].is_finite() && lo[j] <= hi[j]))
    {
        return Err(FloorError::QpBox {
            index,
            lo: lo[index],
            hi: hi[index],
        });
    }
    let project = |j: usize, v: f64| v.clamp(lo[j], hi[j]);
    let (mut r, mut w) = (vec![0.0; n], vec![0.0; n]);
    // ‖G‖² by power iteration.
    let mut x = vec![1.0; n];
    let mut lipschitz = 0.0;
    for _ in 0..POWER_ITERATIONS {
        response.forward(&x, &mut r);
        response.adjoint(&r, &mut w);
        let norm = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            lipschitz = 0.0;
            break;
        }
        lipschitz = norm / x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x = w.iter().map(|v| v / norm).collect();
    }
    let residual = |delta: &[f64], r: &mut [f64]| {
        response.forward(delta, r);
        for (r, d) in r.iter_mut().zip(offset) {
            *r += d;
        }
        0.5 * r.iter().map(|v| v * v).sum::<f64>()
    };
    let mut x: Vec<f64> = (0..n).map(|j| project(j, 0.0)).collect();
    // G = 0 (or not finite): every δ costs the same, nothing to descend.
    if lipschitz > 0.0 {
        let step = 1.0 / (1.01 * lipschitz);
        let mut y = x.clone();
        let mut t = 1.0f64;
        let mut value = residual(&x, &mut r);
        for _ in 0..iterations {
            residual(&y, &mut r);
            response.adjoint(&r, &mut w);
            let next: Vec<f64> = (0..n).map(|j| project(j, y[j] - step * w[j])).collect();
            let next_value = residual(&next, &mut r);
            if next_value > value {
                t = 1.0;
                y = x.clone();
                continue;
            }
            let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
            y = (0..n)
                .map(|j| next[j] + (t - 1.0) / t_next * (next[j] - x[j]))
                .collect();
            x = next;
            value = next_value;
            t = t_next;
        }
    }
    // The dual bound at y = s r̂: g(s r̂) = −½ s² ‖r̂‖² + s (r̂ᵀd + Σⱼ min(ŵⱼ loⱼ, ŵⱼ hiⱼ)),
    // maximised over s ≥ 0.
    let value = residual(&x, &mut r);
    response.adjoint(&r, &mut w);
    let linear: f64 = (0..n)
        .map(|j| (w[j] * lo[j]).min(w[j] * hi[j]))
        .sum::<f64>()
        + r.iter().zip(offset).map(|(r, d)| r * d).sum::<f64>();
    let squared: f64 = r.iter().map(|v| v * v).sum();
    let bound = if linear > 0.0 && squared > 0.0 {
        linear * linear / (2.0 * squared)
    } else {
        0.0
    };
    Ok(QpSolution {
        bound,
        value,
        delta: x,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// G = I on three steps: the optimum is d clipped to the box, and the bound is tight.
    struct Identity;

    impl Response for Identity {
        fn dim(&self) -> usize {
            3
        }
        fn forward(&self, delta: &[f64], out: &mut [f64]) {
            out.copy_from_slice(delta);
        }
        fn adjoint(&self, r: &[f64], out: &mut [f64]) {
            out.copy_from_slice(r);
        }
    }

    #[test]
    fn identity_clips_and_the_bound_is_below_the_value() {
        let d = [1.0, -0.2, 0.5];
        let s = solve_box_qp(&Identity, &d, &[-0.5; 3], &[0.5; 3], 200).unwrap();
        // δ = −d clipped to ±0.5: residuals 0.5, 0, 0.
        assert!((s.delta[0] + 0.5).abs() < 1e-9 && (s.delta[1] - 0.2).abs() < 1e-9);
        assert!((s.value - 0.125).abs() < 1e-9, "{}", s.value);
        assert!(s.bound <= s.value + 1e-12 && s.bound > 0.12, "{}", s.bound);
    }

    #[test]
    fn a_measured_causal_response_matches_its_adjoint() {
        let g = Measured::new(vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0], vec![6.0]]).unwrap();
        let (delta, r) = ([1.0, -1.0, 0.5], [0.3, 0.2, -0.1]);
        let (mut gd, mut gtr) = ([0.0; 3], [0.0; 3]);
        g.forward(&delta, &mut gd);
        g.adjoint(&r, &mut gtr);
        let left: f64 = gd.iter().zip(r).map(|(a, b)| a * b).sum();
        let right: f64 = gtr.iter().zip(delta).map(|(a, b)| a * b).sum();
        assert!((left - right).abs() < 1e-12);
        assert!(Measured::new(vec![vec![1.0], vec![1.0]]).is_err());
    }

    #[test]
    fn bad_boxes_are_errors() {
        let d = [0.0; 3];
        assert!(matches!(
            solve_box_qp(&Identity, &d, &[0.0, 1.0, 0.0], &[0.0; 3], 1),
            Err(FloorError::QpBox { index: 1, .. })
        ));
        assert!(matches!(
            solve_box_qp(&Identity, &d[..2], &[0.0; 3], &[0.0; 3], 1),
            Err(FloorError::QpLength { .. })
        ));
    }
}
