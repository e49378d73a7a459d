//! Linear-quadratic regulator design of our own (docs/tracker.md): zero-order-hold discretisation and the
//! algebraic Riccati equations by the structure-preserving doubling algorithm (SDA), on nalgebra.
//!
//! * [`zoh`]: exp([[A, B], [0, 0]] Δt) = [[A_d, B_d], [0, I]] — the exact discretisation of
//!   ẋ = Ax + Bu with u held over each step.
//! * [`solve_dare`]: X = AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q by SDA (Chu, Fan, Lin & Wang 2004;
//!   Lin & Xu 2006): with G = BR⁻¹Bᵀ, A₀ = A, G₀ = G, H₀ = Q and W = I + GₖHₖ,
//!   Aₖ₊₁ = AₖW⁻¹Aₖ, Gₖ₊₁ = Gₖ + AₖW⁻¹GₖAₖᵀ, Hₖ₊₁ = Hₖ + AₖᵀHₖW⁻¹Aₖ; Hₖ → X quadratically.
//! * [`solve_care`]: AᵀX + XA − XBR⁻¹BᵀX + Q = 0 by SDA after a Cayley transform with shift γ
//!   (Chu, Fan & Lin 2005): A_γ = A − γI, W_γ = A_γ + G A_γ⁻ᵀ Q, A₀ = I + 2γW_γ⁻¹,
//!   G₀ = 2γW_γ⁻¹GA_γ⁻ᵀ, H₀ = 2γW_γ⁻ᵀQA_γ⁻¹ (the Cayley image (ℋ+γI)(ℋ−γI)⁻¹ of the Hamiltonian
//!   brought to the first standard symplectic form), then the same doubling.
//! * [`dlqr`] / [`lqr`]: the optimal gains of (4.28) for the discrete and continuous problems.
//!
//! Verified against scipy's `solve_discrete_are`, `solve_continuous_are` and
//! `cont2discrete(method="zoh")` in `tests/riccati.rs` (fixtures generated once by
//! `tests/fixtures/riccati_fixtures.py`).

use nalgebra::DMatrix;

/// Doubling steps before giving up (SDA converges quadratically; 60 is far beyond need).
const MAX_ITERATIONS: usize = 60;
/// Relative change of Hₖ at which the doubling stops.
const TOLERANCE: f64 = 1e-14;
/// Below this relative change a change that no longer shrinks is rounding noise: stop there.
const STALL_TOLERANCE: f64 = 1e-11;

/// Why a design failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    #[error("{what} is {rows}×{cols}, expected {expected_rows}×{expected_cols}")]
    Dimension {
        what: &'static str,
        rows: usize,
        cols: usize,
        expected_rows: usize,
        expected_cols: usize,
    },
    #[error("{what} is singular")]
    Singular { what: &'static str },
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error("the doubling did not converge in {iterations} iterations (is (A, B) stabilisable?)")]
    NoConvergence { iterations: usize },
}

type M = DMatrix<f64>;

fn check(what: &'static str, m: &M, rows: usize, cols: usize) -> Result<(), RiccatiError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(RiccatiError::Dimension {
            what,
            rows: m.nrows(),
            cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
        });
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(RiccatiError::NonFinite { what });
    }
    Ok(())
}

fn check_problem(a: &M, b: &M, q: &M, r: &M) -> Result<(usize, usize), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    check("A", a, n, n)?;
    check("B", b, n, m)?;
    check("Q", q, n, n)?;
    check("R", r, m, m)?;
    Ok((n, m))
}

fn inverse(m: M, what: &'static str) -> Result<M, RiccatiError> {
    let inv = m.try_inverse().ok_or(RiccatiError::Singular { what })?;
    if inv.iter().all(|v| v.is_finite()) {
        Ok(inv)
    } else {
        Err(RiccatiError::Singular { what })
    }
}

fn symmetrize(m: &M) -> M {
    (m + m.transpose()) * 0.5
}

/// ZOH discretisation (A_d, B_d) of (A, B) for step `dt` seconds (module docs).
pub fn zoh(a: &M, b: &M, dt: f64) -> Result<(M, M), RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    check("A", a, n, n)?;
    check("B", b, n, m)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(RiccatiError::NonFinite { what: "dt" });
    }
    let mut big = M::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    big.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = big.exp();
    let ad = e.view((0, 0), (n, n)).into_owned();
    let bd = e.view((0, n), (n, m)).into_owned();
    check("A_d", &ad, n, n)?;
    check("B_d", &bd, n, m)?;
    Ok((ad, bd))
}

/// The doubling iteration shared by the DARE and the CARE; returns lim Hₖ.
fn doubling(mut a: M, mut g: M, mut h: M) -> Result<M, RiccatiError> {
    let n = a.nrows();
    let identity = M::identity(n, n);
    let mut previous = f64::INFINITY;
    for _ in 0..MAX_ITERATIONS {
        let w_inv = inverse(&identity + &g * &h, "I + G H")?;
        let a_w = &a * &w_inv;
        let g_next = symmetrize(&(&g + &a_w * &g * a.transpose()));
        let h_next = symmetrize(&(&h + a.transpose() * &h * &w_inv * &a));
        let a_next = &a_w * &a;
        let change = (&h_next - &h).norm();
        let scale = h_next.norm().max(f64::MIN_POSITIVE);
        a = a_next;
        g = g_next;
        h = h_next;
        if !h.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::NonFinite { what: "X" });
        }
        // Converged, or stalled at rounding level after converging.
        if change <= TOLERANCE * scale || (change <= STALL_TOLERANCE * scale && change >= previous)
        {
            return Ok(h);
        }
        previous = change;
    }
    Err(RiccatiError::NoConvergence {
        iterations: MAX_ITERATIONS,
    })
}

/// The stabilising solution X of the DARE (module docs).
pub fn solve_dare(a: &M, b: &M, q: &M, r: &M) -> Result<M, RiccatiError> {
    check_problem(a, b, q, r)?;
    let r_inv = inverse(r.clone(), "R")?;
    let g = symmetrize(&(b * r_inv * b.transpose()));
    doubling(a.clone(), g, symmetrize(q))
}

/// The stabilising solution X of the CARE (module docs). The Cayley shift γ is taken from the
/// size of A (γ = max(1, ‖A‖_F)), away from A's eigenvalues for the systems of this crate.
pub fn solve_care(a: &M, b: &M, q: &M, r: &M) -> Result<M, RiccatiError> {
    let (n, _) = check_problem(a, b, q, r)?;
    let r_inv = inverse(r.clone(), "R")?;
    let g = symmetrize(&(b * r_inv * b.transpose()));
    let q = symmetrize(q);
    let gamma = a.norm().max(1.0);
    let identity = M::identity(n, n);
    let a_g = a - &identity * gamma;
    let a_g_inv = inverse(a_g.clone(), "A − γI")?;
    let w = &a_g + &g * a_g_inv.transpose() * &q;
    let w_inv = inverse(w, "W_γ")?;
    let a0 = &identity + &w_inv * (2.0 * gamma);
    let g0 = symmetrize(&(&w_inv * &g * a_g_inv.transpose() * (2.0 * gamma)));
    let h0 = symmetrize(&(w_inv.transpose() * &q * &a_g_inv * (2.0 * gamma)));
    doubling(a0, g0, h0)
}

/// Discrete LQR: K = (R + BᵀXB)⁻¹BᵀXA with X from [`solve_dare`]; u = −Kx. Returns (K, X).
pub fn dlqr(a: &M, b: &M, q: &M, r: &M) -> Result<(M, M), RiccatiError> {
    let x = solve_dare(a, b, q, r)?;
    let btx = b.transpose() * &x;
    let k = inverse(r + &btx * b, "R + BᵀXB")? * btx * a;
    Ok((k, x))
}

/// Continuous LQR: K = R⁻¹BᵀX with X from [`solve_care`]; u = −Kx. Returns (K, X).
pub fn lqr(a: &M, b: &M, q: &M, r: &M) -> Result<(M, M), RiccatiError> {
    let x = solve_care(a, b, q, r)?;
    let k = inverse(r.clone(), "R")? * b.transpose() * &x;
    Ok((k, x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_dare_and_care_have_closed_forms() {
        // x' = a x + b u: CARE 2aX − b²X²/r + q = 0 → X = r(a + √(a² + b² q/r))/b².
        let (a, b, q, r) = (0.7, 2.0, 3.0, 0.5);
        let x = solve_care(
            &M::from_element(1, 1, a),
            &M::from_element(1, 1, b),
            &M::from_element(1, 1, q),
            &M::from_element(1, 1, r),
        )
        .unwrap()[(0, 0)];
        let exact = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
        assert!((x - exact).abs() < 1e-12 * exact, "{x} vs {exact}");
        // DARE residual.
        let (a, b, q, r) = (1.2, 0.5, 1.0, 2.0);
        let m = |v| M::from_element(1, 1, v);
        let x = solve_dare(&m(a), &m(b), &m(q), &m(r)).unwrap()[(0, 0)];
        let res = a * a * x - (a * x * b).powi(2) / (r + b * b * x) + q - x;
        assert!(res.abs() < 1e-12 * x, "{res}");
    }

    #[test]
    fn bad_shapes_are_typed_errors() {
        let e = solve_dare(
            &M::identity(2, 2),
            &M::zeros(3, 1),
            &M::identity(2, 2),
            &M::identity(1, 1),
        );
        assert!(matches!(e, Err(RiccatiError::Dimension { what: "B", .. })));
        let e = solve_dare(
            &M::identity(2, 2),
            &M::zeros(2, 1),
            &M::identity(2, 2),
            &M::zeros(1, 1),
        );
        assert!(matches!(e, Err(RiccatiError::Singular { what: "R" })));
        assert!(zoh(&M::identity(2, 2), &M::zeros(2, 1), f64::NAN).is_err());
    }
}
