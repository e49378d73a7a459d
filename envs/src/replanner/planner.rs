//! Plan-level replanning (beyond the thesis, SPEC §13): a [`Planner`] returns whole new plans
//! for the remaining flight instead of one knot decision's action. [`replan_with`] checks each
//! one as the knot decision's plans are checked, and flies the first that passes:
//!
//! * the plan before u0 + δ never changes (3.33): the candidate equals the current plan on
//!   [u0, u0 + δ/T] ([`same_curve_on`]), and keeps its duration and degree;
//! * from u0 + δ/T to its end, the candidate meets every dynamic limit (3.41)–(3.45) and the
//!   clearance (3.40) from every known obstacle at every constraint sample ([`check_plan_level`]).
//!
//! The knot decision ([`super::replan`]) and its relocators stay as they are; a flight takes one
//! or the other ([`super::flight::fly_planner`]).

use super::conflict::{CONFLICT_GROUP_RADIUS, conflict_group, span_samples};
use super::constraints::plan_yaw;
use super::replan::{Rejection, ReplanError, check_request};
use super::score::{Scorer, obstacles_near};
use super::{Evaluation, ReplannerConfig, Verdict};
use crate::bspline::{BSpline, SplineError, SplineEvaluator, Trajectory, bounding_box};
use crate::forest::Obstacle;

/// Largest distance between two curves that [`same_curve_on`] calls the same, metres: far above
/// the rounding of knot insertion on a plan tens of metres long, far below anything flown.
pub const SAME_CURVE_TOLERANCE_M: f64 = 1e-9;

/// What a [`Planner`] is asked to replan.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    pub cfg: &'a ReplannerConfig,
    /// The current plan.
    pub plan: &'a Trajectory,
    /// The current normalised time: nothing before u0 + δ/T may change.
    pub u0: f64,
    /// Every obstacle known (sensed so far, or the whole forest for a planner that knows it).
    pub known: &'a [Obstacle],
    /// The conflict that triggered the replan: indices into `known`, the first obstacle met
    /// along the plan and those within [`CONFLICT_GROUP_RADIUS`] of it.
    pub group: &'a [usize],
}

impl PlanRequest<'_> {
    /// u0 + δ/T: the first normalised time a new plan may differ at (3.33).
    pub fn earliest_change(&self) -> f64 {
        (self.u0 + self.cfg.latency_budget_s / self.plan.duration()).min(1.0)
    }
}

/// Anything that replans the whole remaining flight at once.
pub trait Planner {
    /// Candidate plans for `request`, in the order the replan checks them; the first that passes
    /// flies. Each must keep the plan's degree and duration and leave it unchanged before
    /// [`PlanRequest::earliest_change`]. An empty list means the planner found nothing.
    fn plans(&mut self, request: &PlanRequest<'_>) -> Vec<Trajectory>;

    /// Candidate plans for the same request, checked only when every plan of the last
    /// [`Planner::plans`] call was rejected: for a planner whose later candidates cost more than
    /// a check, so that it builds them only where they are needed. None by default.
    fn fallback(&mut self, _request: &PlanRequest<'_>) -> Vec<Trajectory> {
        Vec::new()
    }

    /// What the last [`Planner::plans`] call's search did, for a planner that counts it (a
    /// sampling planner's samples to its first feasible plan); `None` by default.
    fn last_search(&self) -> Option<PlanSearch> {
        None
    }
}

/// What one sampling planner's search did ([`Planner::last_search`]): the flight records it
/// with the replan, and `eval` reports its distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSearch {
    /// Samples drawn in all.
    pub samples: usize,
    /// Nodes of the tree (or states kept) at the end.
    pub nodes: usize,
    /// Samples drawn when the first plan that passes the plan-level check was found; `None`
    /// when none was.
    pub first_feasible_samples: Option<usize>,
    /// Wall time from the search's start to that plan, microseconds (measured, never used to
    /// decide anything).
    pub first_feasible_us: Option<f64>,
}

/// An accepted plan-level replan, or the best of the rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReplan {
    /// The knots of the new plan that the current one does not have (empty when none, or when
    /// the new plan's knots are not a superset of the current ones).
    pub inserted_knots: Vec<f64>,
    /// Indices (in the new plan) of the control points that changed ([`changed_points`]).
    pub moved: Vec<usize>,
    /// The check of the new plan from u0 + δ/T to its end: verdict, agility cost (3.39) over
    /// the changed interval, clearance and limits margins.
    pub evaluation: Evaluation,
    /// How many candidate plans were checked.
    pub candidates_checked: usize,
}

/// The result of one [`replan_with`].
#[derive(Debug, Clone, PartialEq)]
pub enum PlanOutcome {
    /// The remaining plan enters no known obstacle's inflated disc.
    Clear,
    /// A new plan that passed every check.
    Replanned {
        plan: Trajectory,
        replan: PlanReplan,
    },
    /// No candidate passed: the plan stays, with the first candidate's rejection (`None` when
    /// the planner proposed nothing).
    NoFeasiblePlan {
        rejection: Option<Rejection>,
        replan: Option<PlanReplan>,
    },
}

/// Replans `plan` at normalised time `u0` against the `known` obstacles with `planner`: detects
/// the first conflict group on the remaining plan, asks the planner, and checks its candidates
/// in order ([`check_plan_level`]), then its [`Planner::fallback`]'s when every one is
/// rejected.
pub fn replan_with(
    cfg: &ReplannerConfig,
    plan: &Trajectory,
    u0: f64,
    known: &[Obstacle],
    planner: &mut dyn Planner,
) -> Result<PlanOutcome, ReplanError> {
    check_request(plan, u0, known)?;
    let group = conflict_group(
        plan,
        u0,
        known,
        cfg.clearance(),
        cfg.samples_per_span,
        CONFLICT_GROUP_RADIUS,
    )?;
    if group.is_empty() {
        return Ok(PlanOutcome::Clear);
    }
    let request = PlanRequest {
        cfg,
        plan,
        u0,
        known,
        group: &group,
    };
    let mut first: Option<(Rejection, PlanReplan)> = None;
    let mut checked = 0;
    for round in 0..2 {
        let candidates = match round {
            0 => planner.plans(&request),
            _ => planner.fallback(&request),
        };
        for candidate in candidates {
            checked += 1;
            if let Some(accepted) =
                check_candidate(cfg, plan, u0, known, candidate, checked, &mut first)?
            {
                return Ok(accepted);
            }
        }
    }
    Ok(match first {
        Some((rejection, replan)) => PlanOutcome::NoFeasiblePlan {
            rejection: Some(rejection),
            replan: Some(replan),
        },
        None => PlanOutcome::NoFeasiblePlan {
            rejection: None,
            replan: None,
        },
    })
}

/// Checks one of [`replan_with`]'s candidates (the `checked`-th): the replan when it passes,
/// else `None`, keeping the first rejection in `first`.
fn check_candidate(
    cfg: &ReplannerConfig,
    plan: &Trajectory,
    u0: f64,
    known: &[Obstacle],
    candidate: Trajectory,
    checked: usize,
    first: &mut Option<(Rejection, PlanReplan)>,
) -> Result<Option<PlanOutcome>, ReplanError> {
    let moved = changed_points(&plan.spline, &candidate.spline)?;
    let (rejection, evaluation) = match check_changed(cfg, plan, &candidate, u0, known, &moved)? {
        Ok(evaluation) => (None, evaluation),
        Err((rejection, evaluation)) => (Some(rejection), evaluation),
    };
    let replan = PlanReplan {
        inserted_knots: inserted_knots(&plan.spline, &candidate.spline),
        moved,
        evaluation,
        candidates_checked: checked,
    };
    match rejection {
        None => {
            return Ok(Some(PlanOutcome::Replanned {
                plan: candidate,
                replan,
            }));
        }
        Some(r) if first.is_none() => *first = Some((r, replan)),
        Some(_) => {}
    }
    Ok(None)
}

/// The exact check of a plan-level replan: `after` keeps `before`'s degree and duration and
/// equals it on [u0, u0 + δ/T] (else [`Rejection::SafetyRule`]), and from u0 + δ/T to its end
/// meets every limit and the clearance from `known` at every constraint sample (each knot span
/// of `after` sampled as [`span_samples`] says, the end included). Returns the evaluation over
/// that interval (the agility cost over the changed control points' supports), or the rejection
/// with the evaluation so far.
#[allow(clippy::type_complexity)]
pub fn check_plan_level(
    cfg: &ReplannerConfig,
    before: &Trajectory,
    after: &Trajectory,
    u0: f64,
    known: &[Obstacle],
) -> Result<Result<Evaluation, (Rejection, Evaluation)>, SplineError> {
    let changed = changed_points(&before.spline, &after.spline)?;
    check_changed(cfg, before, after, u0, known, &changed)
}

/// [`check_plan_level`] with the control points that changed already found
/// ([`changed_points`]).
#[allow(clippy::type_complexity)]
fn check_changed(
    cfg: &ReplannerConfig,
    before: &Trajectory,
    after: &Trajectory,
    u0: f64,
    known: &[Obstacle],
    changed: &[usize],
) -> Result<Result<Evaluation, (Rejection, Evaluation)>, SplineError> {
    let limits = cfg.limits();
    let mut scorer = Scorer::new(&limits, &cfg.agility, plan_yaw(after)?);
    let earliest = (u0 + cfg.latency_budget_s / before.duration()).min(1.0);
    if after.duration() != before.duration()
        || after.spline.degree() != before.spline.degree()
        || !same_curve_on(&before.spline, &after.spline, (u0, earliest))?
    {
        return Ok(Err((Rejection::SafetyRule, scorer.finish())));
    }
    let (cost_from, cost_to) = changed_interval(&after.spline, changed);
    let t = after.duration();
    let scale = [1.0, 1.0 / t, 1.0 / (t * t), 1.0 / (t * t * t)];
    let mut curve = SplineEvaluator::new(&after.spline);
    let mut nearby = Vec::new();
    let p = after.spline.degree();
    let spans: Vec<(usize, f64, f64)> = after.spline.spans().filter(|s| s.2 > earliest).collect();
    for (i, &(k, a, b)) in spans.iter().enumerate() {
        let a = a.max(earliest);
        let count = span_samples(after, a, b, cfg.samples_per_span);
        let h = (b - a) / count as f64;
        let hull = bounding_box(&after.spline.control_points()[k - p..=k]);
        obstacles_near(known, limits.clearance, hull, &mut nearby);
        // What the span's bounds prove (for the whole span, so for every sample of it) is not
        // sampled: the verdict and the excess are those of sampling it, and a straight,
        // unchanged span far from every obstacle costs one proof.
        let bounds = scorer.span_bounds(curve.span(k)?, t);
        let clear = scorer.certify_clearance(&bounds, &nearby);
        let dynamic = scorer.certify_dynamics(&bounds);
        if clear && dynamic && (b <= cost_from || a > cost_to) {
            continue;
        }
        // The last span's end is a sample too.
        let last = if i + 1 == spans.len() {
            count
        } else {
            count - 1
        };
        for s in 0..=last {
            let u = if s == count { b } else { a + h * s as f64 };
            // The agility cost (3.39) over the changed interval: each sample weighted by its
            // step (the plan's last sample ends it and weighs nothing).
            let costed = u >= cost_from && u <= cost_to && s < count;
            if clear && dynamic && !costed {
                continue;
            }
            let mut d = curve.derivatives(u)?;
            for (dk, sk) in d.iter_mut().zip(scale) {
                *dk *= sk;
            }
            match (clear, dynamic) {
                (true, true) => {}
                (true, false) => scorer.dynamics(d[1], d[2], d[3]),
                (false, true) => scorer.clearance(d[0], &nearby),
                (false, false) => scorer.constrain(&d, &nearby),
            }
            if costed {
                scorer.integrate(h * t, d[2], d[3]);
            }
        }
    }
    let evaluation = scorer.finish();
    Ok(if evaluation.verdict == Verdict::Accepted {
        Ok(evaluation)
    } else {
        Err((Rejection::Constraint(evaluation.verdict), evaluation))
    })
}

/// Whether splines `a` and `b` (of one degree p) trace the same curve on [from, to] within
/// [`SAME_CURVE_TOLERANCE_M`]: on each piece between consecutive knots of either, both are
/// polynomials of degree ≤ p, so agreeing at p + 1 distinct points of the piece means agreeing on
/// all of it (and in every derivative).
pub fn same_curve_on(
    a: &BSpline,
    b: &BSpline,
    (from, to): (f64, f64),
) -> Result<bool, SplineError> {
    let p = a.degree().max(b.degree());
    let mut breaks: Vec<f64> = a
        .knots()
        .iter()
        .chain(b.knots())
        .copied()
        .filter(|&u| u > from && u < to)
        .collect();
    breaks.push(from);
    breaks.push(to);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup();
    let (mut ca, mut cb) = (SplineEvaluator::new(a), SplineEvaluator::new(b));
    for w in breaks.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        // Interior points of the piece, so that each spline evaluates its polynomial there.
        for s in 1..=p + 1 {
            let u = lo + (hi - lo) * s as f64 / (p + 2) as f64;
            if (ca.point(u)? - cb.point(u)?).norm() > SAME_CURVE_TOLERANCE_M {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// The knots of `after` that `before` does not have (counting multiplicity); empty when some
/// knot of `before` is missing from `after` (the new plan is then not a refinement of the old).
pub fn inserted_knots(before: &BSpline, after: &BSpline) -> Vec<f64> {
    let mut extra = Vec::new();
    let mut old = before.knots().iter().peekable();
    for &u in after.knots() {
        match old.peek() {
            Some(&&v) if v == u => {
                old.next();
            }
            _ => extra.push(u),
        }
    }
    if old.next().is_some() {
        return Vec::new();
    }
    extra
}

/// Indices of the control points of `after` that differ from `before` refined by the knots
/// `after` adds ([`inserted_knots`], by Boehm's algorithm, which does not change the curve): the
/// points a plan-level replan moved. When `after` is not a refinement of `before`, every index.
pub fn changed_points(before: &BSpline, after: &BSpline) -> Result<Vec<usize>, SplineError> {
    let extra = inserted_knots(before, after);
    let mut refined = before.clone();
    for &u in &extra {
        refined = refined.insert_knot(u)?;
    }
    if refined.knots() != after.knots() || refined.degree() != after.degree() {
        return Ok((0..after.len()).collect());
    }
    Ok(refined
        .control_points()
        .iter()
        .zip(after.control_points())
        .enumerate()
        .filter(|(_, (a, b))| (*a - *b).norm() > SAME_CURVE_TOLERANCE_M)
        .map(|(i, _)| i)
        .collect())
}

/// The union of the supports of control points `changed` of `spline` (where the curve may
/// differ), normalised time; an empty interval when none changed.
fn changed_interval(spline: &BSpline, changed: &[usize]) -> (f64, f64) {
    let (knots, p) = (spline.knots(), spline.degree());
    match (changed.first(), changed.last()) {
        (Some(&first), Some(&last)) => (knots[first], knots[last + p + 1]),
        _ => (1.0, 0.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bspline::Point;
    use crate::replanner::ReplannerPreset;

    /// Proposes fixed plans.
    struct Fixed(Vec<Trajectory>);
    impl Planner for Fixed {
        fn plans(&mut self, _: &PlanRequest<'_>) -> Vec<Trajectory> {
            self.0.clone()
        }
    }

    /// A straight 30 m plan, an obstacle on it 15 m ahead, and u0 = 0.1.
    fn scene() -> (ReplannerConfig, Trajectory, Vec<Obstacle>, f64) {
        let cfg = ReplannerPreset::Default.config();
        let spline = BSpline::straight_line(
            cfg.degree,
            cfg.control_point_count(30.0),
            Point::new(0.0, 0.0),
            Point::new(30.0, 0.0),
        )
        .unwrap();
        let plan = Trajectory::new(spline, 30.0 / cfg.v_cruise).unwrap();
        (cfg, plan, vec![Obstacle::new(15.0, 0.1, 0.3)], 0.1)
    }

    /// Proposes `first`, and `later` as its fallback, counting how often that is asked for.
    struct WithFallback {
        first: Vec<Trajectory>,
        later: Vec<Trajectory>,
        asked: usize,
    }
    impl Planner for WithFallback {
        fn plans(&mut self, _: &PlanRequest<'_>) -> Vec<Trajectory> {
            self.first.clone()
        }
        fn fallback(&mut self, _: &PlanRequest<'_>) -> Vec<Trajectory> {
            self.asked += 1;
            self.later.clone()
        }
    }

    #[test]
    fn the_fallback_is_asked_for_only_when_every_plan_is_rejected() {
        use crate::replanner::horizon::HorizonDecision;
        use crate::replanner::horizon::decision::ACTION_DIM;
        let (cfg, plan, obstacles, u0) = scene();
        let request = PlanRequest {
            cfg: &cfg,
            plan: &plan,
            u0,
            known: &obstacles,
            group: &[0],
        };
        let (dodge, evaluation) = HorizonDecision::new(&request)
            .unwrap()
            .decide(&[0.0; ACTION_DIM])
            .unwrap();
        assert!(evaluation.is_feasible());
        let replanned =
            |planner: &mut WithFallback| match replan_with(&cfg, &plan, u0, &obstacles, planner)
                .unwrap()
            {
                PlanOutcome::Replanned { plan, replan } => (plan, replan.candidates_checked),
                other => panic!("expected a replan, got {other:?}"),
            };
        // The unchanged plan collides: the fallback's dodge flies, the second plan checked.
        let mut rejected_first = WithFallback {
            first: vec![plan.clone()],
            later: vec![dodge.clone()],
            asked: 0,
        };
        assert_eq!(replanned(&mut rejected_first), (dodge.clone(), 2));
        assert_eq!(rejected_first.asked, 1);
        // The dodge first: the fallback is never built.
        let mut accepted_first = WithFallback {
            first: vec![dodge.clone()],
            later: vec![plan.clone()],
            asked: 0,
        };
        assert_eq!(replanned(&mut accepted_first), (dodge, 1));
        assert_eq!(accepted_first.asked, 0);
    }

    #[test]
    fn a_plan_that_changes_before_u0_plus_delta_is_refused() {
        let (cfg, plan, obstacles, u0) = scene();
        // Every point moves 1 m aside except the start and the goal: the curve moves at u0 too.
        let mut moved = plan.spline.clone();
        for i in 1..moved.len() - 1 {
            moved.relocate(i, Point::new(0.0, 1.0)).unwrap();
        }
        let moved = Trajectory::new(moved, plan.duration()).unwrap();
        let outcome = replan_with(&cfg, &plan, u0, &obstacles, &mut Fixed(vec![moved])).unwrap();
        let PlanOutcome::NoFeasiblePlan { rejection, replan } = outcome else {
            panic!("accepted a plan that changes the next δ: {outcome:?}");
        };
        assert_eq!(rejection, Some(Rejection::SafetyRule));
        assert_eq!(replan.map(|r| r.candidates_checked), Some(1));
    }

    #[test]
    fn the_unchanged_plan_is_refused_for_its_collision_and_nothing_proposed_is_reported() {
        let (cfg, plan, obstacles, u0) = scene();
        let outcome = replan_with(&cfg, &plan, u0, &obstacles, &mut Fixed(vec![plan.clone()]));
        assert!(matches!(
            outcome.unwrap(),
            PlanOutcome::NoFeasiblePlan {
                rejection: Some(Rejection::Constraint(Verdict::Collision)),
                ..
            }
        ));
        let none = replan_with(&cfg, &plan, u0, &obstacles, &mut Fixed(Vec::new())).unwrap();
        assert_eq!(
            none,
            PlanOutcome::NoFeasiblePlan {
                rejection: None,
                replan: None
            }
        );
        let clear = replan_with(&cfg, &plan, u0, &[], &mut Fixed(Vec::new())).unwrap();
        assert_eq!(clear, PlanOutcome::Clear);
    }

    #[test]
    fn inserted_knots_and_changed_points_name_what_a_refinement_changed() {
        let (_, plan, _, _) = scene();
        let refined = plan
            .spline
            .insert_knot(0.37)
            .unwrap()
            .insert_knot(0.61)
            .unwrap();
        assert_eq!(inserted_knots(&plan.spline, &refined), vec![0.37, 0.61]);
        assert!(changed_points(&plan.spline, &refined).unwrap().is_empty());
        assert!(same_curve_on(&plan.spline, &refined, (0.0, 1.0)).unwrap());
        let mut moved = refined.clone();
        moved.relocate(9, Point::new(0.0, 0.5)).unwrap();
        assert_eq!(changed_points(&plan.spline, &moved).unwrap(), vec![9]);
        let (from, to) = moved.support(9).unwrap();
        assert!(same_curve_on(&plan.spline, &moved, (0.0, from)).unwrap());
        assert!(!same_curve_on(&plan.spline, &moved, (from, to)).unwrap());
        // A knot of the old plan missing from the new: nothing to call inserted, all changed.
        let other = BSpline::straight_line(6, 20, Point::new(0.0, 0.0), Point::new(30.0, 0.0));
        let other = other.unwrap();
        assert!(inserted_knots(&plan.spline, &other).is_empty());
        assert_eq!(
            changed_points(&plan.spline, &other).unwrap().len(),
            other.len()
        );
    }
}
