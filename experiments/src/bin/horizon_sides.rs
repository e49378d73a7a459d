//! What a horizon decision that chooses the sides of the clusters can reach, and what gives the
//! plan its shape: `horizon_sides <shape> <density> <seed> <episodes> [greedy|all]
//! [polish iterations]` flies `default` crossings where each replan proposes, for every choice
//! of sides (up to four clusters, each the first that the plan still enters; `greedy`: only the
//! side of smaller shift), the plan of that shape, and flies the first that passes the exact
//! check. Shapes: `linear`, the decision's own bumps ([`add_bumps`]); `minjerk`, the bumps' lateral
//! shifts (at each cluster's centre and ends) as equality constraints of the least-jerk
//! displacement of the free points; `minjerk-curve`, the same minimising the new curve's jerk.
//! With `polish N`, a plan the check rejects is followed by its polish
//! ([`HorizonDecision::polish_for`], N iterations), up to the first that passes.

use knotfly_envs::bspline::{MAX_DEGREE, Point, SplineError, Trajectory};
use knotfly_envs::replanner::conflict::conflicts;
use knotfly_envs::replanner::horizon::{
    Bump, HorizonDecision, add_bumps, bumps_around, cluster_of,
};
use knotfly_envs::replanner::{
    Knowledge, Outcome, PlanRequest, Planner, ReplannerPreset, fly_planner,
};
use knotfly_training::replanner::eval::episode_forest;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// The clusters' discs grow by this beyond the clearance, metres (the decision's inflation).
const INFLATION: f64 = 0.08;
/// Clusters given a side, at most.
const DEPTH: usize = 4;

#[derive(Clone, Copy, PartialEq)]
enum Shape {
    Linear,
    MinJerk { curve_jerk: bool },
}

struct Sides {
    shape: Shape,
    greedy: bool,
    /// L-BFGS iterations per polish round (0: no polish).
    polish: usize,
    seconds: f64,
    plans: usize,
    polished: usize,
    /// Verdicts of the plans of replans where none passed.
    failed: BTreeMap<&'static str, usize>,
}

/// The least-jerk displacement of the free points: G = ∫ B‴ B‴ᵀ dt over the free points'
/// supports (Gauss–Legendre, exact), with c = ∫ B‴ p‴ dt per axis when the new curve's jerk is
/// minimised, factored once per decision.
struct MinJerk {
    gram: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    unconstrained: [DVector<f64>; 2],
}

const GAUSS_LEGENDRE_4: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
];

fn min_jerk(d: &HorizonDecision, curve_jerk: bool) -> Option<MinJerk> {
    let spline = &d.base.spline;
    let p = spline.degree();
    let knots = spline.knots();
    let t = d.base.duration();
    let n = d.free.len();
    let (a, b) = (knots[d.free[0]], knots[*d.free.last()? + p + 1]);
    let mut g = DMatrix::<f64>::zeros(n, n);
    let mut c = [DVector::<f64>::zeros(n), DVector::<f64>::zeros(n)];
    let scale = 1.0 / (t * t * t);
    for (span, lo, hi) in spline.spans() {
        if hi <= a || lo >= b {
            continue;
        }
        for (x, w) in GAUSS_LEGENDRE_4 {
            let u = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x;
            let dt = 0.5 * (hi - lo) * w * t;
            let mut ders = [[0.0; MAX_DEGREE + 1]; MAX_DEGREE + 1];
            spline.basis_derivatives(u, 3, &mut ders).ok()?;
            let mut curve = Point::zeros();
            let mut local = Vec::new();
            for (r, &jerk) in ders[3].iter().enumerate().take(p + 1) {
                let i = span - p + r;
                curve += spline.control_points()[i] * jerk * scale;
                if let Some(k) = d.free.iter().position(|&f| f == i) {
                    local.push((k, jerk * scale));
                }
            }
            for &(k, bk) in &local {
                for &(l, bl) in &local {
                    g[(k, l)] += bk * bl * dt;
                }
                if curve_jerk {
                    c[0][k] += bk * curve.x * dt;
                    c[1][k] += bk * curve.y * dt;
                }
            }
        }
    }
    let ridge = 1e-9 * g.trace() / n as f64;
    for k in 0..n {
        g[(k, k)] += ridge;
    }
    let gram = g.cholesky()?;
    let unconstrained = [-gram.solve(&c[0]), -gram.solve(&c[1])];
    Some(MinJerk {
        gram,
        unconstrained,
    })
}

impl MinJerk {
    /// The displacements with normalᵀ Σᵢ Bᵢ(u) dᵢ = shift at each bump's centre and ends
    /// (the KKT system reduced to the constraints' Schur complement).
    fn displacements(&self, d: &HorizonDecision, bumps: &[Bump], speed: f64) -> Option<Vec<Point>> {
        let spline = &d.base.spline;
        let p = spline.degree();
        let n = d.free.len();
        let metres_per_u = speed * d.base.duration();
        let mut rows: Vec<(Point, DVector<f64>, f64)> = Vec::new();
        for bump in bumps {
            for along in [-bump.half_width, 0.0, bump.half_width] {
                let u = bump.at + along / metres_per_u;
                if u <= d.earliest || u >= 1.0 {
                    continue;
                }
                let mut basis = [0.0; MAX_DEGREE + 1];
                let span = spline.basis_functions(u, &mut basis).ok()?;
                let mut row = DVector::<f64>::zeros(n);
                for (r, &value) in basis.iter().enumerate().take(p + 1) {
                    if let Some(k) = d.free.iter().position(|&f| f == span - p + r) {
                        row[k] = value;
                    }
                }
                if row.amax() > 1e-9 {
                    rows.push((bump.normal, row, bump.shift));
                }
            }
        }
        let d0 = &self.unconstrained;
        let mut disp = [d0[0].clone(), d0[1].clone()];
        let k = rows.len();
        if k > 0 {
            let w: Vec<DVector<f64>> = rows.iter().map(|(_, b, _)| self.gram.solve(b)).collect();
            let mut schur = DMatrix::<f64>::zeros(k, k);
            let mut rhs = DVector::<f64>::zeros(k);
            for (r, (nr, br, shift)) in rows.iter().enumerate() {
                for q in 0..k {
                    schur[(r, q)] = nr.dot(&rows[q].0) * br.dot(&w[q]);
                }
                schur[(r, r)] += 1e-9;
                rhs[r] = shift - (nr.x * br.dot(&d0[0]) + nr.y * br.dot(&d0[1]));
            }
            let lambda = schur.lu().solve(&rhs)?;
            for (q, (nq, _, _)) in rows.iter().enumerate() {
                disp[0] += &w[q] * (lambda[q] * nq.x);
                disp[1] += &w[q] * (lambda[q] * nq.y);
            }
        }
        Some((0..n).map(|i| Point::new(disp[0][i], disp[1][i])).collect())
    }
}

fn displaced(d: &HorizonDecision, moved: &[Point]) -> Result<Trajectory, SplineError> {
    let mut spline = d.base.spline.clone();
    for (&i, &v) in d.free.iter().zip(moved) {
        spline.relocate(i, v)?;
    }
    Trajectory::new(spline, d.base.duration())
}

impl Sides {
    fn plan(
        &self,
        d: &HorizonDecision,
        mj: Option<&MinJerk>,
        bumps: &[Bump],
        speed: f64,
    ) -> Option<Trajectory> {
        let moved = match mj {
            Some(mj) => mj.displacements(d, bumps, speed)?,
            None => {
                let mut m = vec![Point::zeros(); d.free.len()];
                add_bumps(&d.base, &d.free, bumps, speed, &mut m);
                m
            }
        };
        displaced(d, &moved).ok()
    }

    /// Every choice of sides below `bumps`, depth first, the side of smaller shift first.
    fn search(
        &self,
        request: &PlanRequest<'_>,
        d: &HorizonDecision,
        mj: Option<&MinJerk>,
        bumps: Vec<Bump>,
        out: &mut Vec<Trajectory>,
    ) {
        let cfg = request.cfg;
        let Some(plan) = self.plan(d, mj, &bumps, cfg.v_cruise) else {
            return;
        };
        let reach = cfg.clearance() + INFLATION;
        let hits = conflicts(&plan, d.earliest, d.known(), reach, cfg.samples_per_span)
            .unwrap_or_default();
        let Some(&(first, _)) = hits.iter().find(|&&(_, u)| u <= d.horizon) else {
            out.push(plan);
            return;
        };
        let cluster = cluster_of(d.known(), first, reach);
        let sided = bumps.iter().any(|b| cluster.contains(&b.cluster));
        let sides = bumps_around(&d.base, d.known(), &cluster, reach, d.earliest);
        let (false, Ok(mut sides)) = (bumps.len() >= DEPTH || sided, sides) else {
            out.push(plan);
            return;
        };
        if sides[1].shift.abs() < sides[0].shift.abs() {
            sides.swap(0, 1);
        }
        let tried = if self.greedy { 1 } else { 2 };
        for side in sides.into_iter().take(tried) {
            let mut child = bumps.clone();
            child.push(side);
            self.search(request, d, mj, child, out);
        }
    }

    /// The plans in order, each that fails the check followed by its polish, up to the first
    /// that passes.
    fn polished(&mut self, d: &HorizonDecision, plans: Vec<Trajectory>) -> Vec<Trajectory> {
        let mut out = Vec::new();
        for plan in plans {
            if d.evaluate(&plan).is_ok_and(|e| e.is_feasible()) {
                out.push(plan);
                return out;
            }
            let polished = d.polish_for(&plan, self.polish);
            out.push(plan);
            self.polished += 1;
            if let Ok((polished, evaluation)) = polished {
                out.push(polished);
                if evaluation.is_feasible() {
                    return out;
                }
            }
        }
        out
    }
}

impl Planner for Sides {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        let t = std::time::Instant::now();
        let Ok(d) = HorizonDecision::new(request) else {
            return Vec::new();
        };
        let mj = match self.shape {
            Shape::MinJerk { curve_jerk } => min_jerk(&d, curve_jerk),
            Shape::Linear => None,
        };
        let mut out = Vec::new();
        self.search(request, &d, mj.as_ref(), Vec::new(), &mut out);
        if self.polish > 0 {
            out = self.polished(&d, out);
        }
        self.seconds += t.elapsed().as_secs_f64();
        self.plans += out.len();
        let verdicts: Vec<_> = out
            .iter()
            .filter_map(|p| d.evaluate(p).ok())
            .map(|e| e.verdict)
            .collect();
        if !verdicts.iter().any(|v| v.name() == "accepted") {
            for v in verdicts {
                *self.failed.entry(v.name()).or_insert(0) += 1;
            }
        }
        out
    }
}

fn main() {
    let arg = |i: usize, d: &str| std::env::args().nth(i).unwrap_or_else(|| d.to_string());
    let shape_name = arg(1, "linear");
    let shape = match shape_name.as_str() {
        "minjerk" => Shape::MinJerk { curve_jerk: false },
        "minjerk-curve" => Shape::MinJerk { curve_jerk: true },
        _ => Shape::Linear,
    };
    let density: f64 = arg(2, "0.1").parse().unwrap_or(0.1);
    let seed: u64 = arg(3, "1").parse().unwrap_or(1);
    let episodes: u64 = arg(4, "200").parse().unwrap_or(200);
    let greedy = arg(5, "all") == "greedy";
    let polish: usize = match arg(6, "") == "polish" {
        true => arg(7, "60").parse().unwrap_or(60),
        false => 0,
    };
    let mut cfg = ReplannerPreset::Default.config();
    cfg.forest.density = density;
    let flown: Vec<(knotfly_envs::replanner::FlightReport, Sides)> = (0..episodes)
        .into_par_iter()
        .filter_map(|e| {
            let forest = episode_forest(&cfg, seed, e);
            let mut sides = Sides {
                shape,
                greedy,
                polish,
                seconds: 0.0,
                plans: 0,
                polished: 0,
                failed: BTreeMap::new(),
            };
            let r = fly_planner(&cfg, &forest, &mut sides, Knowledge::Sensed).ok()?;
            Some((r, sides))
        })
        .collect();
    let ok = flown
        .iter()
        .filter(|(r, _)| r.outcome == Outcome::Success)
        .count();
    let mut failed = BTreeMap::new();
    for (_, s) in &flown {
        for (k, v) in &s.failed {
            *failed.entry(*k).or_insert(0) += v;
        }
    }
    let replans: usize = flown.iter().map(|(r, _)| r.replans.len()).sum();
    let sum = |f: fn(&Sides) -> f64| flown.iter().map(|(_, s)| f(s)).sum::<f64>();
    let per_replan = |v: f64| v / replans.max(1) as f64;
    println!(
        "{shape_name} {} ρ {density} seed {seed}, polish {polish}: {ok}/{} ({:.1} %); {replans} replans, {:.0} polished; {:.1} plans and {:.0} µs per replan; verdicts of replans with none accepted {failed:?}",
        if greedy { "greedy" } else { "all sides" },
        flown.len(),
        100.0 * ok as f64 / flown.len().max(1) as f64,
        sum(|s| s.polished as f64),
        per_replan(sum(|s| s.plans as f64)),
        per_replan(sum(|s| s.seconds)) * 1e6,
    );
}
