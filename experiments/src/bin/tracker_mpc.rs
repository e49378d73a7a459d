//! The constrained MPC of `knotfly_policies::tracker::mpc` (`eval tracker --controller mpc`) with
//! its settings on the command line, for the search behind its defaults
//! (docs/recorded/tracker-mpc.md):
//!
//!     cargo run --release -p knotfly-experiments --bin tracker_mpc -- \
//!         [episodes 100] [seed 1000] [horizon 30] [iterations 300] [p 0.2] [v 1.793]
//!
//! (p, v: the acceptable position and velocity errors behind Q, as in `AttitudeLqrConfig`; the
//! defaults are `MpcConfig::tuned`'s).

use knotfly_envs::tracker::TrackerConfig;
use knotfly_policies::tracker::{Mpc, MpcConfig, TrackerController};
use knotfly_training::tracker::eval::evaluate_tracker;
use knotfly_training::tracker::report::TrackerSummary;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let given = |i: usize| -> Result<Option<f64>, String> {
        args.get(i)
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| format!("argument {i}: `{s}` is not a number"))
            })
            .transpose()
    };
    let episodes = given(1)?.unwrap_or(100.0) as u64;
    let seed = given(2)?.unwrap_or(1000.0) as u64;
    let mut cfg = MpcConfig::tuned();
    if let Some(horizon) = given(3)? {
        cfg.horizon = horizon as usize;
    }
    if let Some(iterations) = given(4)? {
        cfg.iterations = iterations as usize;
    }
    if let Some(p) = given(5)? {
        cfg.weights.q_position = p.powi(-2);
    }
    if let Some(v) = given(6)? {
        cfg.weights.q_velocity = v.powi(-2);
    }
    let (horizon, iterations) = (cfg.horizon, cfg.iterations);
    let task = TrackerConfig::thesis();
    let mpc = Mpc::new(cfg, &task)?;
    let make = || Ok(Box::new(mpc.clone()) as Box<dyn TrackerController>);
    let started = std::time::Instant::now();
    let results = evaluate_tracker(&task, make, episodes, seed, None)?;
    let s = TrackerSummary::new("mpc", task.preset, seed, &results);
    println!(
        "mpc, horizon {horizon}, {iterations} iterations, {episodes} trajectories (seed {seed}): \
         x {:.2} / y {:.2} cm, vx {:.3} / vy {:.3} m/s, {} terminated ({:.1} s)",
        s.rms.x_cm,
        s.rms.y_cm,
        s.rms.vx_mps,
        s.rms.vy_mps,
        s.terminated,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
