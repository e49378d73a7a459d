//! The library rows of the "Bad input" table of docs/cli.md: each bad call returns the typed error
//! whose message the table quotes (degenerate splines, out-of-range times, non-finite
//! obstacles). Checked here word for word, so the table cannot drift from the code.

use knotfly_envs::bspline::{BSpline, Point, SplineError, Trajectory};
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::ReplannerPreset;
use knotfly_envs::replanner::conflict::conflicts;
use knotfly_envs::replanner::decision::Decision;

fn pts(n: usize) -> Vec<Point> {
    (0..n)
        .map(|i| Point::new(i as f64, (i * i) as f64))
        .collect()
}

fn message<T: std::fmt::Debug, E: std::fmt::Display>(r: Result<T, E>) -> String {
    match r {
        Ok(v) => panic!("accepted: {v:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn degenerate_splines() {
    let cases: Vec<(Result<BSpline, SplineError>, &str)> = vec![
        (
            BSpline::clamped_uniform(0, pts(4)),
            "degree 0 is not supported (1..=7)",
        ),
        (
            BSpline::clamped_uniform(3, pts(2)),
            "2 control points are too few for degree 3 (need at least 4)",
        ),
        (
            BSpline::new(1, vec![0.0, 0.0, 1.0], pts(2)),
            "knot vector has 3 knots, expected 4 (control points + degree + 1)",
        ),
        (
            BSpline::new(1, vec![0.0, 0.0, 0.6, 0.4, 1.0, 1.0], pts(4)),
            "knots must be non-decreasing, but knot 3 (0.4) is below its predecessor",
        ),
        (
            BSpline::new(1, vec![0.0, 0.1, 0.5, 1.0], pts(2)),
            "knot vector must be clamped on [0, 1]: the first and last degree+1 knots must be 0 and 1",
        ),
        (
            BSpline::new(1, vec![0.0, 0.0, 0.5, 0.5, 1.0, 1.0], pts(4)),
            "interior knot 0.5 has multiplicity 2, more than the degree 1",
        ),
        (
            BSpline::new(1, vec![0.0, 0.0, 1e-310, 1.0, 1.0], pts(3)),
            "knots 1 and 2 are 1e-310 apart: distinct knots must be at least 2.2250738585072014e-308 apart",
        ),
        (
            BSpline::clamped_uniform(2, vec![Point::new(0.0, f64::NAN); 3]),
            "a control point is not finite",
        ),
        (
            BSpline::straight_line(3, 6, Point::new(1.0, 1.0), Point::new(1.0, 1.0)),
            "a straight line needs distinct end points",
        ),
    ];
    for (result, expected) in cases {
        assert_eq!(message(result), expected);
    }
    let json = r#"{"degree":3,"knots":[0,0,1],"control_points":[]}"#;
    assert_eq!(
        message(serde_json::from_str::<BSpline>(json)),
        "0 control points are too few for degree 3 (need at least 4)"
    );
    let s = BSpline::clamped_uniform(3, pts(6)).unwrap();
    assert_eq!(
        message(s.insert_knot(1.0)),
        "knot insertion needs an interior parameter in (0, 1), got 1"
    );
    let s = (0..3).fold(s, |s, _| s.insert_knot(0.5).unwrap());
    assert_eq!(
        message(s.insert_knot(0.5)),
        "interior knot 0.5 has multiplicity 4, more than the degree 3"
    );
}

#[test]
fn out_of_range_times() {
    let s = BSpline::clamped_uniform(3, pts(6)).unwrap();
    assert_eq!(message(s.point(1.5)), "parameter u = 1.5 is outside [0, 1]");
    assert_eq!(
        message(s.point(f64::NAN)),
        "parameter u = NaN is outside [0, 1]"
    );
    assert_eq!(
        message(Trajectory::new(s.clone(), 0.0)),
        "duration 0 s must be finite and positive"
    );
    let t = Trajectory::new(s, 2.0).unwrap();
    let mut out = [Point::zeros(); 3];
    assert_eq!(
        message(t.state_at(-0.25, &mut out)),
        "parameter u = -0.25 is outside [0, 1]"
    );
}

#[test]
fn non_finite_obstacles() {
    let cfg = ReplannerPreset::Default.config();
    let plan = Trajectory::new(
        BSpline::straight_line(3, 8, Point::new(0.0, 0.0), Point::new(20.0, 0.0)).unwrap(),
        10.0,
    )
    .unwrap();
    for bad in [
        Obstacle::new(f64::NAN, 0.0, 0.5),
        Obstacle::new(10.0, f64::INFINITY, 0.5),
        Obstacle::new(10.0, 0.0, f64::NAN),
    ] {
        let sensed = [Obstacle::new(10.0, 0.0, 0.5), bad];
        assert_eq!(
            message(Decision::new(&plan, 0.1, &sensed, &[0], &cfg)),
            "a sensed obstacle is not finite"
        );
        // Before: a NaN obstacle never conflicted (every comparison with NaN is false).
        assert_eq!(
            message(conflicts(&plan, 0.0, &sensed, 0.3, 8)),
            "an obstacle is not finite"
        );
    }
    let ok = conflicts(&plan, 0.0, &[Obstacle::new(10.0, 0.0, 0.5)], 0.3, 8).unwrap();
    assert_eq!(ok.len(), 1);
}
