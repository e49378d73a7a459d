//! An experiment (docs/replanner.md, "Policy-guided search"): where does policy-guided search
//! lose to the oracle? The shipped `default` policy searches K candidates; where none passes,
//! the reward oracle searches the same decision. If that hybrid flies about as many crossings as
//! the oracle, the policy's failures are decisions the oracle could still solve locally (the
//! policy's samples miss a feasible set that exists); if it flies far fewer, the failures come
//! from earlier choices that led into a decision nobody can solve.
//!
//! With REFINE > 0, Newton steps on the constraint excess from the least-broken candidate take
//! the oracle's place: how much of that gap a few gradient steps recover.
//!
//! `cargo run --release -p knotfly-experiments --bin search_diagnosis -- K SPREAD [EPISODES] [SEED] [DENSITY] [REFINE]`

use knotfly_envs::replanner::{Candidates, Decision, Outcome, Relocator, ReplannerPreset, fly};
use knotfly_envs::seeding::derive;
use knotfly_policies::{
    FastPolicy, Oracle, OracleConfig, PolicySearch, SearchSettings, pretrained,
};
use knotfly_training::replanner::eval::episode_forest;
use rayon::prelude::*;

/// The policy's candidates, and after them, where none of them passes, the oracle's relocation
/// (`refine == 0`) or `refine` Newton steps on the constraint excess from the candidate that
/// breaks the constraints least.
struct Hybrid {
    search: PolicySearch,
    oracle: Oracle,
    refine: usize,
    stride: usize,
    overshoot: f64,
    rescued: usize,
}

impl Hybrid {
    /// Newton steps on the summed constraint excess v: each moves the displacements by
    /// −overshoot · v ∇v / |∇v|², from `start`; the first displacement the check accepts, else
    /// the last.
    fn refined(&self, decision: &Decision, start: &[f32]) -> Vec<f32> {
        let mut d = decision.displacements(start);
        for _ in 0..self.refine {
            let Ok(s) = decision.sensitivities(&d, self.stride) else {
                break;
            };
            if s.verdict == knotfly_envs::replanner::Verdict::Accepted {
                break;
            }
            let v = s.scores[2];
            let n2: f64 = s.gradients.iter().map(|g| g[2].norm_squared()).sum();
            if n2 <= 0.0 || !v.is_finite() {
                break;
            }
            for (dj, g) in d.iter_mut().zip(&s.gradients) {
                *dj -= g[2] * (self.overshoot * v / n2);
            }
        }
        decision.action_for(&d)
    }
}

impl Relocator for Hybrid {
    fn relocate(&mut self, decision: &Decision, observation: &[f32]) -> Vec<f32> {
        self.search.relocate(decision, observation)
    }
    fn repairs(&self) -> bool {
        self.search.repairs()
    }
    fn candidates(&mut self, decision: &Decision, observation: &[f32]) -> Candidates {
        let mut candidates = self.search.candidates(decision, observation);
        let passes = |a: &Vec<f32>| {
            decision
                .apply(&decision.displacements(a))
                .and_then(|plan| decision.score_plan(&plan))
                .is_ok_and(|e| e.is_feasible())
        };
        if !candidates.actions.iter().any(passes) {
            let action = if self.refine == 0 {
                self.oracle.search(decision).0
            } else {
                let violation = |a: &Vec<f32>| {
                    decision
                        .sensitivities(&decision.displacements(a), 1)
                        .map_or(f64::INFINITY, |s| s.scores[2])
                };
                let start = candidates
                    .actions
                    .iter()
                    .min_by(|a, b| violation(a).total_cmp(&violation(b)))
                    .cloned()
                    .unwrap_or_default();
                self.refined(decision, &start)
            };
            if passes(&action) {
                self.rescued += 1;
            }
            candidates.actions.push(action);
        }
        candidates
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or(default.to_string());
    let k: usize = arg(0, "8").parse().unwrap_or(8);
    let spread: f32 = arg(1, "1").parse().unwrap_or(1.0);
    let episodes: u64 = arg(2, "500").parse().unwrap_or(500);
    let seed: u64 = arg(3, "1").parse().unwrap_or(1);
    let density: f64 = arg(4, "0.1").parse().unwrap_or(0.1);
    let refine: usize = arg(5, "0").parse().unwrap_or(0);
    let stride: usize = arg(6, "1").parse().unwrap_or(1);
    let overshoot: f64 = arg(7, "1.5").parse().unwrap_or(1.5);
    let mut cfg = ReplannerPreset::Default.config();
    cfg.forest.density = density;
    let checkpoint = match pretrained::replanner(ReplannerPreset::Default).checkpoint() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("search_diagnosis: {e}");
            std::process::exit(2);
        }
    };
    let settings = SearchSettings {
        candidates: k,
        spread,
        ..SearchSettings::default()
    };
    let search = match PolicySearch::new(FastPolicy::new(&checkpoint), settings) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("search_diagnosis: {e}");
            std::process::exit(2);
        }
    };
    let results: Vec<(bool, bool, usize)> = (0..episodes)
        .into_par_iter()
        .map(|episode| {
            let forest = episode_forest(&cfg, seed, episode);
            let mut alone = search.clone();
            alone.reseed(derive(seed ^ 0xCA4D_1DA7, episode));
            let mut hybrid = Hybrid {
                search: alone.clone(),
                oracle: Oracle::new(OracleConfig {
                    seed: derive(seed ^ 0x5EED, episode),
                    ..OracleConfig::default()
                }),
                refine,
                stride,
                overshoot,
                rescued: 0,
            };
            let a = fly(&cfg, &forest, &mut alone).map(|r| r.outcome == Outcome::Success);
            let h = fly(&cfg, &forest, &mut hybrid).map(|r| r.outcome == Outcome::Success);
            (a.unwrap_or(false), h.unwrap_or(false), hybrid.rescued)
        })
        .collect();
    let n = episodes as f64;
    let alone = results.iter().filter(|r| r.0).count() as f64;
    let hybrid = results.iter().filter(|r| r.1).count() as f64;
    let rescues: usize = results.iter().map(|r| r.2).sum();
    println!(
        "K {k} spread {spread} ρ {density} seed {seed} refine {refine} stride {stride} overshoot {overshoot}: search {:.1} %, search + rescue where none passes {:.1} %, rescues {rescues}",
        100.0 * alone / n,
        100.0 * hybrid / n
    );
}
