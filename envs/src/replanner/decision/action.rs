//! The action mapping: an action in the vehicle frame to world displacements of the moved
//! control points around the action origin, and the origins themselves, the push-away and the
//! smooth push (3.29).

use super::spans::{GAUSS_LEGENDRE_4, ModifiedSpan, real_time_scale};
use super::{Decision, DecisionError, MAX_RELOCATED};
use crate::bspline::{BSpline, MAX_DEGREE, Point, SplineError, Trajectory};

impl Decision {
    /// World-frame displacements of the moved control points for an action in the vehicle frame:
    /// the action origin plus each component clipped to [−1, 1] and scaled by the action bound.
    /// Non-finite components count as zero.
    pub fn displacements(&self, action: &[f32]) -> Vec<Point> {
        let c = |k: usize| {
            let a = action.get(k).copied().unwrap_or(0.0) as f64;
            if a.is_finite() {
                a.clamp(-1.0, 1.0) * self.action_bound
            } else {
                0.0
            }
        };
        (0..self.moved.len())
            .map(|j| {
                self.action_origin[j]
                    + self
                        .frame
                        .vector_to_world(Point::new(c(2 * j), c(2 * j + 1)))
            })
            .collect()
    }

    /// The action's bound, metres: a component of ±1 moves a point this far from the origin.
    pub fn action_bound(&self) -> f64 {
        self.action_bound
    }

    /// The world-frame displacement a zero action means, per moved point.
    pub fn action_origin(&self) -> &[Point] {
        &self.action_origin
    }

    /// The push-away displacement (the same for every moved point): straight away from the
    /// obstacle by the missing clearance at ū, divided by Σⱼ B_{iⱼ}(ū) because the curve at ū
    /// follows a displacement V by V·Σⱼ B_{iⱼ}(ū) (3.29), plus a 2 cm margin. Zero when the
    /// clearance at ū already holds.
    pub fn push_away(&self) -> Point {
        push_away(
            self.frame.left(),
            &self.inserted,
            self.u_bar,
            self.target,
            self.target_radius,
            self.limits.clearance,
            &basis_at(&self.inserted.spline, &self.moved, self.u_bar),
        )
    }

    /// The action (vehicle frame, in [−1, 1] before clipping) that produces world displacements.
    pub fn action_for(&self, displacements: &[Point]) -> Vec<f32> {
        displacements
            .iter()
            .zip(&self.action_origin)
            .flat_map(|(d, origin)| {
                let l = self.frame.vector_to_local(*d - origin) / self.action_bound;
                [l.x as f32, l.y as f32]
            })
            .collect()
    }

    /// Value of the j-th moved basis function at ū (how far the curve follows Vⱼ there).
    pub fn basis_at_u_bar(&self, j: usize) -> f64 {
        basis_at(&self.inserted.spline, &self.moved[j..=j], self.u_bar)[0]
    }

    /// The smooth push ([`crate::replanner::ActionOrigin::SmoothPush`]): displacements αⱼ n of the moved
    /// points along the push-away direction n, with the push-away's displacement of the curve at
    /// ū (Σⱼ αⱼ Bⱼ(ū) = ‖push-away‖ Σⱼ Bⱼ(ū), by (3.29)), that minimise the squared jerk of the
    /// new curve integrated over the modified interval, ∫ ‖j(t) + Σⱼ αⱼ Bⱼ‴(t) n‖² dt (exact:
    /// Gauss–Legendre on each knot span). Zero when the clearance at ū already holds.
    pub fn smooth_push(&self) -> Result<Vec<Point>, DecisionError> {
        Ok(smooth_push(
            self.push_away(),
            &self.inserted,
            &self.spans,
            &self.moved,
            &basis_at(&self.inserted.spline, &self.moved, self.u_bar),
        )?)
    }
}

/// B_i(u) of `spline` for each index i (0 outside its support or on error).
pub(super) fn basis_at(spline: &BSpline, indices: &[usize], u: f64) -> Vec<f64> {
    let mut out = [0.0; MAX_DEGREE + 1];
    let Ok(span) = spline.basis_functions(u, &mut out) else {
        return vec![0.0; indices.len()];
    };
    let p = spline.degree();
    indices
        .iter()
        .map(|&i| {
            if i + p >= span && i <= span {
                out[i + p - span]
            } else {
                0.0
            }
        })
        .collect()
}

/// See [`Decision::smooth_push`]: the equality-constrained least squares
/// min αᵀGα + 2cᵀα s.t. bᵀα = d, solved through its KKT system [G b; bᵀ 0] [α; λ] = [−c; d],
/// with G = ∫ B‴B‴ᵀ dt and c = ∫ (j·n) B‴ dt over the modified interval. Falls back to the
/// uniform push when the system is singular (no jerk on the interval).
pub(super) fn smooth_push(
    push: Point,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
    basis_at_u_bar: &[f64],
) -> Result<Vec<Point>, SplineError> {
    let m = moved.len();
    let norm = push.norm();
    if norm <= 0.0 {
        return Ok(vec![Point::zeros(); m]);
    }
    let n = push / norm;
    let spline = &inserted.spline;
    if spline.degree() < 3 {
        // No jerk on the interval: every share is as good, and the uniform push is the answer.
        return Ok(vec![push; m]);
    }
    // One lane per moved point and one for the curve (L = m + 1), and the KKT system of the same
    // size, on the stack.
    match m {
        1 => smooth_shares::<2>(n, norm, inserted, spans, moved, basis_at_u_bar),
        2 => smooth_shares::<3>(n, norm, inserted, spans, moved, basis_at_u_bar),
        3 => smooth_shares::<4>(n, norm, inserted, spans, moved, basis_at_u_bar),
        4 => smooth_shares::<5>(n, norm, inserted, spans, moved, basis_at_u_bar),
        5 => smooth_shares::<6>(n, norm, inserted, spans, moved, basis_at_u_bar),
        6 => smooth_shares::<7>(n, norm, inserted, spans, moved, basis_at_u_bar),
        7 => smooth_shares::<8>(n, norm, inserted, spans, moved, basis_at_u_bar),
        _ => {
            smooth_shares::<{ MAX_RELOCATED + 1 }>(n, norm, inserted, spans, moved, basis_at_u_bar)
        }
    }
}

/// The shares of [`smooth_push`] for `L − 1` moved points along the unit direction `n`, the
/// push's length `norm`: the KKT system [G b; bᵀ 0] [α; λ] = [−c; d] of size `L`, the
/// multiplier last.
fn smooth_shares<const L: usize>(
    n: Point,
    norm: f64,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
    basis_at_u_bar: &[f64],
) -> Result<Vec<Point>, SplineError>
where
    nalgebra::Const<L>: nalgebra::DimMin<nalgebra::Const<L>, Output = nalgebra::Const<L>>,
{
    let m = L - 1;
    let (mut kkt, mut rhs) = jerk_integrals::<L>(n, inserted, spans, moved)?;
    for (j, &b) in basis_at_u_bar.iter().enumerate().take(m) {
        kkt[(j, m)] = b;
        kkt[(m, j)] = b;
    }
    kkt[(m, m)] = 0.0;
    rhs[m] = norm * basis_at_u_bar.iter().sum::<f64>();
    Ok(match kkt.lu().solve(&rhs) {
        Some(x) if x.iter().all(|v| v.is_finite()) => (0..m).map(|j| n * x[j]).collect(),
        _ => vec![n * norm; m],
    })
}

/// The integrals [`smooth_push`] solves with, over the modified interval: G_jl = ∫ Bⱼ‴ B_l‴ dt
/// for the moved basis functions and c_j = −∫ (j·n) Bⱼ‴ dt for the curve's jerk j along `n`
/// (exact: Gauss–Legendre on each knot span). `L` is the number of moved points + 1, the lanes
/// of [`Jerks`]; G and c fill the first L − 1 rows (and columns) of the returned matrix and
/// vector, the rest is zero.
fn jerk_integrals<const L: usize>(
    n: Point,
    inserted: &Trajectory,
    spans: &[ModifiedSpan],
    moved: &[usize],
) -> Result<(nalgebra::SMatrix<f64, L, L>, Jerks<L>), SplineError> {
    let spline = &inserted.spline;
    let m = L - 1;
    let t = inserted.duration();
    let scale = real_time_scale(t);
    let (p, cps) = (spline.degree(), spline.control_points());
    // The jerks of the moved basis functions and of the curve along n (Σᵢ (Pᵢ·n) B_i‴) are
    // combinations of the degree-(p−3) B-splines, carried together: the moved ones in the first
    // m lanes, the curve's in the last. Their weights come from differentiating the window of
    // basis functions the modified spans use three times.
    let (first, last) = (spans[0].span - p, spans[spans.len() - 1].span);
    let carried: Vec<Jerks<L>> = (first..=last)
        .map(|i| {
            let mut c = Jerks::<L>::zeros();
            c[m] = cps[i].dot(&n);
            if let Some(j) = moved.iter().position(|&moved| moved == i) {
                c[j] = 1.0;
            }
            c
        })
        .collect();
    let third = spline.derivative_coefficients(3, first, &carried)?;
    let q = p - 3;
    // Only the upper triangle of the symmetric G is summed, then mirrored.
    let mut gram = nalgebra::SMatrix::<f64, L, L>::zeros();
    let mut linear = Jerks::<L>::zeros();
    for span in spans {
        let k = span.span;
        // third[j] weighs B_{first+3+j, q}; the span needs B_{k−q}, …, B_k.
        let weights = &third[k - q - first - 3..=k - first - 3];
        let nodes: [(f64, f64); 4] = std::array::from_fn(|i| {
            let (x, w) = GAUSS_LEGENDRE_4[i];
            span.node(x, w, t)
        });
        let bases = spline.lower_basis_functions(q, k, &nodes.map(|(u, _)| u))?;
        for (&(_, dt), basis) in nodes.iter().zip(&bases) {
            let jerks = weights
                .iter()
                .zip(basis)
                .fold(Jerks::<L>::zeros(), |acc, (w, b)| acc + w * *b)
                * scale[3];
            let weighted = jerks * dt;
            for l in 0..m {
                for j in 0..=l {
                    gram[(j, l)] += weighted[j] * jerks[l];
                }
                linear[l] -= weighted[l] * jerks[m];
            }
        }
    }
    for l in 0..m {
        for j in 0..l {
            gram[(l, j)] = gram[(j, l)];
        }
    }
    Ok((gram, linear))
}

/// The jerks [`smooth_push`] carries together: the moved basis functions' and, last, the
/// curve's along the push direction (`L` = moved points + 1).
type Jerks<const L: usize> = nalgebra::SVector<f64, L>;

/// Margin added to the push-away displacement, metres.
pub const PUSH_AWAY_MARGIN: f64 = 0.02;

/// See [`Decision::push_away`].
pub(super) fn push_away(
    left: Point,
    inserted: &Trajectory,
    u_bar: f64,
    target: Point,
    target_radius: f64,
    clearance: f64,
    basis_at_u_bar: &[f64],
) -> Point {
    let spline = &inserted.spline;
    let Ok(at) = spline.point(u_bar) else {
        return Point::zeros();
    };
    let away = at - target;
    let dist = away.norm();
    let dir = if dist > 1e-9 {
        away / dist
    } else {
        // Dead centre: dodge to the vehicle's left.
        left
    };
    let needed = target_radius + clearance + PUSH_AWAY_MARGIN - dist;
    let basis: f64 = basis_at_u_bar.iter().sum();
    if needed <= 0.0 || basis <= 1e-9 {
        return Point::zeros();
    }
    dir * (needed / basis)
}
