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
//!
//! A *repair* policy (beyond the thesis; docs/replanner.md, "Trained policies") acts only where the check
//! rejects the action origin, and sees after these slots how the origin scored and how each
//! score moves with each action component ([`write_repair`]):
//!
//! | slots | content | scale |
//! |---|---|---|
//! | 0–2 | the origin's clearance margin, limits margin, constraint excess ([`super::Evaluation`]) | / 0.1 m, / 0.1, / 1; clipped to ±5, ±5, [0, 5] |
//! | 3 | 1 if the check accepts the origin, else 0 | |
//! | 4 + 3k … | per action component k: the slope of each of the three (as scaled and clipped) per unit of action ([`super::Decision::sensitivities`], on every [`REPAIR_STRIDE`]-th constraint sample) | clipped to ±50, / 10 |

use super::{Decision, DecisionError, ReplannerConfig, Verdict};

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

/// Slots of the repair block ([`write_repair`]) for `action_dim` action components.
pub fn repair_dimension(action_dim: usize) -> usize {
    REPAIR_HEAD + 3 * action_dim
}

/// Slots before the repair block's slopes.
const REPAIR_HEAD: usize = 4;

/// Each score of the repair block: its unit, and the range it is clipped to, in that unit.
const REPAIR_SCORES: [(f64, f64, f64); 3] = [(0.1, -5.0, 5.0), (0.1, -5.0, 5.0), (1.0, 0.0, 5.0)];

/// The repair block's scores and slopes come from every this-many-th constraint sample
/// ([`Decision::sensitivities`]): a summary for the policy, four times cheaper than all of them,
/// while the check a plan is returned on still samples every one.
pub const REPAIR_STRIDE: usize = 8;

/// Writes the repair block of `decision` into `out` (length [`repair_dimension`]): the action
/// origin's scores and their slopes ([`Decision::sensitivities`] at stride [`REPAIR_STRIDE`]).
/// A score's slope is zero where its clip holds it; components beyond the moved points (near the
/// goal) stay zero. Fails only when the origin's plan cannot be built.
pub fn write_repair(decision: &Decision, out: &mut [f32]) -> Result<(), DecisionError> {
    let origin = decision.sensitivities(decision.action_origin(), REPAIR_STRIDE)?;
    out.fill(0.0);
    let mut clipped = [false; 3];
    for (k, (value, (unit, lo, hi))) in origin.scores.into_iter().zip(REPAIR_SCORES).enumerate() {
        let scaled = value / unit;
        clipped[k] = !(lo < scaled && scaled < hi);
        out[k] = scaled.clamp(lo, hi) as f32;
    }
    out[3] = if origin.verdict == Verdict::Accepted {
        1.0
    } else {
        0.0
    };
    let f = &decision.frame;
    let bound = decision.action_bound();
    let slopes = out[REPAIR_HEAD..].chunks_exact_mut(3);
    let axes = origin
        .gradients
        .iter()
        .flat_map(|g| [f.forward, f.left()].map(|axis| (g, axis)));
    for (slot, (gradients, axis)) in slopes.zip(axes) {
        for (k, (o, (unit, _, _))) in slot.iter_mut().zip(REPAIR_SCORES).enumerate() {
            if !clipped[k] {
                let slope = bound * gradients[k].dot(&axis) / unit;
                *o = (slope.clamp(-50.0, 50.0) / 10.0) as f32;
            }
        }
    }
    Ok(())
}
