//! Limited-memory BFGS (Nocedal & Wright, *Numerical Optimization*, Alg. 7.4 and 7.5) with a
//! backtracking line search on the Armijo condition, for the smooth penalty problems of
//! [`super::problem`]. Its budget is a number of iterations, never wall time, so a run is
//! deterministic.
//!
//! The maintained Rust crate for this is argmin; it was weighed and refused here: its executor
//! asks for the cost and the gradient in separate calls (ours come from one pass over the
//! samples, so that would double the work or need a cache), and its per-iteration state
//! machinery is larger than this whole solver, for problems of a few dozen variables.

/// Pairs (s, y) kept for the inverse-Hessian estimate.
pub const MEMORY: usize = 8;
/// Armijo's sufficient-decrease constant c₁.
const ARMIJO: f64 = 1e-4;
/// Halvings of the step before a line search gives up.
const MAX_BACKTRACKS: usize = 30;

/// A smooth function of a vector: its value and gradient at x (the gradient written into
/// `gradient`, of x's length).
pub trait Objective {
    fn value_and_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> f64;
}

/// Where a run stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    pub x: Vec<f64>,
    pub value: f64,
    /// Iterations taken (at most the budget).
    pub iterations: usize,
    /// Function evaluations, line searches included.
    pub evaluations: usize,
}

/// Minimises `f` from `x0` for at most `iterations` iterations, stopping early when the
/// gradient's largest component falls below `tolerance` or no step decreases f.
pub fn minimize(f: &mut dyn Objective, x0: Vec<f64>, iterations: usize, tolerance: f64) -> Minimum {
    let n = x0.len();
    let mut x = x0;
    let mut g = vec![0.0; n];
    let mut value = f.value_and_gradient(&x, &mut g);
    let mut evaluations = 1;
    let mut history: std::collections::VecDeque<(Vec<f64>, Vec<f64>, f64)> =
        std::collections::VecDeque::with_capacity(MEMORY);
    let (mut trial, mut trial_g) = (vec![0.0; n], vec![0.0; n]);
    let mut taken = 0;
    while taken < iterations {
        if g.iter().fold(0.0f64, |m, v| m.max(v.abs())) < tolerance {
            break;
        }
        let direction = two_loop(&g, &history);
        let slope: f64 = direction.iter().zip(&g).map(|(d, gi)| d * gi).sum();
        // Without curvature pairs, or where the estimate gives no descent (rounding), steepest
        // descent scaled so that its first trial moves no variable by more than one unit.
        let (direction, slope) = if slope < 0.0 && !history.is_empty() {
            (direction, slope)
        } else {
            history.clear();
            let largest = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let d: Vec<f64> = g.iter().map(|v| -v / largest).collect();
            let s = d.iter().zip(&g).map(|(di, gi)| di * gi).sum::<f64>();
            (d, s)
        };
        let mut step = 1.0;
        let mut accepted = None;
        for _ in 0..MAX_BACKTRACKS {
            for i in 0..n {
                trial[i] = x[i] + step * direction[i];
            }
            let v = f.value_and_gradient(&trial, &mut trial_g);
            evaluations += 1;
            if v.is_finite() && v <= value + ARMIJO * step * slope {
                accepted = Some(v);
                break;
            }
            step *= 0.5;
        }
        taken += 1;
        let Some(v) = accepted else { break };
        let s: Vec<f64> = (0..n).map(|i| trial[i] - x[i]).collect();
        let y: Vec<f64> = (0..n).map(|i| trial_g[i] - g[i]).collect();
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        // Keep a pair only where the curvature condition holds (the estimate stays positive).
        if sy > 1e-12 {
            if history.len() == MEMORY {
                history.pop_front();
            }
            history.push_back((s, y, 1.0 / sy));
        }
        std::mem::swap(&mut x, &mut trial);
        std::mem::swap(&mut g, &mut trial_g);
        value = v;
    }
    Minimum {
        x,
        value,
        iterations: taken,
        evaluations,
    }
}

/// −H·g by the two-loop recursion over the stored pairs, with H₀ = (sᵀy / yᵀy) I from the newest.
fn two_loop(
    g: &[f64],
    history: &std::collections::VecDeque<(Vec<f64>, Vec<f64>, f64)>,
) -> Vec<f64> {
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut q: Vec<f64> = g.to_vec();
    let mut alphas = Vec::with_capacity(history.len());
    for (s, y, rho) in history.iter().rev() {
        let alpha = rho * dot(s, &q);
        for (qi, yi) in q.iter_mut().zip(y) {
            *qi -= alpha * yi;
        }
        alphas.push(alpha);
    }
    if let Some((s, y, _)) = history.back() {
        let gamma = dot(s, y) / dot(y, y);
        q.iter_mut().for_each(|v| *v *= gamma);
    }
    for ((s, y, rho), alpha) in history.iter().zip(alphas.iter().rev()) {
        let beta = rho * dot(y, &q);
        for (qi, si) in q.iter_mut().zip(s) {
            *qi += (alpha - beta) * si;
        }
    }
    q.iter_mut().for_each(|v| *v = -*v);
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rosenbrock;
    impl Objective for Rosenbrock {
        fn value_and_gradient(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            let (a, b) = (x[0], x[1]);
            g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
            g[1] = 200.0 * (b - a * a);
            (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum_within_its_budget() {
        let m = minimize(&mut Rosenbrock, vec![-1.2, 1.0], 200, 1e-10);
        assert!(m.value < 1e-12, "{m:?}");
        assert!((m.x[0] - 1.0).abs() < 1e-5 && (m.x[1] - 1.0).abs() < 1e-5);
        assert!(m.iterations < 200);
    }

    #[test]
    fn stops_at_the_iteration_budget() {
        let m = minimize(&mut Rosenbrock, vec![-1.2, 1.0], 3, 0.0);
        assert_eq!(m.iterations, 3);
        assert!(m.value < 24.2, "a descent method lowers f: {}", m.value);
    }
}
