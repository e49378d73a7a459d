//! An experiment (docs/replanner.md, "Policy-guided search"): where does policy-guided search
//! lose to the oracle? The shipped `default` policy searches K candidates; where none passes,
//! the reward oracle searches the same decision. If that hybrid flies about as many crossings as
//! the oracle, the policy's failures are decisions the oracle could still solve locally (the
//! policy's samples miss a feasible set that exists); if it flies far fewer, the failures come
//! from earlier choices that led into a decision nobody can solve.
//!
//! `cargo run --release -p knotfly-experiments --bin search_diagnosis -- K SPREAD [EPISODES] [SEED] [DENSITY]`

use knotfly_envs::replanner::{Candidates, Decision, Outcome, Preset, Relocator, fly};
use knotfly_envs::seeding::derive;
use knotfly_policies::{
    FastPolicy, Oracle, OracleConfig, PolicySearch, SearchSettings, pretrained,
};
use knotfly_training::replanner::eval::episode_forest;
use rayon::prelude::*;

/// The policy's candidates, and the oracle's relocation after them where none of them passes.
struct Hybrid {
    search: PolicySearch,
    oracle: Oracle,
    rescued: usize,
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
            let (action, evaluation) = self.oracle.search(decision);
            if evaluation.is_feasible() {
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
    let mut cfg = Preset::Default.config();
    cfg.forest.density = density;
    let checkpoint = match pretrained::replanner(Preset::Default).checkpoint() {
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
        "K {k} spread {spread} ρ {density} seed {seed}: search {:.1} %, search + oracle where none passes {:.1} %, oracle rescues {rescues}",
        100.0 * alone / n,
        100.0 * hybrid / n
    );
}
