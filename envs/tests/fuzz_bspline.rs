//! Fuzzing B-spline construction and knot insertion (docs/cli.md, "Fuzzing"). Random degrees
//! (valid and not), control points (in 15% of cases one coordinate NaN, ±∞, huge or
//! subnormal), knot vectors (mostly clamped with random interior knots of random multiplicity and tiny gaps, then often
//! corrupted), parsed through [`BSpline::new`], [`BSpline::clamped_uniform`] and serde; then up
//! to four insertions at random parameters — interior, at existing knots and one ulp beside
//! them, 0, 1, outside [0, 1], NaN, ±∞. Nothing may panic; a refused insertion gets the right
//! error; a successful one yields a valid spline with one more control point whose curve equals
//! the original to 1e-9 (relative to the control points' magnitude) at random parameters and at
//! every knot.
//!
//! `cargo test --release -p knotfly-envs --test fuzz_bspline` runs 256 cases;
//! `PROPTEST_CASES=10000 cargo test --release -p knotfly-envs --test fuzz_bspline` is the
//! long run (docs/cli.md, "Bad input").

use knotfly_envs::bspline::{BSpline, MAX_DEGREE, MIN_KNOT_GAP, Point, SplineError, Trajectory};
use proptest::prelude::*;

/// A coordinate that replaces an ordinary one: huge, tiny or non-finite.
fn poison() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        Just(-1e300),
        Just(f64::MAX),
        Just(5e-324),
    ]
}

/// A clamped knot vector for `count` control points of degree p with random interior knots
/// (random multiplicity up to p+1, some just above the previous one or above 0 by a tiny gap).
fn clamped_knots(p: usize, count: usize, raw: &[(f64, usize, Option<f64>)]) -> Vec<f64> {
    let interior = count.saturating_sub(p + 1);
    let mut values: Vec<f64> = Vec::with_capacity(interior);
    let mut k = 0;
    while values.len() < interior {
        let (u, mult, tiny) = raw[k % raw.len()];
        k += 1;
        let u = match tiny {
            // Just above the previous knot (or above 0).
            Some(gap) => (values.last().copied().unwrap_or(0.0) + gap).min(0.5),
            None => u,
        };
        for _ in 0..mult.min(interior - values.len()) {
            values.push(u);
        }
    }
    values.sort_by(f64::total_cmp);
    let mut knots = vec![0.0; p + 1];
    knots.extend(values);
    knots.extend(std::iter::repeat_n(1.0, p + 1));
    knots
}

/// Damage done to a knot vector (or none).
#[derive(Debug, Clone)]
enum Damage {
    None,
    Set(prop::sample::Index, f64),
    Swap(prop::sample::Index, prop::sample::Index),
    Drop(prop::sample::Index),
    Push(f64),
}

fn damage() -> impl Strategy<Value = Damage> {
    let value = prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-0.0),
        Just(0.0),
        Just(1.0),
        -1.0f64..2.0
    ];
    prop_oneof![
        6 => Just(Damage::None),
        1 => (any::<prop::sample::Index>(), value.clone()).prop_map(|(i, v)| Damage::Set(i, v)),
        1 => (any::<prop::sample::Index>(), any::<prop::sample::Index>())
            .prop_map(|(i, j)| Damage::Swap(i, j)),
        1 => any::<prop::sample::Index>().prop_map(Damage::Drop),
        1 => value.prop_map(Damage::Push),
    ]
}

fn apply(damage: &Damage, knots: &mut Vec<f64>) {
    if knots.is_empty() {
        return;
    }
    match damage {
        Damage::None => {}
        Damage::Set(i, v) => {
            let i = i.index(knots.len());
            knots[i] = *v;
        }
        Damage::Swap(i, j) => {
            let (i, j) = (i.index(knots.len()), j.index(knots.len()));
            knots.swap(i, j);
        }
        Damage::Drop(i) => {
            knots.remove(i.index(knots.len()));
        }
        Damage::Push(v) => knots.push(*v),
    }
}

/// Where to insert a knot.
#[derive(Debug, Clone)]
enum At {
    Value(f64),
    /// An existing knot, or one ulp below (-1) or above (+1) it.
    Knot(prop::sample::Index, i8),
}

fn insertion() -> impl Strategy<Value = At> {
    prop_oneof![
        6 => (0.0f64..1.0).prop_map(At::Value),
        4 => (any::<prop::sample::Index>(), -1i8..=1).prop_map(|(i, d)| At::Knot(i, d)),
        1 => prop_oneof![
            Just(0.0),
            Just(-0.0),
            Just(1.0),
            Just(5e-324),
            Just(1.0 - f64::EPSILON / 2.0),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            -10.0f64..0.0,
            1.0f64..10.0,
        ]
        .prop_map(At::Value),
    ]
}

fn resolve(at: &At, s: &BSpline) -> f64 {
    match at {
        At::Value(u) => *u,
        At::Knot(i, d) => {
            let k = s.knots()[i.index(s.knots().len())];
            match d {
                -1 => k.next_down(),
                1 => k.next_up(),
                _ => k,
            }
        }
    }
}

fn scale(s: &BSpline) -> f64 {
    s.control_points()
        .iter()
        .flat_map(|p| p.iter().map(|c| c.abs()))
        .fold(1.0, f64::max)
}

/// Checks one insertion into `s` at `u`; returns the new spline if it succeeded.
fn check_insertion(s: &BSpline, u: f64, params: &[f64]) -> Result<Option<BSpline>, TestCaseError> {
    let p = s.degree();
    match s.insert_knot(u) {
        Err(SplineError::InsertionOutsideInterior { u: got }) => {
            prop_assert!(!(u > 0.0 && u < 1.0), "interior ū = {u} refused");
            prop_assert!(got.to_bits() == u.to_bits());
            Ok(None)
        }
        Err(SplineError::KnotMultiplicityTooHigh {
            value,
            multiplicity,
            degree,
        }) => {
            let existing = s.knots().iter().filter(|&&k| k == u).count();
            prop_assert_eq!(value, u);
            prop_assert_eq!(degree, p);
            prop_assert_eq!(multiplicity, existing + 1);
            prop_assert!(
                existing + 1 > p,
                "ū = {u} of multiplicity {existing} refused"
            );
            Ok(None)
        }
        Err(SplineError::KnotsTooClose { index, gap }) => {
            let near = s
                .knots()
                .iter()
                .any(|&k| k != u && (k - u).abs() < MIN_KNOT_GAP);
            prop_assert!(
                near,
                "ū = {u}: KnotsTooClose ({index}, {gap:e}), no knot that close"
            );
            prop_assert!(gap > 0.0 && gap < MIN_KNOT_GAP);
            Ok(None)
        }
        Err(other) => Err(TestCaseError::fail(format!(
            "ū = {u}: unexpected {other:?}"
        ))),
        Ok(r) => {
            prop_assert!(u > 0.0 && u < 1.0, "ū = {u} accepted");
            prop_assert_eq!(r.degree(), p);
            prop_assert_eq!(r.len(), s.len() + 1);
            prop_assert_eq!(r.knots().len(), s.knots().len() + 1);
            let rebuilt = BSpline::new(p, r.knots().to_vec(), r.control_points().to_vec());
            prop_assert!(rebuilt.is_ok(), "ū = {u}: result invalid: {:?}", rebuilt);
            let tol = 1e-9 * scale(s);
            for &v in params.iter().chain(r.knots()) {
                let (a, b) = (s.point(v), r.point(v));
                prop_assert!(a.is_ok() && b.is_ok(), "u = {v}: {a:?} {b:?}");
                let (a, b) = (a.unwrap_or_default(), b.unwrap_or_default());
                prop_assert!(
                    (a - b).amax() <= tol,
                    "ū = {u}, u = {v}: {a:?} vs {b:?} (tolerance {tol})"
                );
            }
            Ok(Some(r))
        }
    }
}

proptest! {
    #[test]
    fn construction_and_knot_insertion_never_panic_and_preserve_the_curve(
        degree in prop_oneof![10 => 1usize..=5, 1 => 0usize..=(MAX_DEGREE + 2)],
        extra_points in 0usize..12,
        short_by in prop_oneof![9 => Just(0usize), 1 => 1usize..4],
        points in prop::collection::vec((-100.0f64..100.0, -100.0f64..100.0), 16 + MAX_DEGREE + 2),
        poisoned in prop::option::weighted(0.15, (any::<prop::sample::Index>(), any::<bool>(), poison())),
        raw_knots in prop::collection::vec(
            (
                1e-9f64..(1.0 - 1e-9),
                prop_oneof![4 => Just(1usize), 1 => 2usize..=6],
                prop_oneof![
                    20 => Just(None),
                    1 => Just(Some(1e-12)),
                    1 => Just(Some(1e-300)),
                    1 => Just(Some(1e-310)),
                    1 => Just(Some(5e-324)),
                ],
            ),
            1..16,
        ),
        damage in damage(),
        insertions in prop::collection::vec(insertion(), 1..=4),
        params in prop::collection::vec(0.0f64..=1.0, 8),
        duration in prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), 0.1f64..100.0],
    ) {
        let count = (degree + 1 + extra_points).saturating_sub(short_by);
        let mut cps: Vec<Point> = points[..count].iter().map(|&(x, y)| Point::new(x, y)).collect();
        if let (Some((i, x, value)), false) = (&poisoned, cps.is_empty()) {
            let i = i.index(cps.len());
            cps[i][usize::from(!*x)] = *value;
        }
        let finite = cps.iter().all(|p| p.iter().all(|c| c.is_finite()));
        let mut knots = clamped_knots(degree, count, &raw_knots);
        apply(&damage, &mut knots);

        // Three ways in: new, clamped_uniform, serde. They must agree where they overlap.
        let uniform = BSpline::clamped_uniform(degree, cps.clone());
        let valid_degree = (1..=MAX_DEGREE).contains(&degree);
        prop_assert_eq!(
            uniform.is_ok(),
            valid_degree && count > degree && finite,
            "clamped_uniform: {:?}", uniform
        );
        let built = BSpline::new(degree, knots.clone(), cps.clone());
        if !finite {
            prop_assert!(built.is_err(), "non-finite control points accepted");
        }
        let json = serde_json::json!({"degree": degree, "knots": knots, "control_points": cps});
        let parsed = serde_json::from_value::<BSpline>(json);
        if let Ok(s) = &built {
            prop_assert_eq!(parsed.as_ref().ok(), Some(s), "serde refused a valid spline");
        }
        // A spline serde accepted evaluates and refines without panicking, whatever it is.
        if let Ok(s) = &parsed {
            for &u in &params {
                prop_assert!(s.point(u).is_ok());
            }
            for at in &insertions {
                let _ = s.insert_knot(resolve(at, s));
            }
        }
        if let Ok(s) = &uniform {
            let _ = check_insertion(s, resolve(&insertions[0], s), &params)?;
        }
        let Ok(s) = built else { return Ok(()) };

        // Evaluation: any parameter is answered or refused, never a panic or a non-finite point.
        for &u in params.iter().chain([-0.0, 1.0, 1.5, -1e-300, f64::NAN].iter()) {
            match s.point(u) {
                Ok(pt) => {
                    prop_assert!((0.0..=1.0).contains(&u), "u = {u} accepted");
                    prop_assert!(pt.iter().all(|c| c.is_finite()) || scale(&s) > 1e300);
                }
                Err(e) => prop_assert!(
                    matches!(e, SplineError::ParameterOutOfRange { u: got }
                        if got.to_bits() == u.to_bits() && !(0.0..=1.0).contains(&u)),
                    "u = {u}: {e:?}"
                ),
            }
        }
        let trajectory = Trajectory::new(s.clone(), duration);
        prop_assert_eq!(trajectory.is_ok(), duration > 0.0);

        // Repeated insertion.
        let mut current = s;
        for at in &insertions {
            let u = resolve(at, &current);
            if let Some(next) = check_insertion(&current, u, &params)? {
                current = next;
            }
        }
    }
}

#[test]
fn deserialising_validates() {
    // Before the fix these parsed and then panicked on evaluation (index out of bounds).
    for json in [
        r#"{"degree":3,"knots":[0,0,1],"control_points":[]}"#,
        r#"{"degree":2,"knots":[0,0,0,0.5,1,1,1],"control_points":[[0,0],[1,1]]}"#,
        r#"{"degree":1,"knots":[0,0.5,0.2,1],"control_points":[[0,0],[1,1]]}"#,
        r#"{"degree":12,"knots":[],"control_points":[]}"#,
    ] {
        let parsed = serde_json::from_str::<BSpline>(json);
        assert!(parsed.is_err(), "{json} parsed: {parsed:?}");
    }
    let s =
        BSpline::clamped_uniform(3, (0..6).map(|i| Point::new(i as f64, 0.0)).collect()).unwrap();
    let json = serde_json::to_string(&s).unwrap();
    assert_eq!(serde_json::from_str::<BSpline>(&json).unwrap(), s);
    // Derivative curves (degree p − 1, possibly 0) round-trip too.
    let mut d = s.clone();
    while let Ok(next) = d.derivative_curve() {
        let json = serde_json::to_string(&next).unwrap();
        assert_eq!(serde_json::from_str::<BSpline>(&json).unwrap(), next);
        d = next;
    }
    assert_eq!(d.degree(), 0);
    let t = Trajectory::new(s, 4.0).unwrap();
    let json = serde_json::to_value(&t).unwrap();
    assert_eq!(
        serde_json::from_value::<Trajectory>(json.clone()).unwrap(),
        t
    );
    let mut bad = json;
    bad["duration"] = 0.0.into();
    let err = serde_json::from_value::<Trajectory>(bad).unwrap_err();
    assert!(err.to_string().contains("duration"), "{err}");
}

#[test]
fn knots_closer_than_the_smallest_normal_f64_are_refused() {
    // Found by the fuzzer: inserting ū = 5e-324 (the smallest subnormal) was accepted, and the
    // refined curve evaluated to NaN at u = 0 (1/(knot span) overflowed).
    let s =
        BSpline::clamped_uniform(2, (0..5).map(|i| Point::new(i as f64, 1.0)).collect()).unwrap();
    for u in [5e-324, 1e-310, 2e-308] {
        let err = s.insert_knot(u).unwrap_err();
        assert!(
            matches!(err, SplineError::KnotsTooClose { gap, .. } if gap > 0.0 && gap < MIN_KNOT_GAP),
            "ū = {u}: {err:?}"
        );
        assert!(err.to_string().contains("apart"), "{err}");
    }
    let r = s.insert_knot(1e-300).unwrap();
    assert!((r.point(0.0).unwrap() - s.point(0.0).unwrap()).amax() < 1e-12);
    let err = BSpline::new(
        1,
        vec![0.0, 0.0, 1e-310, 1.0, 1.0],
        vec![Point::zeros(), Point::new(1.0, 0.0), Point::new(2.0, 0.0)],
    )
    .unwrap_err();
    assert_eq!(
        err,
        SplineError::KnotsTooClose {
            index: 2,
            gap: 1e-310
        }
    );
}
