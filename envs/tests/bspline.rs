//! Property tests for `knotfly_envs::bspline`: clamped B-spline evaluation, derivatives (pointwise
//! A2.3 against the derivative curve and finite differences), Boehm knot insertion (3.30)–(3.31),
//! control-point relocation (3.27)–(3.29) with local support (property 4), the convex hull
//! property (property 3), constant-speed Greville straight lines, basis-function identities,
//! and error reporting (never panicking) on bad input.
//!
//! Random splines have degree 1..=7, degree+1..=degree+15 control points with coordinates in
//! [-10, 10], and non-uniform clamped knot vectors whose interior knots are random sorted values
//! in (0, 1), optionally repeated up to multiplicity p. Distinct knots are kept at least ~1/250
//! apart so that high derivatives stay well conditioned enough for 1e-9 relative comparisons.

use knotfly_envs::bspline::{
    BSpline, MAX_DEGREE, Point, SplineError, Trajectory, uniform_clamped_knots,
};
use proptest::prelude::*;

const ORDER: usize = MAX_DEGREE + 1;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// |a − b| ≤ tol · max(1, |a|, |b|) for vectors (Euclidean norms).
fn close_pt(a: &Point, b: &Point, tol: f64) -> bool {
    (a - b).norm() <= tol * 1f64.max(a.norm()).max(b.norm())
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * 1f64.max(a.abs()).max(b.abs())
}

/// Builds a clamped knot vector for `count` control points of degree `p` from random inputs:
/// the interior knot count is `count − p − 1`; each distinct interior value gets a multiplicity
/// from `mults` (clamped to what remains, all 1 unless `repeats`), and the distinct values are
/// the normalised cumulative sums of `gaps` (each in [0.25, 4], so neighbours are ≥ ~1/250 apart).
fn build_knots(p: usize, count: usize, repeats: bool, mults: &[usize], gaps: &[f64]) -> Vec<f64> {
    let interior = count - p - 1;
    let mut multiplicities = Vec::new();
    let mut remaining = interior;
    let mut idx = 0;
    while remaining > 0 {
        let m = if repeats { mults[idx].clamp(1, p) } else { 1 };
        let m = m.min(remaining);
        multiplicities.push(m);
        remaining -= m;
        idx += 1;
    }
    let distinct = multiplicities.len();
    let total: f64 = gaps[..=distinct].iter().sum();
    let mut knots = vec![0.0; p + 1];
    let mut acc = 0.0;
    for (j, &m) in multiplicities.iter().enumerate() {
        acc += gaps[j];
        let v = acc / total;
        knots.extend(std::iter::repeat_n(v, m));
    }
    knots.extend(std::iter::repeat_n(1.0, p + 1));
    knots
}

/// Random valid splines (see the module doc).
fn spline_strategy() -> impl Strategy<Value = BSpline> {
    (1usize..=7, 0usize..=14, any::<bool>())
        .prop_flat_map(|(p, interior, repeats)| {
            let count = p + 1 + interior;
            (
                Just(p),
                Just(count),
                Just(repeats),
                prop::collection::vec(1usize..=p, interior.max(1)),
                prop::collection::vec(0.25f64..4.0, interior + 1),
                prop::collection::vec((-10.0f64..=10.0, -10.0f64..=10.0), count),
            )
        })
        .prop_map(|(p, count, repeats, mults, gaps, cps)| {
            let knots = build_knots(p, count, repeats, &mults, &gaps);
            let cps = cps.into_iter().map(|(x, y)| Point::new(x, y)).collect();
            BSpline::new(p, knots, cps).expect("generated spline must be valid")
        })
}

/// Random parameters in [0, 1] to add to the fixed sample set.
fn params_strategy() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(0.0f64..=1.0, 16)
}

/// Sample parameters: endpoints, every knot, a uniform grid, plus `extra`.
fn sample_params(s: &BSpline, extra: &[f64]) -> Vec<f64> {
    let mut us = vec![0.0, 1.0];
    us.extend_from_slice(s.knots());
    us.extend((0..=40).map(|j| j as f64 / 40.0));
    us.extend_from_slice(extra);
    us.sort_by(f64::total_cmp);
    us.dedup();
    us
}

/// Distinct interior knot values with their multiplicities.
fn interior_knots(s: &BSpline) -> Vec<(f64, usize)> {
    let p = s.degree();
    let k = s.knots();
    let mut out: Vec<(f64, usize)> = Vec::new();
    for &v in &k[p + 1..k.len() - p - 1] {
        match out.last_mut() {
            Some((last, m)) if *last == v => *m += 1,
            _ => out.push((v, 1)),
        }
    }
    out
}

fn max_interior_multiplicity(s: &BSpline) -> usize {
    interior_knots(s).iter().map(|&(_, m)| m).max().unwrap_or(0)
}

/// B_{i,p}(u) through the public `basis_functions` (zero outside the active window).
fn basis_i(s: &BSpline, i: usize, u: f64) -> f64 {
    let mut b = [0.0; ORDER];
    let span = s.basis_functions(u, &mut b).unwrap();
    let first = span - s.degree();
    if i >= first && i <= span {
        b[i - first]
    } else {
        0.0
    }
}

/// Independent reference: Cox–de Boor recursion with the half-open convention (u < 1).
fn cox_de_boor(knots: &[f64], i: usize, p: usize, u: f64) -> f64 {
    if p == 0 {
        return if knots[i] <= u && u < knots[i + 1] {
            1.0
        } else {
            0.0
        };
    }
    let mut v = 0.0;
    let d1 = knots[i + p] - knots[i];
    if d1 > 0.0 {
        v += (u - knots[i]) / d1 * cox_de_boor(knots, i, p - 1, u);
    }
    let d2 = knots[i + p + 1] - knots[i + 1];
    if d2 > 0.0 {
        v += (knots[i + p + 1] - u) / d2 * cox_de_boor(knots, i + 1, p - 1, u);
    }
    v
}

/// Independent reference: de Boor's algorithm with a linear span search.
fn de_boor(s: &BSpline, u: f64) -> Point {
    let p = s.degree();
    let t = s.knots();
    let c = s.control_points();
    let n = c.len() - 1;
    let k = if u >= 1.0 {
        (p..=n).rev().find(|&k| t[k] < t[k + 1]).unwrap()
    } else {
        (p..=n).find(|&k| t[k] <= u && u < t[k + 1]).unwrap()
    };
    let mut d: Vec<Point> = (0..=p).map(|j| c[j + k - p]).collect();
    for r in 1..=p {
        for j in (r..=p).rev() {
            let i = j + k - p;
            let alpha = (u - t[i]) / (t[i + p + 1 - r] - t[i]);
            d[j] = d[j - 1] * (1.0 - alpha) + d[j] * alpha;
        }
    }
    d[p]
}

/// 2-D convex-hull containment with tolerance `tol` (a distance). Monotone chain; collinear
/// points are dropped from the hull, and degenerate hulls (a point or a segment) fall back to
/// a distance check.
fn in_convex_hull(pts: &[Point], q: &Point, tol: f64) -> bool {
    let mut v: Vec<Point> = pts.to_vec();
    v.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    v.dedup();
    let cross = |o: &Point, a: &Point, b: &Point| (a - o).perp(&(b - o));
    if v.len() == 1 {
        return (q - v[0]).norm() <= tol;
    }
    let mut hull: Vec<Point> = Vec::new();
    for p in v.iter() {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(*p);
    }
    let lower_len = hull.len() + 1;
    for p in v.iter().rev().skip(1) {
        while hull.len() >= lower_len
            && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0
        {
            hull.pop();
        }
        hull.push(*p);
    }
    hull.pop(); // the first point is repeated at the end
    if hull.len() < 3 {
        // All points collinear: the hull is the segment between the extreme points.
        let (a, b) = (v[0], v[v.len() - 1]);
        let ab = b - a;
        let t = ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        return (q - (a + ab * t)).norm() <= tol;
    }
    // Counter-clockwise hull: q is inside iff it is left of (or within tol of) every edge.
    (0..hull.len()).all(|e| {
        let a = hull[e];
        let b = hull[(e + 1) % hull.len()];
        cross(&a, &b, q) / (b - a).norm() >= -tol
    })
}

/// Applies `derivative_curve` k times.
fn nth_derivative_curve(s: &BSpline, k: usize) -> Result<BSpline, SplineError> {
    let mut d = s.clone();
    for _ in 0..k {
        d = d.derivative_curve()?;
    }
    Ok(d)
}

fn derivs(s: &BSpline, u: f64) -> [Point; 6] {
    let mut out = [Point::zeros(); 6];
    s.derivatives(u, &mut out).unwrap();
    out
}

/// Condition scale of the k-th derivative at u: Σⱼ |Pⱼ| |B⁽ᵏ⁾ⱼ(u)|, the size of the terms whose
/// cancellation produces the result. Round-off in any evaluation is a few ulps of this, which
/// matters only where knots nearly coincide (e.g. a knot inserted 1e-3 from another).
fn cond(s: &BSpline, u: f64, k: usize) -> f64 {
    let p = s.degree();
    let mut d = [[0.0; ORDER]; ORDER];
    let span = s.basis_derivatives(u, k, &mut d).unwrap();
    (0..=p)
        .map(|j| s.control_points()[span - p + j].norm() * d[k][j].abs())
        .sum()
}

/// Round-off allowance ≈ 4500 ulps of the condition scale (on top of the relative tolerance).
const ROUNDOFF: f64 = 1e-12;

// ---------------------------------------------------------------------------------------------
// Property tests
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Sanity of the generator and of evaluation against independent references: `point` equals
    /// de Boor's algorithm, and `find_span` returns the span containing u.
    #[test]
    fn point_matches_de_boor_and_find_span(s in spline_strategy(), extra in params_strategy()) {
        let n = s.len() - 1;
        let p = s.degree();
        let t = s.knots();
        prop_assert_eq!(t.len(), s.len() + p + 1);
        for u in sample_params(&s, &extra) {
            let got = s.point(u).unwrap();
            let want = de_boor(&s, u);
            prop_assert!(close_pt(&got, &want, 1e-12), "u={u}: {got:?} vs de Boor {want:?}");
            let k = s.find_span(u).unwrap();
            prop_assert!(k >= p && k <= n);
            prop_assert!(t[k] < t[k + 1], "span {k} is empty");
            if u < 1.0 {
                prop_assert!(t[k] <= u && u < t[k + 1], "u={u} not in span {k}");
            } else {
                prop_assert_eq!(t[k + 1], 1.0);
            }
        }
        // spans() tiles [0, 1] in order.
        let spans: Vec<_> = s.spans().collect();
        prop_assert_eq!(spans.first().unwrap().1, 0.0);
        prop_assert_eq!(spans.last().unwrap().2, 1.0);
        for w in spans.windows(2) {
            prop_assert_eq!(w[0].2, w[1].1);
        }
        // Clamped ends interpolate the first and last control points.
        prop_assert!(close_pt(&s.point(0.0).unwrap(), &s.control_points()[0], 1e-14));
        prop_assert!(close_pt(&s.point(1.0).unwrap(), &s.control_points()[n], 1e-14));
    }

    /// Knot insertion (Boehm, thesis (3.30)–(3.31)) leaves the curve and its derivatives
    /// unchanged, adds exactly one control point and keeps the knots sorted.
    #[test]
    fn knot_insertion_preserves_curve(
        s in spline_strategy(),
        fresh in 1e-6f64..(1.0 - 1e-6),
        use_existing in any::<bool>(),
        pick in any::<prop::sample::Index>(),
        extra in params_strategy(),
    ) {
        let p = s.degree();
        let existing: Vec<f64> = interior_knots(&s)
            .into_iter()
            .filter(|&(_, m)| m < p)
            .map(|(v, _)| v)
            .collect();
        let u_bar = if use_existing && !existing.is_empty() {
            existing[pick.index(existing.len())]
        } else {
            fresh
        };
        let before = s.knots().iter().filter(|&&k| k == u_bar).count();
        let r = s.insert_knot(u_bar).unwrap();

        prop_assert_eq!(r.degree(), p);
        prop_assert_eq!(r.len(), s.len() + 1);
        prop_assert_eq!(r.knots().len(), s.knots().len() + 1);
        prop_assert!(r.knots().windows(2).all(|w| w[0] <= w[1]), "knots not sorted");
        prop_assert_eq!(r.knots().iter().filter(|&&k| k == u_bar).count(), before + 1);
        // The new knot vector is exactly the old one with ū merged in.
        let mut expected = s.knots().to_vec();
        expected.push(u_bar);
        expected.sort_by(f64::total_cmp);
        prop_assert_eq!(r.knots(), &expected[..]);
        // The result is itself a valid spline.
        let rebuilt = BSpline::new(p, r.knots().to_vec(), r.control_points().to_vec());
        prop_assert!(rebuilt.is_ok(), "{:?}", rebuilt);

        let mut us = sample_params(&s, &extra);
        us.extend_from_slice(r.knots());
        us.push(u_bar);
        for u in us {
            let a = derivs(&s, u);
            let b = derivs(&r, u);
            for k in 0..=4 {
                if k > p {
                    prop_assert_eq!(a[k], Point::zeros());
                    prop_assert_eq!(b[k], Point::zeros());
                } else {
                    let allowance = ROUNDOFF * cond(&s, u, k).max(cond(&r, u, k));
                    prop_assert!(
                        close_pt(&a[k], &b[k], 1e-9) || (a[k] - b[k]).norm() <= allowance,
                        "ū={u_bar}, u={u}, order {k}: {:?} vs {:?}", a[k], b[k]
                    );
                }
            }
        }
    }

    /// Repeated insertion at one value reaches multiplicity p, preserving the curve, and the
    /// next insertion is refused with KnotMultiplicityTooHigh.
    #[test]
    fn knot_insertion_up_to_multiplicity_p(
        s in spline_strategy(),
        u_bar in 0.01f64..0.99,
        extra in params_strategy(),
    ) {
        let p = s.degree();
        let start = s.knots().iter().filter(|&&k| k == u_bar).count();
        let mut r = s.clone();
        for m in start..p {
            r = r.insert_knot(u_bar).unwrap();
            prop_assert_eq!(r.knots().iter().filter(|&&k| k == u_bar).count(), m + 1);
        }
        prop_assert_eq!(r.len(), s.len() + p - start);
        for &u in &sample_params(&s, &extra) {
            let a = s.point(u).unwrap();
            let b = r.point(u).unwrap();
            prop_assert!(close_pt(&a, &b, 1e-9), "u={u}: {a:?} vs {b:?}");
        }
        // At multiplicity p the curve passes through a control point at ū (C0 joint).
        let at = r.point(u_bar).unwrap();
        prop_assert!(r.control_points().iter().any(|c| close_pt(c, &at, 1e-9)));
        let err = r.insert_knot(u_bar);
        prop_assert!(
            matches!(err, Err(SplineError::KnotMultiplicityTooHigh { value, degree, .. })
                if value == u_bar && degree == p),
            "{:?}", err
        );
    }

    /// `derivatives()` (A2.3) agrees with evaluating the k-times `derivative_curve()` for
    /// k = 1..=3, and derivatives above the degree are exactly zero.
    ///
    /// Only derivative curves whose interior knot multiplicities stay within their own degree
    /// are compared here; see the ignored `derivative_curve_*` regression tests below for the
    /// remaining (currently failing) cases.
    #[test]
    fn derivatives_match_derivative_curve(s in spline_strategy(), extra in params_strategy()) {
        let p = s.degree();
        let m = max_interior_multiplicity(&s);
        let k_max = 3.min(p.saturating_sub(m));
        let curves: Vec<BSpline> = (1..=k_max)
            .map(|k| nth_derivative_curve(&s, k).unwrap())
            .collect();
        for (j, d) in curves.iter().enumerate() {
            prop_assert_eq!(d.degree(), p - (j + 1));
            prop_assert_eq!(d.len(), s.len() - (j + 1));
        }
        for u in sample_params(&s, &extra) {
            let ders = derivs(&s, u);
            for (j, d) in curves.iter().enumerate() {
                let want = d.point(u).unwrap();
                prop_assert!(
                    close_pt(&ders[j + 1], &want, 1e-9),
                    "u={u}, order {}: derivatives() {:?} vs derivative_curve {:?}",
                    j + 1, ders[j + 1], want
                );
            }
            for (k, d) in ders.iter().enumerate().skip(p + 1) {
                prop_assert_eq!(*d, Point::zeros(), "order {} above degree {}", k, p);
            }
        }
        // The first derivative curve is always available and consistent (degree ≥ 2 or no
        // interior knots keeps it within the validator's multiplicity rule).
        if m < p {
            let d1 = s.derivative_curve().unwrap();
            let q0 = (s.control_points()[1] - s.control_points()[0])
                * (p as f64 / (s.knots()[p + 1] - s.knots()[1]));
            prop_assert!(close_pt(&d1.control_points()[0], &q0, 1e-12));
        }
    }

    /// Each derivative matches the central finite difference of the next-lower one, away
    /// from knots (where derivatives of order ≥ p − multiplicity + 1 may jump).
    #[test]
    fn derivatives_match_finite_differences(
        s in spline_strategy(),
        us in prop::collection::vec(0.0f64..=1.0, 48),
    ) {
        let h = 1e-6;
        let p = s.degree();
        let mut tested = 0;
        for u in us {
            if s.knots().iter().any(|&k| (k - u).abs() < 1e-4) {
                continue;
            }
            tested += 1;
            let c = derivs(&s, u);
            let lo = derivs(&s, u - h);
            let hi = derivs(&s, u + h);
            for k in 1..=5.min(p + 1) {
                let fd = (hi[k - 1] - lo[k - 1]) / (2.0 * h);
                // Round-off of the difference is ~ulps of the (k−1)-th derivative's terms / h.
                let roundoff = 100.0 * f64::EPSILON * cond(&s, u, k - 1) / h;
                prop_assert!(
                    (fd - c[k]).norm() <= 1e-4 * 1f64.max(fd.norm()).max(c[k].norm()) + roundoff,
                    "u={u}, order {k}: FD {fd:?} vs {:?}", c[k]
                );
            }
        }
        prop_assume!(tested > 0);
    }

    /// Relocation (3.27)–(3.29): moving Pᵢ by V adds V·B_{i,p}(u) to the curve, leaves it
    /// bit-identical outside the support [u_i, u_{i+p+1}) (local support, property 4), and
    /// changes it inside.
    #[test]
    fn relocation_is_local(
        s in spline_strategy(),
        pick in any::<prop::sample::Index>(),
        vx in -10.0f64..=10.0,
        vy in -10.0f64..=10.0,
        extra in params_strategy(),
    ) {
        let v = Point::new(vx, vy);
        prop_assume!(v.norm() > 1e-3);
        let i = pick.index(s.len());
        let n = s.len() - 1;
        let p = s.degree();
        let moved = s.relocated(i, v).unwrap();
        prop_assert_eq!(moved.control_points()[i], s.control_points()[i] + v);
        prop_assert_eq!(moved.knots(), s.knots());
        let (lo, hi) = s.support(i).unwrap();
        prop_assert_eq!(lo, s.knots()[i]);
        prop_assert_eq!(hi, s.knots()[i + p + 1]);

        let mut us = sample_params(&s, &extra);
        // Also probe a few points inside each span of the support.
        for (_, a, b) in s.spans() {
            if a >= lo && b <= hi {
                us.extend([0.25, 0.5, 0.75].map(|f| a + f * (b - a)));
            }
        }
        let mut changed_inside = false;
        for u in us {
            let before = s.point(u).unwrap();
            let after = moved.point(u).unwrap();
            // (3.29)
            let predicted = before + v * basis_i(&s, i, u);
            prop_assert!(
                close_pt(&after, &predicted, 1e-12),
                "u={u}: {after:?} vs p(u)+V·B_i(u) = {predicted:?}"
            );
            // At u = 1 only B_n is non-zero (the clamped end closes the last interval).
            let inside = (lo <= u && u < hi) || (u == 1.0 && i == n);
            if !inside {
                prop_assert!(after == before, "u={u} outside [{lo}, {hi}): {after:?} != {before:?}");
            } else if lo < u && u < hi && after != before {
                changed_inside = true;
            }
        }
        prop_assert!(changed_inside, "moving P_{i} by {v:?} changed nothing in ({lo}, {hi})");
    }

    /// Convex hull (property 3): for u in span [u_k, u_{k+1}) the point lies in the convex hull
    /// of P_{k−p}, …, P_k.
    #[test]
    fn convex_hull_property(s in spline_strategy(), fracs in prop::collection::vec(0.0f64..1.0, 8)) {
        let p = s.degree();
        let tol = 1e-9 * s.control_points().iter().fold(1f64, |m, c| m.max(c.amax()));
        let spans: Vec<_> = s.spans().collect();
        for (k, a, b) in spans {
            let hull = &s.control_points()[k - p..=k];
            let mut us: Vec<f64> = fracs.iter().map(|f| a + f * (b - a)).collect();
            us.push(a);
            if b == 1.0 {
                us.push(1.0);
            }
            for u in us {
                if u >= b && u < 1.0 {
                    continue; // rounding pushed it into the next span
                }
                prop_assert_eq!(s.find_span(u).unwrap(), k);
                let q = s.point(u).unwrap();
                prop_assert!(
                    in_convex_hull(hull, &q, tol),
                    "u={u} in span {k}: {q:?} outside hull of {hull:?}"
                );
            }
        }
    }

    /// A Greville straight line flown over T seconds has constant velocity (end−start)/T, zero
    /// acceleration and higher derivatives, and p(u) = start + u (end − start).
    #[test]
    fn straight_line_constant_speed(
        p in 1usize..=7,
        extra_count in 0usize..=14,
        start in (-10.0f64..=10.0, -10.0f64..=10.0),
        end in (-10.0f64..=10.0, -10.0f64..=10.0),
        duration in 0.1f64..100.0,
        extra in params_strategy(),
    ) {
        let (start, end) = (Point::new(start.0, start.1), Point::new(end.0, end.1));
        prop_assume!((end - start).norm() > 1e-3);
        let count = p + 1 + extra_count;
        let s = BSpline::straight_line(p, count, start, end).unwrap();
        prop_assert_eq!(s.len(), count);
        prop_assert_eq!(s.degree(), p);
        prop_assert_eq!(s.knots(), &uniform_clamped_knots(p, count)[..]);
        for i in 0..count {
            let xi = s.greville(i).unwrap();
            prop_assert!(close_pt(&s.control_points()[i], &(start + (end - start) * xi), 1e-12));
        }
        let traj = Trajectory::new(s.clone(), duration).unwrap();
        prop_assert_eq!(traj.duration(), duration);
        let length = (end - start).norm();
        let velocity = (end - start) / duration;
        let coord = 1f64.max(start.amax()).max(end.amax());
        for u in sample_params(&s, &extra) {
            let mut st = [Point::zeros(); 4];
            traj.state_at(u, &mut st).unwrap();
            prop_assert!(close_pt(&st[0], &(start + (end - start) * u), 1e-9), "u={u}: {:?}", st[0]);
            prop_assert!(close(st[1].norm(), length / duration, 1e-9), "u={u}: speed {}", st[1].norm());
            prop_assert!(close_pt(&st[1], &velocity, 1e-9));
            // Higher normalised derivatives are sums of O(coord · (p·count)^k) terms that cancel.
            let mut ders = [Point::zeros(); 4];
            s.derivatives(u, &mut ders).unwrap();
            for (k, d) in ders.iter().enumerate().skip(2) {
                let terms = coord * ((p * count) as f64).powi(k as i32);
                prop_assert!(d.norm() <= 1e-9 * terms, "u={u}: order {k} = {d:?}");
                prop_assert!(st[k].norm() <= 1e-9 * terms / duration.powi(k as i32));
            }
        }
    }

    /// `Trajectory::state_at` divides the k-th normalised derivative by Tᵏ.
    #[test]
    fn trajectory_scales_derivatives(
        s in spline_strategy(),
        duration in 0.05f64..50.0,
        extra in params_strategy(),
    ) {
        let traj = Trajectory::new(s.clone(), duration).unwrap();
        for u in sample_params(&s, &extra) {
            let mut st = [Point::zeros(); 5];
            traj.state_at(u, &mut st).unwrap();
            let d = derivs(&s, u);
            for k in 0..5 {
                let want = d[k] / duration.powi(k as i32);
                prop_assert!(close_pt(&st[k], &want, 1e-12), "u={u}, order {k}");
            }
        }
    }

    /// Basis functions are non-negative and sum to one, agree with the Cox–de Boor recursion
    /// and with row 0 of `basis_derivatives`; each derivative row sums to zero.
    #[test]
    fn basis_partition_of_unity(s in spline_strategy(), extra in params_strategy()) {
        let p = s.degree();
        let n = s.len() - 1;
        for u in sample_params(&s, &extra) {
            let mut b = [0.0; ORDER];
            let span = s.basis_functions(u, &mut b).unwrap();
            prop_assert_eq!(span, s.find_span(u).unwrap());
            prop_assert!(b[..=p].iter().all(|&x| x >= 0.0), "u={u}: {:?}", &b[..=p]);
            prop_assert!(b[p + 1..].iter().all(|&x| x == 0.0));
            let sum: f64 = b[..=p].iter().sum();
            prop_assert!((sum - 1.0).abs() <= 1e-12, "u={u}: sum {sum}");
            for (j, &bj) in b[..=p].iter().enumerate() {
                let i = span - p + j;
                let want = if u < 1.0 {
                    cox_de_boor(s.knots(), i, p, u)
                } else if i == n {
                    1.0
                } else {
                    0.0
                };
                prop_assert!((bj - want).abs() <= 1e-12, "u={u}, B_{i}: {bj} vs {want}");
            }
            let mut d = [[0.0; ORDER]; ORDER];
            let span2 = s.basis_derivatives(u, 5, &mut d).unwrap();
            prop_assert_eq!(span2, span);
            // The same values up to rounding (A2.2 takes the knot differences directly, A2.3
            // as the sum of its left and right differences).
            for j in 0..=p {
                prop_assert!((d[0][j] - b[j]).abs() <= 1e-14);
            }
            for (k, row) in d.iter().enumerate().take(6).skip(1) {
                let sum: f64 = row[..=p].iter().sum();
                let mag: f64 = row[..=p].iter().map(|x| x.abs()).sum();
                prop_assert!(sum.abs() <= 1e-10 * mag.max(1.0), "u={u}, order {k}: sum {sum}");
                if k > p {
                    prop_assert!(row.iter().all(|&x| x == 0.0));
                }
            }
        }
    }

    /// Arbitrary (mostly invalid) inputs never panic: construction either fails or yields a
    /// spline that evaluates anywhere in [0, 1], and any f64 parameter is accepted or refused.
    #[test]
    fn garbage_inputs_do_not_panic(
        degree in 0usize..=12,
        knots in prop::collection::vec(
            prop_oneof![Just(0.0), Just(1.0), -1.0f64..2.0, Just(f64::NAN), Just(f64::INFINITY)],
            0..30,
        ),
        cps in prop::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 0..20),
        u in prop::num::f64::ANY,
        v in 0.0f64..=1.0,
    ) {
        let cps: Vec<Point> = cps.into_iter().map(|(x, y)| Point::new(x, y)).collect();
        let _ = BSpline::clamped_uniform(degree, cps.clone());
        if let Ok(s) = BSpline::new(degree, knots, cps) {
            let _ = s.point(u);
            let _ = s.insert_knot(u);
            prop_assert!(s.point(v).is_ok());
            let mut out = [Point::zeros(); 12];
            prop_assert!(s.derivatives(v, &mut out).is_ok());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Deterministic tests
// ---------------------------------------------------------------------------------------------

fn sample_spline() -> BSpline {
    // Degree 3, 7 control points, non-uniform knots with a double knot at 0.6.
    let knots = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.6, 0.6, 1.0, 1.0, 1.0, 1.0];
    let cps = vec![
        Point::new(0.0, 0.0),
        Point::new(1.0, 2.0),
        Point::new(3.0, 3.0),
        Point::new(4.0, -1.0),
        Point::new(6.0, 0.5),
        Point::new(7.0, 2.0),
        Point::new(9.0, 1.0),
    ];
    BSpline::new(3, knots, cps).unwrap()
}

#[test]
fn hull_helper_sanity() {
    let square = [
        Point::new(0.0, 0.0),
        Point::new(1.0, 0.0),
        Point::new(1.0, 1.0),
        Point::new(0.0, 1.0),
        Point::new(0.5, 0.5),
    ];
    assert!(in_convex_hull(&square, &Point::new(0.3, 0.7), 1e-9));
    assert!(in_convex_hull(&square, &Point::new(1.0, 0.5), 1e-9));
    assert!(!in_convex_hull(&square, &Point::new(1.0 + 1e-6, 0.5), 1e-9));
    assert!(!in_convex_hull(&square, &Point::new(-0.1, -0.1), 1e-9));
    let line = [
        Point::new(0.0, 0.0),
        Point::new(1.0, 1.0),
        Point::new(2.0, 2.0),
    ];
    assert!(in_convex_hull(&line, &Point::new(1.5, 1.5), 1e-9));
    assert!(!in_convex_hull(&line, &Point::new(1.5, 1.6), 1e-9));
    assert!(!in_convex_hull(&line, &Point::new(2.1, 2.1), 1e-9));
    let single = [Point::new(1.0, 1.0); 3];
    assert!(in_convex_hull(&single, &Point::new(1.0, 1.0), 1e-9));
    assert!(!in_convex_hull(&single, &Point::new(1.0, 1.1), 1e-9));
}

#[test]
fn uniform_knots_and_greville() {
    assert_eq!(
        uniform_clamped_knots(2, 5),
        vec![0.0, 0.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0, 1.0]
    );
    assert_eq!(
        uniform_clamped_knots(3, 4),
        vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    );
    assert!(uniform_clamped_knots(3, 3).is_empty());
    let s = BSpline::clamped_uniform(2, vec![Point::zeros(); 5]).unwrap();
    assert_eq!(s.greville(0).unwrap(), 0.0);
    assert!((s.greville(2).unwrap() - 0.5).abs() < 1e-15);
    assert_eq!(s.greville(4).unwrap(), 1.0);
    assert!(!s.is_empty());
}

#[test]
fn insertion_at_existing_knot() {
    let s = sample_spline();
    // 0.6 has multiplicity 2 < 3: one more insertion is allowed.
    let r = s.insert_knot(0.6).unwrap();
    assert_eq!(r.len(), 8);
    assert_eq!(r.knots().iter().filter(|&&k| k == 0.6).count(), 3);
    for j in 0..=100 {
        let u = j as f64 / 100.0;
        assert!(close_pt(&s.point(u).unwrap(), &r.point(u).unwrap(), 1e-12));
    }
    // Multiplicity 3 = p: a fourth copy is refused, and so is a second copy at degree 1.
    assert!(matches!(
        r.insert_knot(0.6),
        Err(SplineError::KnotMultiplicityTooHigh {
            value: 0.6,
            degree: 3,
            ..
        })
    ));
    let lin = BSpline::clamped_uniform(
        1,
        vec![Point::zeros(), Point::new(1.0, 0.0), Point::new(1.0, 1.0)],
    )
    .unwrap();
    assert!(matches!(
        lin.insert_knot(0.5),
        Err(SplineError::KnotMultiplicityTooHigh { degree: 1, .. })
    ));
    assert_eq!(lin.insert_knot(0.25).unwrap().len(), 4);
}

#[test]
fn insertion_outside_interior_is_refused() {
    let s = sample_spline();
    for u in [
        0.0,
        1.0,
        -0.5,
        1.5,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
    ] {
        assert!(
            matches!(
                s.insert_knot(u),
                Err(SplineError::InsertionOutsideInterior { .. })
            ),
            "u = {u}: {:?}",
            s.insert_knot(u)
        );
    }
}

#[test]
fn construction_errors() {
    let pts = |n: usize| {
        (0..n)
            .map(|i| Point::new(i as f64, 0.0))
            .collect::<Vec<_>>()
    };
    let k3_5 = vec![0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0];
    assert!(BSpline::new(3, k3_5.clone(), pts(5)).is_ok());

    // Degree.
    assert_eq!(
        BSpline::new(0, vec![0.0, 0.5, 1.0], pts(2)),
        Err(SplineError::UnsupportedDegree { degree: 0 })
    );
    assert_eq!(
        BSpline::new(
            MAX_DEGREE + 1,
            uniform_clamped_knots(MAX_DEGREE + 1, 12),
            pts(12)
        ),
        Err(SplineError::UnsupportedDegree {
            degree: MAX_DEGREE + 1
        })
    );
    assert_eq!(
        BSpline::clamped_uniform(0, pts(3)),
        Err(SplineError::UnsupportedDegree { degree: 0 })
    );
    assert_eq!(
        BSpline::clamped_uniform(1000, pts(3)),
        Err(SplineError::UnsupportedDegree { degree: 1000 })
    );
    assert!(BSpline::clamped_uniform(MAX_DEGREE, pts(MAX_DEGREE + 1)).is_ok());

    // Too few control points.
    assert_eq!(
        BSpline::new(3, vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0], pts(3)),
        Err(SplineError::TooFewControlPoints {
            degree: 3,
            count: 3
        })
    );
    assert_eq!(
        BSpline::clamped_uniform(3, pts(3)),
        Err(SplineError::TooFewControlPoints {
            degree: 3,
            count: 3
        })
    );
    assert!(matches!(
        BSpline::new(2, vec![], vec![]),
        Err(SplineError::TooFewControlPoints { count: 0, .. })
    ));

    // Knot count.
    assert_eq!(
        BSpline::new(3, k3_5.clone(), pts(4)),
        Err(SplineError::KnotCountMismatch {
            expected: 8,
            got: 9
        })
    );
    assert_eq!(
        BSpline::new(3, k3_5[..8].to_vec(), pts(5)),
        Err(SplineError::KnotCountMismatch {
            expected: 9,
            got: 8
        })
    );

    // Non-monotone.
    assert_eq!(
        BSpline::new(2, vec![0.0, 0.0, 0.0, 0.6, 0.4, 1.0, 1.0, 1.0], pts(5)),
        Err(SplineError::NonMonotoneKnots {
            index: 4,
            value: 0.4
        })
    );

    // Not clamped.
    for knots in [
        vec![0.0, 0.0, 0.1, 0.5, 1.0, 1.0, 1.0],
        vec![0.0, 0.0, 0.0, 0.5, 0.9, 1.0, 1.0],
        vec![0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0],
        vec![-1.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0],
        vec![0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 2.0],
    ] {
        assert_eq!(
            BSpline::new(2, knots.clone(), pts(4)),
            Err(SplineError::NotClamped),
            "{knots:?}"
        );
    }

    // Interior multiplicity above p.
    assert_eq!(
        BSpline::new(2, vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0], pts(6)),
        Err(SplineError::KnotMultiplicityTooHigh {
            value: 0.5,
            multiplicity: 3,
            degree: 2
        })
    );
    assert!(BSpline::new(2, vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0], pts(5)).is_ok());

    // Non-finite knots and control points.
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut k = k3_5.clone();
        k[4] = bad;
        assert!(matches!(
            BSpline::new(3, k, pts(5)),
            Err(SplineError::NonFinite { .. })
        ));
        let mut k = k3_5.clone();
        k[8] = bad;
        assert!(matches!(
            BSpline::new(3, k, pts(5)),
            Err(SplineError::NonFinite { .. })
        ));
        let mut p = pts(5);
        p[2].y = bad;
        assert!(matches!(
            BSpline::new(3, k3_5.clone(), p.clone()),
            Err(SplineError::NonFinite { .. })
        ));
        assert!(matches!(
            BSpline::clamped_uniform(3, p),
            Err(SplineError::NonFinite { .. })
        ));
    }
}

#[test]
fn evaluation_parameter_errors() {
    let s = sample_spline();
    for u in [
        -1e-12,
        1.0 + 1e-12,
        -1.0,
        2.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        let out_of_range = |r: &Result<_, SplineError>| matches!(r, Err(SplineError::ParameterOutOfRange { u: got }) if got.to_bits() == u.to_bits());
        assert!(out_of_range(&s.point(u).map(|_| ())), "point({u})");
        let mut out = [Point::zeros(); 4];
        assert!(
            out_of_range(&s.derivatives(u, &mut out)),
            "derivatives({u})"
        );
        let mut empty: [Point; 0] = [];
        assert!(
            out_of_range(&s.derivatives(u, &mut empty)),
            "derivatives({u}, [])"
        );
        assert!(out_of_range(&s.find_span(u).map(|_| ())), "find_span({u})");
        let mut b = [0.0; ORDER];
        assert!(out_of_range(&s.basis_functions(u, &mut b).map(|_| ())));
        let mut d = [[0.0; ORDER]; ORDER];
        assert!(out_of_range(&s.basis_derivatives(u, 3, &mut d).map(|_| ())));
        let traj = Trajectory::new(s.clone(), 2.0).unwrap();
        assert!(out_of_range(&traj.state_at(u, &mut out)));
    }
    // The closed ends are accepted.
    assert!(s.point(0.0).is_ok() && s.point(1.0).is_ok() && s.point(-0.0).is_ok());
    // Asking for more derivatives than MAX_DEGREE+1 zero-fills the rest.
    let mut many = [Point::new(1.0, 1.0); ORDER + 3];
    s.derivatives(0.3, &mut many).unwrap();
    assert!(many[4..].iter().all(|d| *d == Point::zeros()));
}

#[test]
fn index_and_vector_errors() {
    let s = sample_spline();
    let n = s.len();
    let err = Some(SplineError::IndexOutOfRange { index: n, count: n });
    assert_eq!(s.relocated(n, Point::new(1.0, 0.0)).err(), err);
    assert_eq!(s.support(n).err(), err);
    assert_eq!(s.greville(n).err(), err);
    assert_eq!(
        s.support(usize::MAX),
        Err(SplineError::IndexOutOfRange {
            index: usize::MAX,
            count: n
        })
    );
    assert!(s.support(n - 1).is_ok() && s.greville(n - 1).is_ok());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(
            s.relocated(2, Point::new(bad, 0.0)),
            Err(SplineError::NonFinite { .. })
        ));
        assert!(matches!(
            s.relocated(2, Point::new(0.0, bad)),
            Err(SplineError::NonFinite { .. })
        ));
    }
    // A zero relocation is a no-op.
    assert_eq!(s.relocated(2, Point::zeros()).unwrap(), s);
}

#[test]
fn trajectory_duration_errors() {
    let s = sample_spline();
    for d in [0.0, -0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(
            matches!(
                Trajectory::new(s.clone(), d),
                Err(SplineError::InvalidDuration { duration }) if duration.to_bits() == d.to_bits()
            ),
            "duration {d}"
        );
    }
    assert!(Trajectory::new(s, 1e-3).is_ok());
}

#[test]
fn straight_line_errors() {
    let a = Point::new(1.0, 2.0);
    let b = Point::new(4.0, -2.0);
    assert_eq!(
        BSpline::straight_line(3, 6, a, a),
        Err(SplineError::DegenerateLine)
    );
    assert_eq!(
        BSpline::straight_line(0, 6, a, b),
        Err(SplineError::UnsupportedDegree { degree: 0 })
    );
    assert_eq!(
        BSpline::straight_line(MAX_DEGREE + 1, 20, a, b),
        Err(SplineError::UnsupportedDegree {
            degree: MAX_DEGREE + 1
        })
    );
    assert!(matches!(
        BSpline::straight_line(3, 0, a, b),
        Err(SplineError::TooFewControlPoints { .. })
    ));
    for bad in [f64::NAN, f64::INFINITY] {
        assert!(matches!(
            BSpline::straight_line(3, 6, Point::new(bad, 0.0), b),
            Err(SplineError::NonFinite { .. })
        ));
        assert!(matches!(
            BSpline::straight_line(3, 6, a, Point::new(0.0, bad)),
            Err(SplineError::NonFinite { .. })
        ));
    }
    // Length 5 over 2 s: speed 2.5 m/s.
    let traj = Trajectory::new(BSpline::straight_line(5, 9, a, b).unwrap(), 2.0).unwrap();
    let mut st = [Point::zeros(); 3];
    traj.state_at(0.37, &mut st).unwrap();
    assert!((st[1].norm() - 2.5).abs() < 1e-12);
    assert!(st[2].norm() < 1e-9);
}

// ---------------------------------------------------------------------------------------------
// Regression tests for bugs found by this suite and fixed in bspline/mod.rs.
// ---------------------------------------------------------------------------------------------

/// `straight_line` with 0 < count < degree + 1 should report TooFewControlPoints, but
/// `uniform_clamped_knots` returns an empty vector and `greville_of` indexes into it.
#[test]
fn straight_line_too_few_points_is_an_error() {
    let a = Point::new(0.0, 0.0);
    let b = Point::new(1.0, 0.0);
    let r = std::panic::catch_unwind(|| BSpline::straight_line(3, 2, a, b));
    assert!(
        matches!(
            r,
            Ok(Err(SplineError::TooFewControlPoints {
                degree: 3,
                count: 2
            }))
        ),
        "straight_line(3, 2, ..) panicked or returned {r:?}"
    );
}

/// The derivative of a degree-1 spline with interior knots is a degree-0 spline whose interior
/// knots have multiplicity 1 = its degree + 1 (a legitimate piecewise-constant function, as the
/// `derivative_curve` doc promises), but `derivative_curve` refuses it with
/// KnotMultiplicityTooHigh.
#[test]
fn derivative_curve_of_degree_one() {
    let lin = BSpline::clamped_uniform(
        1,
        vec![
            Point::new(0.0, 0.0),
            Point::new(1.0, 0.0),
            Point::new(1.0, 2.0),
        ],
    )
    .unwrap();
    let d = lin.derivative_curve();
    assert!(d.is_ok(), "degree-1 derivative_curve: {d:?}");
    let d = d.unwrap();
    assert_eq!(d.point(0.25).unwrap(), Point::new(2.0, 0.0));
    assert_eq!(d.point(0.75).unwrap(), Point::new(0.0, 4.0));
}

/// Same root cause for any degree-p spline with an interior knot of multiplicity p (a C⁰
/// joint, accepted by `BSpline::new`): its derivative has that knot with multiplicity
/// (p − 1) + 1 and `derivative_curve` refuses it.
#[test]
fn derivative_curve_of_c0_joint() {
    let s = sample_spline().insert_knot(0.6).unwrap(); // multiplicity 3 = p
    let d = s.derivative_curve();
    assert!(
        d.is_ok(),
        "derivative_curve with a multiplicity-p knot: {d:?}"
    );
    let d = d.unwrap();
    let mut out = [Point::zeros(); 2];
    for u in [0.1, 0.5, 0.6, 0.8] {
        s.derivatives(u, &mut out).unwrap();
        assert!(close_pt(&d.point(u).unwrap(), &out[1], 1e-12));
    }
}

/// `derivative_curve` on a degree-0 spline (the derivative of a degree-1 one) computes `p - 1`
/// with p = 0: an overflow panic in debug builds and a slice-index panic in release builds,
/// instead of returning an error or a zero curve.
#[test]
fn derivative_curve_of_degree_zero_does_not_panic() {
    let lin = BSpline::straight_line(1, 2, Point::zeros(), Point::new(1.0, 1.0)).unwrap();
    let d = lin.derivative_curve().unwrap();
    assert_eq!(d.degree(), 0);
    let r = std::panic::catch_unwind(|| d.derivative_curve());
    assert!(
        r.is_ok(),
        "derivative_curve() of a degree-0 spline panicked"
    );
}

/// `BSpline::new` counts interior multiplicities only inside the interior slice, so a knot
/// vector whose end value repeats p+2 times (an "interior" knot equal to 0 or 1) is accepted.
/// P₀ (or Pₙ) then has an identically zero basis function and the clamped-end interpolation
/// p(0) = P₀ (p(1) = Pₙ) fails.
#[test]
fn end_knot_multiplicity_above_p_plus_one_is_rejected() {
    let pts = vec![
        Point::new(0.0, 0.0),
        Point::new(1.0, 1.0),
        Point::new(2.0, 0.0),
        Point::new(3.0, 1.0),
    ];
    for knots in [
        vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
        vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
    ] {
        let r = BSpline::new(2, knots.clone(), pts.clone());
        if let Ok(s) = &r {
            eprintln!(
                "{knots:?}: p(0) = {:?} (P0 = {:?}), p(1) = {:?} (P3 = {:?})",
                s.point(0.0).unwrap(),
                pts[0],
                s.point(1.0).unwrap(),
                pts[3]
            );
        }
        assert!(r.is_err(), "{knots:?} accepted");
    }
}

/// The per-span polynomials (Taylor expansion at the span start, `span_polynomial`) give the same
/// curve derivatives (`span_curve`) and basis function derivatives (one lane per basis function)
/// as A2.3, everywhere on every span.
#[test]
fn span_polynomials_equal_a2_3() {
    use knotfly_envs::bspline::taylor_derivatives;
    type Lanes = nalgebra::SVector<f64, { MAX_DEGREE + 1 }>;
    let points: Vec<Point> = (0..11)
        .map(|i| Point::new(i as f64, ((i * 7) % 5) as f64 - 2.0))
        .collect();
    let spline = BSpline::clamped_uniform(6, points)
        .unwrap()
        .insert_knot(0.437)
        .unwrap();
    let p = spline.degree();
    for (k, a, b) in spline.spans() {
        let curve = spline.span_curve(k).unwrap();
        let mut unit = [Lanes::zeros(); MAX_DEGREE + 1];
        for (j, lanes) in unit.iter_mut().enumerate().take(p + 1) {
            lanes[j] = 1.0;
        }
        let basis = spline.span_polynomial(p, k, unit).unwrap();
        for s in 0..=10 {
            let u = a + (b - a) * s as f64 / 10.0;
            let mut want = [Point::zeros(); 4];
            spline.derivatives(u.min(1.0), &mut want).unwrap();
            for (order, (d, w)) in curve.derivatives(u).iter().zip(&want).enumerate() {
                let tol = 1e-9 * (1.0 + w.norm());
                assert!(
                    (d - w).norm() < tol,
                    "span_curve: span {k}, u {u}, order {order}: {d} vs {w}"
                );
            }
            let mut ders = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
            if u < b {
                spline.basis_derivatives(u, 3, &mut ders).unwrap();
                let got = taylor_derivatives(&basis, u - a);
                for j in 0..=p {
                    for (order, (g, row)) in got.iter().zip(&ders).enumerate() {
                        let w = row[j];
                        assert!(
                            (g[j] - w).abs() < 1e-9 * (1.0 + w.abs()),
                            "{k} {u} {j} {order}"
                        );
                    }
                }
            }
        }
    }
    // Not a non-empty span: the clamped start's empty spans, and past the end.
    assert!(spline.span_curve(0).is_err() && spline.span_curve(spline.len()).is_err());
}

/// The span-caching evaluator agrees with A2.3 at arbitrary parameters in any order.
#[test]
fn spline_evaluator_equals_a2_3() {
    let points: Vec<Point> = (0..9)
        .map(|i| Point::new(i as f64 * 1.5, ((i * 3) % 4) as f64))
        .collect();
    let spline = BSpline::clamped_uniform(5, points).unwrap();
    let mut evaluator = knotfly_envs::bspline::SplineEvaluator::new(&spline);
    for k in 0..=200 {
        let u = ((k * 37) % 201) as f64 / 200.0;
        let mut want = [Point::zeros(); 4];
        spline.derivatives(u, &mut want).unwrap();
        let got = evaluator.derivatives(u).unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g - w).norm() < 1e-9 * (1.0 + w.norm()),
                "u {u}: {g} vs {w}"
            );
        }
        assert!((evaluator.point(u).unwrap() - want[0]).norm() < 1e-9);
    }
    assert!(evaluator.point(1.5).is_err() && evaluator.point(f64::NAN).is_err());
}

/// A basis function's derivatives as combinations of the lower-degree B-splines, made
/// polynomials on each span, equal A2.3's, on every span, for every basis function and order.
#[test]
fn basis_derivatives_from_lower_degree_equal_a2_3() {
    let points: Vec<Point> = (0..10)
        .map(|i| Point::new(i as f64, ((i * 5) % 3) as f64))
        .collect();
    let spline = BSpline::clamped_uniform(6, points)
        .unwrap()
        .insert_knot(0.61)
        .unwrap()
        .insert_knot(0.61)
        .unwrap();
    let p = spline.degree();
    for order in 0..=3 {
        let q = p - order;
        for i in 0..spline.len() {
            let unit: Vec<f64> = (0..spline.len()).map(|j| f64::from(j == i)).collect();
            // weights[j] is the weight of B_{order+j, q}.
            let weights = spline.derivative_coefficients(order, 0, &unit).unwrap();
            assert_eq!(weights.len(), spline.len() - order);
            for (k, a, b) in spline.spans() {
                let mut combination = [0.0; MAX_DEGREE + 1];
                for (r, c) in combination.iter_mut().enumerate().take(q + 1) {
                    *c = weights[k - q + r - order];
                }
                let poly = spline.span_polynomial(q, k, combination).unwrap();
                for s in 0..7 {
                    let u = a + (b - a) * s as f64 / 7.0;
                    let mut ders = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
                    spline.basis_derivatives(u, order, &mut ders).unwrap();
                    let want = if i + p >= k && i <= k {
                        ders[order][i + p - k]
                    } else {
                        0.0
                    };
                    let got = poly[..=q]
                        .iter()
                        .rev()
                        .fold(0.0, |acc, c| acc * (u - a) + c);
                    assert!(
                        (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                        "B_{i} order {order}, span {k}, u {u}: {got} vs {want}"
                    );
                }
            }
        }
    }
    assert!(spline.derivative_coefficients(p + 1, 0, &[0.0]).is_err());
    assert!(
        spline
            .derivative_coefficients(1, 1, &vec![0.0; spline.len()])
            .is_err()
    );
    assert!(
        spline
            .span_polynomial(p + 1, p, [0.0; MAX_DEGREE + 1])
            .is_err()
    );
    assert!(spline.span_polynomial(p, 0, [0.0; MAX_DEGREE + 1]).is_err());
}

/// The lower-degree basis functions at several parameters of a span, weighted by
/// `derivative_coefficients`, give A2.3's derivatives of every basis function, and each degree's
/// functions sum to one (the partition of unity).
#[test]
fn lower_basis_functions_weighted_by_derivative_coefficients_equal_a2_3() {
    let points: Vec<Point> = (0..10)
        .map(|i| Point::new(i as f64, ((i * 5) % 3) as f64))
        .collect();
    let spline = BSpline::clamped_uniform(6, points)
        .unwrap()
        .insert_knot(0.37)
        .unwrap();
    let p = spline.degree();
    for (k, a, b) in spline.spans() {
        let us: [f64; 4] = std::array::from_fn(|s| a + (b - a) * (0.1 + 0.25 * s as f64));
        for order in 0..=3 {
            let q = p - order;
            let bases = spline.lower_basis_functions(q, k, &us).unwrap();
            for basis in &bases {
                let sum: f64 = basis[..=q].iter().sum();
                assert!((sum - 1.0).abs() < 1e-12, "degree {q}, span {k}: sum {sum}");
            }
            for i in 0..spline.len() {
                let unit: Vec<f64> = (0..spline.len()).map(|j| f64::from(j == i)).collect();
                let weights = spline.derivative_coefficients(order, 0, &unit).unwrap();
                for (u, basis) in us.iter().zip(&bases) {
                    // weights[j] weighs B_{order+j, q}; basis[r] is B_{k−q+r, q}.
                    let got: f64 = (0..=q).map(|r| weights[k - q + r - order] * basis[r]).sum();
                    let mut ders = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
                    spline.basis_derivatives(*u, order, &mut ders).unwrap();
                    let want = if i + p >= k && i <= k {
                        ders[order][i + p - k]
                    } else {
                        0.0
                    };
                    assert!(
                        (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                        "B_{i} order {order}, span {k}, u {u}: {got} vs {want}"
                    );
                }
            }
        }
    }
    assert!(spline.lower_basis_functions(p + 1, p, &[0.5]).is_err());
    assert!(spline.lower_basis_functions(p, 0, &[0.0]).is_err());
}
