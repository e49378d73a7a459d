//! Reading trace lines (docs/cli.md, "Traces") back, for the end-to-end tests that re-check
//! them from their own numbers.

use knotfly::envs::bspline::{BSpline, Point};
use knotfly::envs::forest::Obstacle;
use knotfly::envs::replanner::Limits;
use serde_json::Value;

pub fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

pub fn points(v: &Value) -> Vec<Point> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| Point::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}

/// The spline of a line's `knots` and `points` keys, of its degree.
pub fn spline(line: &Value, knots: &str, points_key: &str) -> BSpline {
    let degree = line["degree"].as_u64().unwrap() as usize;
    BSpline::new(degree, numbers(&line[knots]), points(&line[points_key])).unwrap()
}

/// A line's `limits`.
pub fn limits(line: &Value) -> Limits {
    let l = &line["limits"];
    let get = |k: &str| l[k].as_f64().unwrap();
    Limits {
        v_min: get("v_min"),
        v_max: get("v_max"),
        a_max: get("a_max"),
        j_max: get("j_max"),
        tilt_max: get("tilt_max_deg").to_radians(),
        clearance: get("clearance"),
        latency_budget_s: get("latency_budget_s"),
    }
}

/// A line's `obstacles`.
pub fn obstacles(line: &Value) -> Vec<Obstacle> {
    line["obstacles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            let get = |i: usize| o[i].as_f64().unwrap();
            Obstacle::new(get(0), get(1), get(2))
        })
        .collect()
}
