//! knotfly's Riccati solver against scipy (docs/tracker.md): ZOH discretisation, DARE and CARE must match
//! `tests/fixtures/riccati_fixtures.json` (written by `riccati_fixtures.py`) to 1e-8 relative.

use knotfly_policies::riccati::{dlqr, lqr, solve_care, solve_dare, zoh};
use knotfly_policies::tracker::{FlatnessConfig, FlatnessController, design_gain};
use nalgebra::DMatrix;
use serde_json::Value;

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    let (n, m) = (rows.len(), rows[0].len());
    DMatrix::from_fn(n, m, |i, j| rows[i][j])
}

fn relative(got: &DMatrix<f64>, want: &DMatrix<f64>) -> f64 {
    (got - want).norm() / want.norm()
}

fn cases() -> Vec<Value> {
    let text = include_str!("fixtures/riccati_fixtures.json");
    let v: Value = serde_json::from_str(text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

#[test]
fn matches_scipy_to_1e_8() {
    let cases = cases();
    assert!(cases.len() >= 6);
    for c in cases {
        let name = c["name"].as_str().unwrap();
        let (a, b, q, r) = (
            matrix(&c["a"]),
            matrix(&c["b"]),
            matrix(&c["q"]),
            matrix(&c["r"]),
        );
        let dt = c["dt"].as_f64().unwrap();
        let (ad, bd) = zoh(&a, &b, dt).unwrap();
        assert!(relative(&ad, &matrix(&c["ad"])) < 1e-8, "{name}: A_d");
        assert!(relative(&bd, &matrix(&c["bd"])) < 1e-8, "{name}: B_d");
        let x = solve_dare(&ad, &bd, &q, &r).unwrap();
        let e = relative(&x, &matrix(&c["x_dare"]));
        assert!(e < 1e-8, "{name}: DARE relative error {e:e}");
        let x = solve_care(&a, &b, &q, &r).unwrap();
        let e = relative(&x, &matrix(&c["x_care"]));
        assert!(e < 1e-8, "{name}: CARE relative error {e:e}");
    }
}

#[test]
fn gains_satisfy_their_riccati_equations() {
    for c in cases() {
        let name = c["name"].as_str().unwrap();
        let (a, b, q, r) = (
            matrix(&c["a"]),
            matrix(&c["b"]),
            matrix(&c["q"]),
            matrix(&c["r"]),
        );
        let (ad, bd) = (matrix(&c["ad"]), matrix(&c["bd"]));
        // DARE residual and stable closed loop.
        let (k, x) = dlqr(&ad, &bd, &q, &r).unwrap();
        let res = ad.transpose() * &x * &ad - &x - ad.transpose() * &x * &bd * &k + &q;
        assert!(
            res.norm() < 1e-8 * x.norm(),
            "{name}: DARE residual {}",
            res.norm()
        );
        let radius = (&ad - &bd * &k)
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "{name}: discrete closed loop radius {radius}");
        // CARE residual and Hurwitz closed loop.
        let (k, x) = lqr(&a, &b, &q, &r).unwrap();
        let res = a.transpose() * &x + &x * &a - &x * &b * &k + &q;
        assert!(
            res.norm() < 1e-8 * x.norm(),
            "{name}: CARE residual {}",
            res.norm()
        );
        let max_real = (&a - &b * &k)
            .complex_eigenvalues()
            .iter()
            .map(|e| e.re)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(max_real < 0.0, "{name}: continuous closed loop {max_real}");
    }
}

/// The thesis-style controllers' gains (`FlatnessConfig::lqr_thesis`, `lqi_thesis`) against
/// scipy's for the same weights (`tests/fixtures/thesis_gains.json`, written by
/// `thesis_gains.py`), and the weights against the fixture's.
#[test]
fn thesis_controllers_gains_match_scipy() {
    let text = include_str!("fixtures/thesis_gains.json");
    let v: Value = serde_json::from_str(text).unwrap();
    let dt = v["meta"]["dt"].as_f64().unwrap();
    let controllers = v["controllers"].as_array().unwrap();
    assert_eq!(controllers.len(), 2);
    for c in controllers {
        let name = c["name"].as_str().unwrap();
        let cfg = match name {
            "lqr-thesis" => FlatnessConfig::lqr_thesis(),
            "lqi-thesis" => FlatnessConfig::lqi_thesis(),
            other => panic!("unknown controller {other}"),
        };
        // The weights are the fixture's (powi may round the last bit differently at compile time).
        let weight = |key: &str| c[key].as_f64().map(|x| x.powi(-2));
        let close = |got: Option<f64>, key: &str| match (got, weight(key)) {
            (Some(a), Some(b)) => (a - b).abs() <= 1e-12 * b,
            (a, b) => a == b,
        };
        assert!(close(Some(cfg.q_position), "position"), "{name}");
        assert!(close(Some(cfg.q_velocity), "velocity"), "{name}");
        assert!(close(cfg.q_integral, "integral"), "{name}");
        assert!(close(Some(cfg.r_acceleration), "acceleration"), "{name}");
        assert!(cfg.lead == 0.0 && !cfg.drag_feedforward, "{name}");
        let want = matrix(&c["gain"]);
        let got = design_gain(&cfg, dt).unwrap();
        let e = relative(&got, &want);
        assert!(e < 1e-8, "{name}: gain relative error {e:e}");
        let controller =
            FlatnessController::new(name, cfg, &knotfly_envs::tracker::TrackerConfig::thesis())
                .unwrap();
        assert!(relative(controller.gain(), &want) < 1e-8, "{name}");
    }
}
