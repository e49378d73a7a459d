//! The horizon decision's origin flown alone (a zero action at every decision), beside the
//! counts that design the decision: `horizon_origin <density> <seed> <episodes>`.

use knotfly_envs::bspline::Trajectory;
use knotfly_envs::replanner::horizon::HorizonDecision;
use knotfly_envs::replanner::horizon::decision::ACTION_DIM;
use knotfly_envs::replanner::{
    Knowledge, Outcome, PlanRequest, Planner, ReplannerPreset, fly_planner,
};
use knotfly_training::replanner::eval::episode_forest;
use rayon::prelude::*;

#[derive(Default)]
struct Origin {
    /// Seconds in set-up, plan, check.
    times: [f64; 3],
}

impl Planner for Origin {
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory> {
        let t = std::time::Instant::now();
        let d = HorizonDecision::new(request).ok();
        self.times[0] += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let plan = d.as_ref().and_then(|d| d.plan(&[0.0; ACTION_DIM]).ok());
        self.times[1] += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        if let (Some(d), Some(p)) = (&d, &plan) {
            let _ = d.evaluate(p);
        }
        self.times[2] += t.elapsed().as_secs_f64();
        plan.into_iter().collect()
    }
}

fn main() {
    if std::env::args().nth(1).as_deref() == Some("violations") {
        return violations();
    }
    let arg = |i: usize, d: &str| std::env::args().nth(i).unwrap_or_else(|| d.to_string());
    let density: f64 = arg(1, "0.1").parse().unwrap_or(0.1);
    let seed: u64 = arg(2, "1").parse().unwrap_or(1);
    let episodes: u64 = arg(3, "200").parse().unwrap_or(200);
    let mut cfg = ReplannerPreset::Default.config();
    cfg.forest.density = density;
    let start = std::time::Instant::now();
    let flown: Vec<_> = (0..episodes)
        .into_par_iter()
        .filter_map(|e| {
            let forest = episode_forest(&cfg, seed, e);
            let mut origin = Origin::default();
            let r = fly_planner(&cfg, &forest, &mut origin, Knowledge::Sensed).ok()?;
            Some((r, origin.times))
        })
        .collect();
    let mut times = [0.0; 3];
    for (_, t) in &flown {
        for k in 0..3 {
            times[k] += t[k];
        }
    }
    let reports: Vec<_> = flown.into_iter().map(|(r, _)| r).collect();
    let ok = reports
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    let mut lat: Vec<f64> = reports
        .iter()
        .flat_map(|r| r.replans.iter().map(|p| p.latency_us))
        .collect();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| {
        lat.get(((lat.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let n = reports
        .iter()
        .map(|r| r.replans.len())
        .sum::<usize>()
        .max(1) as f64;
    println!(
        "per replan: set-up {:.0} µs, plan {:.0} µs, check {:.0} µs",
        times[0] / n * 1e6,
        times[1] / n * 1e6,
        times[2] / n * 1e6
    );
    println!(
        "origin ρ {density} seed {seed}: {ok}/{} ({:.1} %), replans {}, latency p50 {:.0} p99 {:.0} µs, {:.1} s",
        reports.len(),
        100.0 * ok as f64 / reports.len().max(1) as f64,
        lat.len(),
        q(0.5),
        q(0.99),
        start.elapsed().as_secs_f64()
    );
}

/// The summed constraint excess of the origin on repair episodes (`horizon_origin violations`).
fn violations() {
    use knotfly_envs::Env;
    use knotfly_envs::replanner::EpisodeKind;
    use knotfly_envs::replanner::horizon::HorizonEnv;
    let cfg = ReplannerPreset::Default.config();
    let mut env = HorizonEnv::new(cfg, EpisodeKind::Repair, 7);
    let mut obs = vec![0.0; knotfly_envs::replanner::horizon::decision::observation_dim()];
    let mut v = Vec::new();
    let mut verdicts = std::collections::BTreeMap::new();
    for _ in 0..300 {
        if env.reset(None, &mut obs).is_err() || env.step(&[0.0; ACTION_DIM], &mut obs).is_err() {
            continue;
        }
        if let Some(e) = env.last_evaluation() {
            v.push(e.violation);
            *verdicts.entry(e.verdict.name()).or_insert(0) += 1;
        }
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize];
    println!(
        "origin excess on repair episodes: p10 {:.3} p50 {:.3} p90 {:.3}; verdicts {verdicts:?}",
        q(0.1),
        q(0.5),
        q(0.9)
    );
}
