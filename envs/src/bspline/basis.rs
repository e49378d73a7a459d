//! The basis kernels (Piegl & Tiller): a knot span's basis functions of every degree by A2.2's
//! recurrence, the Taylor coefficients of a combination of them on the span (A3.3–A3.4), and
//! DersBasisFuns (A2.3), on stack arrays, specialised per degree so that their loops unroll.

use super::{Coefficient, ORDER};

/// Calls `$kernel::<P, P + 1, generics…>(args)` for the degree `$p` in 1..=[`MAX_DEGREE`](super::MAX_DEGREE) (a compile-time P, so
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
pub(super) use for_degree;

/// The knots a degree-p basis on knot span `span` depends on, u_{span−p+1} … u_{span+p}, as
/// `window[j]` = u_{span−p+1+j} (so u_{span+e} = window[p − 1 + e]).
pub(super) fn knot_window(knots: &[f64], p: usize, span: usize) -> [f64; 2 * ORDER] {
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
/// q ≤ P, from a [`knot_window`] and its [`reciprocals`]. The loop over r runs over all N
/// entries, so that it unrolls: past r = q the lower degree's entries and the reciprocals are
/// zero, so the extra terms add exact zeros (and at the span's start, B_{span,q}(u_span) = 0
/// comes out as an exact zero too).
fn basis_triangle<const P: usize, const N: usize>(
    window: &[f64; 2 * ORDER],
    inverse: &[[f64; N]; N],
    u: f64,
) -> [[f64; N]; N] {
    let mut out = [[0.0; N]; N];
    out[0][0] = 1.0;
    for q in 1..=P {
        let mut saved = 0.0;
        for r in 0..N {
            // right + left = u_{span+r+1} − u_{span+r+1−q}.
            let (right, left) = (window[P + r] - u, u - window[P + r - q]);
            let temp = out[q - 1][r] * inverse[q][r];
            out[q][r] = saved + right * temp;
            saved = left * temp;
        }
    }
    out
}

/// The degree-P basis functions nonzero on a knot span at each of `us`, from its
/// [`knot_window`] (A2.2): the first N entries of `out[i]` at `us[i]` (the caller's zeros stay
/// past them), the knot differences' reciprocals taken once.
pub(super) fn basis_on_span<const P: usize, const N: usize>(
    window: &[f64; 2 * ORDER],
    us: &[f64],
    out: &mut [[f64; ORDER]],
) {
    let inverse = reciprocals::<P, N>(window);
    for (o, &u) in out.iter_mut().zip(us) {
        o[..N].copy_from_slice(&basis_triangle::<P, N>(window, &inverse, u)[P]);
    }
}

/// The Taylor coefficients at u_span of Σᵢ bᵢ B_{span−P+i, P} on knot span `span`
/// ([`BSpline::span_polynomial`](super::BSpline::span_polynomial)), from its [`knot_window`] and `points[i]` = bᵢ, i ≤ P (for the
/// curve, its control points P_{span−P+i}):
///
/// * lower[q][r] = B_{span−q+r, q}(u_span) for every degree q ≤ P ([`basis_triangle`]);
/// * the m-th derivative's control points, updated in place (A3.3):
///   Q⁽ᵐ⁾ᵢ = (P−m+1)(Q⁽ᵐ⁻¹⁾ᵢ₊₁ − Q⁽ᵐ⁻¹⁾ᵢ)/(u_{span+i+1} − u_{span+i+m−P});
/// * p⁽ᵐ⁾(u_span) = Σᵢ Q⁽ᵐ⁾ᵢ B_{·, P−m}(u_span) (A3.4), and cₘ = p⁽ᵐ⁾(u_span)/m!.
pub(super) fn taylor_on_span<const P: usize, const N: usize, T: Coefficient>(
    window: &[f64; 2 * ORDER],
    mut points: [T; ORDER],
) -> [T; ORDER] {
    let inverse = reciprocals::<P, N>(window);
    let lower = basis_triangle::<P, N>(window, &inverse, window[P - 1]);
    let zero = points[0] * 0.0;
    let mut coefficients = [zero; ORDER];
    let mut factorial = 1.0;
    // The loops run over fixed lengths, so that they unroll: the entries past the live ones
    // meet zero reciprocals and zero basis values (B_{span, q}(u_span) = 0 for q ≥ 1, and
    // `lower` is zero past each degree), so they add exact zeros.
    for (m, coefficient) in coefficients.iter_mut().enumerate().take(N) {
        let l = P - m + 1;
        if m > 0 {
            let scale = l as f64;
            for i in 0..N - 1 {
                points[i] = (points[i + 1] - points[i]) * (scale * inverse[l][i]);
            }
            factorial *= m as f64;
        }
        let mut derivative = zero;
        for i in 0..N {
            derivative = derivative + points[i] * lower[P - m][i];
        }
        *coefficient = derivative * (1.0 / factorial);
    }
    coefficients
}

/// A2.3 DersBasisFuns: `ders[k][j]` = k-th derivative of B_{span−p+j,p}(u), k ≤ order.
/// Works on stack arrays only (no allocation), so it can run in a control loop. The knot
/// differences' reciprocals are taken once, so the derivative recurrences only multiply.
pub(super) fn ders_basis_funs(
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
