//! What the policy sees of a decision (3.38), in the vehicle frame (origin at p(u0), x along the
//! velocity) and scaled to O(1):
//!
//! | slots | content | scale |
//! |---|---|---|
//! | 0 | speed ‖p′(u0)‖ (the velocity is (speed, 0) in this frame) | / v_max |
//! | 1–2 | acceleration p″(u0) | / a_max |
//! | 3–4 | p_so, the conflicting obstacle(s)' centre | / sensor range |
//! | 5 | its radius plus the clearance r_vehicle + d_safe | / 1 m |
//! | 6 | time to ū, (ū − u0)·T | / (range / v_cruise) |
//! | 7–8 | the action's origin, averaged over the moved points (zero, the push-away or the smooth push) | / 1 m |
//! | 9 + 3j … | per relocated control point j: position, then support start time − t0 (zero for slots beyond the points that move) | / range, / (range / v_cruise) |
//! | then 4 per slot | the other sensed obstacles nearest the vehicle: x, y, radius + clearance, mask (1 = present) | / range, / range, / 1 m |
//!
//! p(u0) is the frame's origin, so it is not repeated. Missing obstacles are zero with mask 0.

use super::{Decision, ReplannerConfig};

/// Slots before the per-point entries.
const HEAD: usize = 9;

/// Observation length for a configuration.
pub fn dimension(cfg: &ReplannerConfig) -> usize {
    HEAD + 3 * cfg.relocated_points + 4 * cfg.observed_obstacles
}

/// Writes the observation of `decision` into `out` (length [`dimension`]).
pub fn write(decision: &Decision, cfg: &ReplannerConfig, out: &mut [f32]) {
    out.fill(0.0);
    let f = &decision.frame;
    let range = cfg.sensor.range;
    let horizon = range / cfg.v_cruise;
    let t = decision.inserted.duration();
    let acc = f.vector_to_local(decision.state[2]);
    let target = f.to_local(decision.target);
    let origins = decision.action_origin();
    let mean_origin = origins.iter().sum::<crate::bspline::Point>() / origins.len().max(1) as f64;
    let origin = f.vector_to_local(mean_origin);
    let head: [f64; HEAD] = [
        decision.state[1].norm() / cfg.v_max,
        acc.x / cfg.a_max,
        acc.y / cfg.a_max,
        target.x / range,
        target.y / range,
        decision.target_radius + cfg.clearance(),
        (decision.u_bar - decision.u0) * t / horizon,
        origin.x,
        origin.y,
    ];
    let mut k = 0;
    let mut push = |v: f64, out: &mut [f32]| {
        if k < out.len() {
            out[k] = v as f32;
        }
        k += 1;
    };
    for v in head {
        push(v, out);
    }
    let spline = &decision.inserted.spline;
    for &i in &decision.moved {
        let q = f.to_local(spline.control_points()[i]);
        push(q.x / range, out);
        push(q.y / range, out);
        push((spline.knots()[i] - decision.u0) * t / horizon, out);
    }
    // Fewer points move than configured only near the goal ([`super::decision::choose_moved`]):
    // their slots stay zero.
    for _ in 3 * decision.moved.len()..3 * cfg.relocated_points {
        push(0.0, out);
    }
    let mut others: Vec<_> = decision
        .sensed
        .iter()
        .map(|o| (f.to_local(o.center), o.radius))
        .filter(|(c, _)| (c - target).norm() > 1e-9)
        .collect();
    others.sort_by(|a, b| a.0.norm().total_cmp(&b.0.norm()));
    for (c, r) in others.into_iter().take(cfg.observed_obstacles) {
        push(c.x / range, out);
        push(c.y / range, out);
        push(r + cfg.clearance(), out);
        push(1.0, out);
    }
}
