//! One replan as a flight stack runs it (thesis Alg. 4): detect a conflict on the remaining
//! plan → insert the knot ū → let a [`Relocator`] move the control point(s) (a repair relocator
//! only where the check rejects the action origin, [`Relocator::repairs`]) → build the new
//! spline → check it against every constraint (3.40)–(3.45) and every sensed obstacle on the
//! modified interval ([`Decision::score_plan`]: each knot span of that spline is proved
//! feasible from its Bézier hulls, or checked at every constraint sample). A plan is only ever
//! returned when that check accepts it; otherwise the caller gets the unchanged plan and the
//! reason. (The check is of the returned spline, not of a prediction: [`Decision::evaluate`]'s
//! fast scoring, which searches use, is not consulted.)
//!
//! The new plan differs from the old one only on the modified interval (local support), which
//! starts no earlier than u0 + δ (safety rule 3.33): the vehicle's next δ seconds never change.
//! One call handles the first conflict along the plan; call again (as the closed-loop
//! [`super::fly`] does on its next sensing tick) until the outcome is [`ReplanOutcome::Clear`].

use super::conflict::{CONFLICT_GROUP_RADIUS, conflict_group_on};
use super::relocator::{Candidates, Relocator};
use super::{
    Decision, DecisionError, DecisionKind, Evaluation, ReplannerConfig, Verdict, observation,
};
use crate::bspline::{Point, SplineError, SplineEvaluator, Trajectory};
use crate::forest::Obstacle;

/// Longest plan [`replan`] accepts, seconds. Constraint samples are at most 5 ms apart, so
/// this bounds the work of one call (about 1.5 million samples at the very worst).
pub const MAX_PLAN_DURATION_S: f64 = 3600.0;

/// Input that [`replan`] refuses, before doing anything.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplanError {
    #[error("u_now = {u} is not a normalised time in [0, 1]")]
    TimeOutOfRange { u: f64 },
    #[error(
        "sensed obstacle {index} (centre ({x}, {y}), radius {radius}) is not a finite disc with radius ≥ 0"
    )]
    Obstacle {
        index: usize,
        x: f64,
        y: f64,
        radius: f64,
    },
    #[error("the plan lasts {duration} s; at most {MAX_PLAN_DURATION_S} s is supported")]
    PlanTooLong { duration: f64 },
    #[error("the plan cannot be replanned: {0}")]
    Decision(DecisionError),
    #[error("the plan cannot be evaluated: {0}")]
    Spline(#[from] SplineError),
}

impl From<DecisionError> for ReplanError {
    fn from(e: DecisionError) -> Self {
        match e {
            DecisionError::Spline(s) => ReplanError::Spline(s),
            other => ReplanError::Decision(other),
        }
    }
}

/// What a relocator proposed for a decision, and how it scored.
#[derive(Debug, Clone, PartialEq)]
pub struct Relocation {
    /// The inserted knot ū.
    pub inserted_knot: f64,
    /// Indices of the relocated control points in the spline after insertion.
    pub moved: Vec<usize>,
    /// The relocator's action (vehicle frame, before clipping).
    pub action: Vec<f32>,
    /// The world-frame displacement of each moved control point.
    pub displacements: Vec<Point>,
    /// The check of the relocated spline ([`Decision::score_plan`]): verdict, agility cost
    /// (3.39), clearance margin (m) and limits margin (normalised slack of the tightest dynamic
    /// limit), both margins conservative. A rejected relocation's check stopped at its first
    /// broken constraint: only its verdict is complete.
    pub evaluation: Evaluation,
    /// How many of the relocator's candidates were checked ([`Relocator::candidates`]); 0 when
    /// a repair relocator was not asked (the action origin passed).
    pub candidates_checked: usize,
}

/// Why no new plan was returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// No control point may move: every candidate's support starts before u0 + δ (3.33).
    SafetyRule,
    /// The relocated plan breaks this constraint.
    Constraint(Verdict),
}

impl Rejection {
    pub fn name(self) -> &'static str {
        match self {
            Rejection::SafetyRule => "safety_rule",
            Rejection::Constraint(v) => v.name(),
        }
    }
}

/// The result of one [`replan`].
#[derive(Debug, Clone, PartialEq)]
pub enum ReplanOutcome {
    /// The remaining plan enters no sensed obstacle's inflated disc: keep flying it.
    Clear,
    /// A new plan that passed every check.
    Replanned {
        plan: Trajectory,
        relocation: Relocation,
    },
    /// No feasible relocation was found: the plan is returned unchanged, with the reason and,
    /// when a relocation was tried, what it was.
    NoFeasibleRelocation {
        plan: Trajectory,
        rejection: Rejection,
        relocation: Option<Relocation>,
    },
}

impl ReplanOutcome {
    /// The plan to fly on: the new one, or the unchanged one (`None` when clear).
    pub fn plan(&self) -> Option<&Trajectory> {
        match self {
            ReplanOutcome::Clear => None,
            ReplanOutcome::Replanned { plan, .. }
            | ReplanOutcome::NoFeasibleRelocation { plan, .. } => Some(plan),
        }
    }
}

/// Replans `plan` at normalised time `u0` against the obstacles sensed so far. `observation`
/// is scratch space for the relocator's input (resized as needed, so a caller can reuse it).
pub fn replan(
    cfg: &ReplannerConfig,
    plan: &Trajectory,
    u0: f64,
    sensed: &[Obstacle],
    relocator: &mut dyn Relocator,
    observation: &mut Vec<f32>,
) -> Result<ReplanOutcome, ReplanError> {
    check_request(plan, u0, sensed)?;
    // Detection and the decision's set-up share the plan's span polynomials.
    let mut curve = SplineEvaluator::new(&plan.spline);
    let group = conflict_group_on(
        &mut curve,
        plan,
        u0,
        sensed,
        cfg.clearance(),
        cfg.samples_per_span,
        CONFLICT_GROUP_RADIUS,
    )?;
    if group.is_empty() {
        return Ok(ReplanOutcome::Clear);
    }
    let unchanged = |rejection, relocation| ReplanOutcome::NoFeasibleRelocation {
        plan: plan.clone(),
        rejection,
        relocation,
    };
    let decision = match Decision::build(&mut curve, plan, u0, sensed, &group, cfg, None) {
        Ok(d) => d,
        Err(DecisionError::NoSafeControlPoint | DecisionError::SafetyRule { .. }) => {
            return Ok(unchanged(Rejection::SafetyRule, None));
        }
        Err(e) => return Err(e.into()),
    };
    // A repair relocator is asked only where the check rejects the action origin.
    let origin = if relocator.repairs() {
        Some(decision.origin_check()?).filter(|(_, e)| e.is_feasible())
    } else {
        None
    };
    // The knot decision's lengths, whatever decision the preset trains and serves.
    let knot = DecisionKind::Knot;
    let (action, new_plan, evaluation, candidates_checked) = match origin {
        Some((plan, evaluation)) => (vec![0.0; cfg.action_dim_in(knot)], plan, evaluation, 0),
        None => {
            observation.resize(cfg.observation_dim_in(knot), 0.0);
            observation::write(&decision, cfg, observation);
            let candidates = relocator.candidates(&decision, observation);
            check_candidates(&decision, candidates)?
        }
    };
    let displacements = decision.displacements(&action);
    let relocation = Relocation {
        inserted_knot: decision.u_bar,
        moved: decision.moved.clone(),
        action,
        displacements,
        evaluation,
        candidates_checked,
    };
    if !evaluation.is_feasible() {
        return Ok(unchanged(
            Rejection::Constraint(evaluation.verdict),
            Some(relocation),
        ));
    }
    Ok(ReplanOutcome::Replanned {
        plan: new_plan,
        relocation,
    })
}

/// Refuses what no replan can work on: a time outside [0, 1], an obstacle that is not a finite
/// disc, a plan longer than [`MAX_PLAN_DURATION_S`].
pub(crate) fn check_request(
    plan: &Trajectory,
    u0: f64,
    sensed: &[Obstacle],
) -> Result<(), ReplanError> {
    if !(0.0..=1.0).contains(&u0) {
        return Err(ReplanError::TimeOutOfRange { u: u0 });
    }
    if let Some((index, o)) = sensed.iter().enumerate().find(|(_, o)| !o.is_valid()) {
        return Err(ReplanError::Obstacle {
            index,
            x: o.center.x,
            y: o.center.y,
            radius: o.radius,
        });
    }
    if plan.duration() > MAX_PLAN_DURATION_S {
        return Err(ReplanError::PlanTooLong {
            duration: plan.duration(),
        });
    }
    Ok(())
}

/// Checks `candidates` in order with the exact check ([`Decision::score_plan`]) and returns the
/// best that passes by their ranking (the first of equals), with its plan, its check and how many
/// were checked. Checking stops early at a passing candidate whose safety margin reaches the stop
/// margin. When none passes, the first candidate's Newton repair is checked as one more
/// ([`Candidates::newton_steps`]); when that fails too, the first candidate is returned.
fn check_candidates(
    decision: &Decision,
    candidates: Candidates,
) -> Result<(Vec<f32>, Trajectory, Evaluation, usize), DecisionError> {
    type Checked = (Vec<f32>, Trajectory, Evaluation);
    let check = |action: Vec<f32>| -> Result<Checked, DecisionError> {
        let plan = decision.apply(&decision.displacements(&action))?;
        let evaluation = decision.score_plan(&plan)?;
        Ok((action, plan, evaluation))
    };
    let (mut best, mut first): (Option<(Checked, f64)>, Option<Checked>) = (None, None);
    let mut checked = 0;
    for action in candidates.actions {
        checked += 1;
        let candidate = check(action)?;
        let evaluation = candidate.2;
        if !evaluation.is_feasible() {
            if checked == 1 {
                first = Some(candidate);
            }
            continue;
        }
        let score = candidates.ranking.score(&evaluation);
        let stop = candidates
            .stop_margin
            .is_some_and(|m| evaluation.safety_margin() >= m);
        if best.as_ref().is_none_or(|(_, s)| score > *s) {
            best = Some((candidate, score));
        }
        if stop {
            break;
        }
    }
    if let Some((candidate, _)) = best {
        return Ok((candidate.0, candidate.1, candidate.2, checked));
    }
    let first = first.ok_or(DecisionError::NoCandidates)?;
    if candidates.newton_steps > 0 {
        let start = decision.displacements(&first.0);
        // The repair is a proposal and its action is clipped to the bound like any other; a
        // repair that cannot be built or scored proposes nothing.
        let repaired = decision.newton_repair(&start, candidates.newton_steps);
        if let Ok(repaired) = repaired {
            checked += 1;
            let candidate = check(decision.action_for(&repaired))?;
            if candidate.2.is_feasible() {
                return Ok((candidate.0, candidate.1, candidate.2, checked));
            }
        }
    }
    Ok((first.0, first.1, first.2, checked))
}
