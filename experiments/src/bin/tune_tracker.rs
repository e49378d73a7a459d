//! The tracker baselines' tuning search (docs/tracker.md): Bryson's rule gives the starting
//! weights; this searches the acceptable values behind them (Q = 1/p², 1/v², 1/i²; R = 1/a² with
//! a = 7 m/s² fixed, since K only depends on the ratios), the feed-forward lead and the drag
//! feed-forward, on *tuning* seeds disjoint from the evaluation's (seed 1).
//!
//! Objective (lexicographic): fewest terminated episodes, then the smallest RMS position error
//! √(x² + y²) in cm.
//!
//!     cargo run --release -p knotfly-experiments --bin tune_tracker -- [episodes] [seed] [attitude|thesis|cascade]
//!
//! (defaults 100 trajectories, tuning seed 1000; `attitude` runs only the attitude-model LQR's
//! stage; `cascade` tunes the cascaded position and velocity loops on the `default` preset;
//! `thesis` searches the weights of the thesis's LQR and LQI as it built them — no lead, no
//! drag feed-forward — for `FlatnessConfig::lqr_thesis` / `lqi_thesis`, recorded on validation
//! seed 1 000 003).

use knotfly_envs::tracker::{TrackerConfig, TrackerPreset};
use knotfly_policies::tracker::{
    AttitudeLqr, AttitudeLqrConfig, Cascade, CascadeConfig, ControllerError, FlatnessConfig,
    FlatnessController, TrackerController,
};
use knotfly_training::tracker::eval::evaluate_tracker;
use knotfly_training::tracker::report::TrackerSummary;

fn score(cfg: &TrackerConfig, fc: &FlatnessConfig, episodes: u64, seed: u64) -> (u64, f64) {
    score_with(cfg, episodes, seed, || {
        FlatnessController::new("tune", fc.clone(), cfg)
            .map(|c| Box::new(c) as Box<dyn TrackerController>)
    })
}

fn attitude_score(
    cfg: &TrackerConfig,
    ac: &AttitudeLqrConfig,
    episodes: u64,
    seed: u64,
) -> (u64, f64) {
    score_with(cfg, episodes, seed, || {
        AttitudeLqr::new(ac.clone(), cfg).map(|c| Box::new(c) as Box<dyn TrackerController>)
    })
}

fn score_with<F>(cfg: &TrackerConfig, episodes: u64, seed: u64, make: F) -> (u64, f64)
where
    F: Fn() -> Result<Box<dyn TrackerController>, ControllerError> + Sync,
{
    match evaluate_tracker(cfg, make, episodes, seed, None) {
        Ok(r) => {
            let s = TrackerSummary::new("tune", cfg.preset, seed, &r);
            (s.terminated, s.position_cm())
        }
        Err(_) => (u64::MAX, f64::INFINITY),
    }
}

fn weights(p: f64, v: f64, i: Option<f64>, lead: f64, drag: bool) -> FlatnessConfig {
    FlatnessConfig {
        q_position: p.powi(-2),
        q_velocity: v.powi(-2),
        q_integral: i.map(|i| i.powi(-2)),
        r_acceleration: 7f64.powi(-2),
        lead,
        drag_feedforward: drag,
        integral_limit: 0.5,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let episodes = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let cfg = TrackerConfig::thesis();
    if args.get(3).map(String::as_str) == Some("attitude") {
        println!("tuning the attitude-model LQR on {episodes} trajectories, seed {seed}");
        tune_attitude(&cfg, episodes, seed);
        return;
    }
    if args.get(3).map(String::as_str) == Some("cascade") {
        println!("tuning the cascaded loops on {episodes} `default` trajectories, seed {seed}");
        tune_cascade(episodes, seed);
        return;
    }
    if args.get(3).map(String::as_str) == Some("thesis") {
        println!("tuning the thesis's LQR and LQI on {episodes} trajectories, seed {seed}");
        tune_thesis(&cfg, episodes, seed);
        return;
    }
    let better = |a: (u64, f64), b: (u64, f64)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    println!("tuning on {episodes} trajectories, seed {seed}");
    for (name, bryson) in [
        ("lqr-bryson", FlatnessConfig::lqr_bryson()),
        ("lqi-bryson", FlatnessConfig::lqi_bryson()),
    ] {
        let (t, e) = score(&cfg, &bryson, episodes, seed);
        println!("{name}: terminated {t}, position {e:.2} cm");
    }
    // Stage 1: LQR grid.
    let mut best = ((u64::MAX, f64::INFINITY), (0.0, 0.0, 0.0, false));
    for p in [0.4, 0.8, 1.6, 3.2, 6.4, 12.8] {
        for v in [0.5, 1.0, 2.0, 4.0, 8.0] {
            for lead in [0.0, 0.1, 0.2, 0.3, 0.4, 0.5] {
                for drag in [false, true] {
                    let s = score(&cfg, &weights(p, v, None, lead, drag), episodes, seed);
                    if better(s, best.0) {
                        best = (s, (p, v, lead, drag));
                        println!(
                            "lqr p {p} v {v} lead {lead} drag {drag}: terminated {} position {:.2} cm",
                            s.0, s.1
                        );
                    }
                }
            }
        }
    }
    // Stage 2: pattern search on (p, v, lead) from the grid's best: try ×/÷ (1 + h) on p and v
    // and ± h/2 s on the lead, h halving from 0.5 to 0.0625 whenever no move improves.
    let (bs, (p, v, lead, drag)) = best;
    let ((p, v, _, lead), bs) = refine(&cfg, (p, v, None, lead), drag, true, bs, episodes, seed);
    println!("LQR best: p {p:.4} v {v:.4} lead {lead:.3} drag {drag}: {bs:?}");
    // Stage 3: LQI — a grid on the integral's acceptable value from the LQR's best, then the same
    // pattern search on all four.
    let mut lbest = ((u64::MAX, f64::INFINITY), 0.0);
    for i in [0.2, 0.4, 0.8, 1.6, 3.2, 6.4, 12.8, 25.6] {
        let s = score(&cfg, &weights(p, v, Some(i), lead, drag), episodes, seed);
        println!("lqi i {i}: terminated {} position {:.2} cm", s.0, s.1);
        if better(s, lbest.0) {
            lbest = (s, i);
        }
    }
    let ((p, v, i, lead), ls) = refine(
        &cfg,
        (p, v, Some(lbest.1), lead),
        drag,
        true,
        lbest.0,
        episodes,
        seed,
    );
    println!(
        "LQI best: p {p:.4} v {v:.4} i {:.4} lead {lead:.3} drag {drag}: {ls:?}",
        i.unwrap_or(0.0)
    );
    tune_attitude(&cfg, episodes, seed);
}

type Point = (f64, f64, Option<f64>, f64);

/// A pattern search from `start`: ×/÷ (1 + h) on p, v (and i), ± h/2 s on the lead when
/// `move_lead`, h halving from 0.5 to 0.0625 whenever no move improves.
#[allow(clippy::too_many_arguments)]
fn refine(
    cfg: &TrackerConfig,
    start: Point,
    drag: bool,
    move_lead: bool,
    start_score: (u64, f64),
    episodes: u64,
    seed: u64,
) -> (Point, (u64, f64)) {
    let better = |a: (u64, f64), b: (u64, f64)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    let (mut x, mut best) = (start, start_score);
    let mut h = 0.5;
    while h > 0.06 {
        let (p, v, i, lead) = x;
        let f = 1.0 + h;
        let mut candidates = vec![
            (p * f, v, i, lead),
            (p / f, v, i, lead),
            (p, v * f, i, lead),
            (p, v / f, i, lead),
        ];
        if move_lead {
            candidates.push((p, v, i, lead + h / 2.0));
            candidates.push((p, v, i, (lead - h / 2.0).max(0.0)));
        }
        if let Some(i) = i {
            candidates.push((p, v, Some(i * f), lead));
            candidates.push((p, v, Some(i / f), lead));
        }
        let mut moved = false;
        for c in candidates {
            let s = score(cfg, &weights(c.0, c.1, c.2, c.3, drag), episodes, seed);
            if better(s, best) {
                best = s;
                x = c;
                moved = true;
                println!(
                    "  refine p {:.4} v {:.4} i {:?} lead {:.3}: terminated {} position {:.2} cm",
                    c.0, c.1, c.2, c.3, s.0, s.1
                );
            }
        }
        if !moved {
            h /= 2.0;
        }
    }
    (x, best)
}

/// Stage 4: the attitude-model LQR — Bryson's rule (4 cm, 0.5 m/s, the action bound as the
/// acceptable command, no weight on the inner states), a grid on the acceptable position and
/// velocity errors and the drag feed-forward, then a pattern search ×/÷ (1 + h) on both.
fn tune_attitude(cfg: &TrackerConfig, episodes: u64, seed: u64) {
    let better = |a: (u64, f64), b: (u64, f64)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    let attitude = |p: f64, v: f64, drag: bool| AttitudeLqrConfig {
        q_position: p.powi(-2),
        q_velocity: v.powi(-2),
        q_tilt: 0.0,
        q_integral: 0.0,
        r_tilt: cfg.action_limit.powi(-2),
        drag_feedforward: drag,
    };
    let s = attitude_score(cfg, &attitude(0.04, 0.5, false), episodes, seed);
    println!(
        "lqr-attitude bryson: terminated {} position {:.2} cm",
        s.0, s.1
    );
    let mut abest = ((u64::MAX, f64::INFINITY), (0.0, 0.0, false));
    for p in [0.05, 0.1, 0.2, 0.4, 0.8, 1.6] {
        for v in [0.25, 0.5, 1.0, 2.0, 4.0, 8.0] {
            for drag in [false, true] {
                let s = attitude_score(cfg, &attitude(p, v, drag), episodes, seed);
                if better(s, abest.0) {
                    abest = (s, (p, v, drag));
                    println!(
                        "lqr-attitude p {p} v {v} drag {drag}: terminated {} position {:.2} cm",
                        s.0, s.1
                    );
                }
            }
        }
    }
    let (mut best, (mut p, mut v, drag)) = abest;
    let mut h = 0.5;
    while h > 0.06 {
        let f = 1.0 + h;
        let mut moved = false;
        for (cp, cv) in [(p * f, v), (p / f, v), (p, v * f), (p, v / f)] {
            let s = attitude_score(cfg, &attitude(cp, cv, drag), episodes, seed);
            if better(s, best) {
                (best, p, v, moved) = (s, cp, cv, true);
                println!(
                    "  refine p {cp:.4} v {cv:.4}: terminated {} position {:.2} cm",
                    s.0, s.1
                );
            }
        }
        if !moved {
            h /= 2.0;
        }
    }
    println!("LQR-attitude best: p {p:.4} v {v:.4} drag {drag}: {best:?}");
}

/// The thesis's LQR and LQI as it built them (acceleration feed-forward only: lead 0, no drag):
/// Bryson's rule first, a grid on the acceptable position and velocity errors, the pattern search
/// on both; for the LQI a grid on the integral's from the LQR's best, then the pattern search on
/// all three. Every grid point is printed.
fn tune_thesis(cfg: &TrackerConfig, episodes: u64, seed: u64) {
    let better = |a: (u64, f64), b: (u64, f64)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    for (name, bryson) in [
        ("lqr-bryson", FlatnessConfig::lqr_bryson()),
        ("lqi-bryson", FlatnessConfig::lqi_bryson()),
    ] {
        let (t, e) = score(cfg, &bryson, episodes, seed);
        println!("{name}: terminated {t}, position {e:.2} cm");
    }
    let mut best = ((u64::MAX, f64::INFINITY), (0.0, 0.0));
    for p in [0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 2.56, 5.12] {
        for v in [0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0] {
            let s = score(cfg, &weights(p, v, None, 0.0, false), episodes, seed);
            println!(
                "lqr-thesis grid p {p} v {v}: terminated {} position {:.2} cm",
                s.0, s.1
            );
            if better(s, best.0) {
                best = (s, (p, v));
            }
        }
    }
    let (bs, (p, v)) = best;
    let ((p, v, _, _), bs) = refine(cfg, (p, v, None, 0.0), false, false, bs, episodes, seed);
    println!("LQR-thesis best: p {p:.4} v {v:.4}: {bs:?}");
    let mut lbest = ((u64::MAX, f64::INFINITY), 0.0);
    for i in [0.04, 0.08, 0.16, 0.32, 0.64, 1.28, 2.56, 5.12, 10.24] {
        let s = score(cfg, &weights(p, v, Some(i), 0.0, false), episodes, seed);
        println!(
            "lqi-thesis grid i {i}: terminated {} position {:.2} cm",
            s.0, s.1
        );
        if better(s, lbest.0) {
            lbest = (s, i);
        }
    }
    let start = (p, v, Some(lbest.1), 0.0);
    let ((p, v, i, _), ls) = refine(cfg, start, false, false, lbest.0, episodes, seed);
    println!(
        "LQI-thesis best: p {p:.4} v {v:.4} i {:.4}: {ls:?}",
        i.unwrap_or(0.0)
    );
}

/// The cascaded loops ([`CascadeConfig`]) on the `default` preset, with and without the
/// acceleration feed-forward, each tuned alone: a grid on k_p, k_vp, k_vi and k_vd, then a
/// pattern search ×/÷ (1 + h) on every non-zero gain, h halving from 0.5 to 0.0625.
fn tune_cascade(episodes: u64, seed: u64) {
    let cfg = TrackerPreset::Default.config();
    let better = |a: (u64, f64), b: (u64, f64)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
    for feedforward in [false, true] {
        let name = if feedforward {
            "cascade-pva"
        } else {
            "cascade-pv"
        };
        let gains = |g: [f64; 4]| CascadeConfig {
            position_gain: g[0],
            velocity_p: g[1],
            velocity_i: g[2],
            velocity_d: g[3],
            integral_limit: 2.0,
            acceleration_feedforward: feedforward,
        };
        let score = |g: [f64; 4]| {
            score_with(&cfg, episodes, seed, || {
                Cascade::new(name, gains(g), &cfg)
                    .map(|c| Box::new(c) as Box<dyn TrackerController>)
            })
        };
        let mut best = ((u64::MAX, f64::INFINITY), [0.0; 4]);
        for kp in [0.5, 1.0, 2.0, 4.0, 8.0] {
            for kvp in [1.0, 2.0, 4.0, 8.0, 16.0] {
                for kvi in [0.0, 1.0, 4.0] {
                    for kvd in [0.0, 0.05, 0.2] {
                        let g = [kp, kvp, kvi, kvd];
                        let s = score(g);
                        if better(s, best.0) {
                            best = (s, g);
                            println!(
                                "{name} grid {g:?}: terminated {} position {:.2} cm",
                                s.0, s.1
                            );
                        }
                    }
                }
            }
        }
        let (mut s, mut g) = best;
        let mut h = 0.5;
        while h > 0.06 {
            let mut moved = false;
            for axis in 0..4 {
                for factor in [1.0 + h, 1.0 / (1.0 + h)] {
                    if g[axis] == 0.0 {
                        continue;
                    }
                    let mut c = g;
                    c[axis] *= factor;
                    let cs = score(c);
                    if better(cs, s) {
                        (s, g, moved) = (cs, c, true);
                        println!(
                            "  refine {c:?}: terminated {} position {:.2} cm",
                            cs.0, cs.1
                        );
                    }
                }
            }
            if !moved {
                h /= 2.0;
            }
        }
        println!("{name} best: k_p, k_vp, k_vi, k_vd = {g:?}: {s:?}");
    }
}
