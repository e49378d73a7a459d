//! What the tracker's `default` references ask of the Crazyflie (docs/replanner.md, "The
//! `crazyflie` preset"): the envelope the replanner's `crazyflie` limits are taken from, and the
//! speed, acceleration and jerk the references reach, as percentiles over many references.
//!
//!     cargo run --release -p knotfly-experiments --bin crazyflie_envelope -- [REFERENCES 500] [SEED 1]

use knotfly_envs::bspline::Point;
use knotfly_envs::tracker::trajectories::random_trajectory;
use knotfly_envs::tracker::{FlightEnvelope, TrackerConfig};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// Samples of each reference's normalised time.
const SAMPLES: usize = 2000;

fn arg(at: usize, default: u64) -> u64 {
    match std::env::args().nth(at) {
        None => default,
        Some(text) => text.parse().unwrap_or_else(|_| {
            eprintln!("crazyflie_envelope: argument {at}: `{text}` is not a whole number");
            std::process::exit(2)
        }),
    }
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let at = ((values.len() - 1) as f64 * q).round() as usize;
    values[at]
}

fn main() {
    let references = arg(1, 500).max(1);
    let seed = arg(2, 1);
    let cfg = TrackerConfig::default_preset();
    let envelope = FlightEnvelope::of(&cfg.vehicle);
    let capped = envelope.with_tilt_limit(cfg.trajectory.tilt_limit);
    let kappa = cfg.trajectory.limit_fraction;
    println!(
        "tracker `default` envelope: c1 {:.3} m/s², c2 {:.4} 1/m, tilt cap {:?} rad, κ {kappa}",
        envelope.c1, envelope.c2, cfg.trajectory.tilt_limit
    );
    println!(
        "capped c1 {:.3} m/s²; speed where κ(c1' − c2 v²) = 0: {:.2} m/s",
        capped.c1,
        capped.max_forward_speed()
    );
    for v in [1.0, 1.5, 2.0, 2.5, 3.0] {
        println!(
            "  at {v} m/s: κ(c1' − c2 v²) = {:.3} m/s²",
            kappa * capped.max_acceleration(v)
        );
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut peak_v, mut mean_v, mut peak_a, mut peak_j) = (vec![], vec![], vec![], vec![]);
    for _ in 0..references {
        let Ok(reference) = random_trajectory(&cfg.trajectory, &envelope, &mut rng) else {
            continue;
        };
        let mut d = [Point::zeros(); 4];
        let (mut v_max, mut v_sum, mut a_max, mut j_max) = (0.0f64, 0.0, 0.0f64, 0.0f64);
        for k in 0..=SAMPLES {
            if reference
                .path
                .state_at(k as f64 / SAMPLES as f64, &mut d)
                .is_err()
            {
                continue;
            }
            v_max = v_max.max(d[1].norm());
            v_sum += d[1].norm();
            a_max = a_max.max(d[2].norm());
            j_max = j_max.max(d[3].norm());
        }
        peak_v.push(v_max);
        mean_v.push(v_sum / (SAMPLES + 1) as f64);
        peak_a.push(a_max);
        peak_j.push(j_max);
    }
    println!(
        "{} references of seed {seed}: percentiles 10 / 50 / 90",
        peak_v.len()
    );
    for (name, values) in [
        ("mean speed (m/s)", &mut mean_v),
        ("peak speed (m/s)", &mut peak_v),
        ("peak acceleration (m/s²)", &mut peak_a),
        ("peak jerk (m/s³)", &mut peak_j),
    ] {
        println!(
            "| {name} | {:.2} | {:.2} | {:.2} |",
            percentile(values, 0.1),
            percentile(values, 0.5),
            percentile(values, 0.9)
        );
    }
}
