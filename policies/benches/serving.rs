//! Serving latency: `cargo bench -p knotfly-policies --bench serving`.
//!
//! * `inference/*`: one observation through a shipped policy on the fast path
//!   ([`FastPolicy::act_into`]); Burn's forward of the same networks, for scale, is
//!   `cargo bench -p knotfly-agents --bench inference` (this crate has no Burn).
//! * `replan/*`: a full [`Replanner::replan`] — detection, knot insertion, the policy (with the
//!   default policy-guided search, and alone), the new spline and its check — on the first
//!   conflicts of real forest flights (`default` preset, ρ = 0.1), cycling through them; then its
//!   stages one by one, to show where the time goes.
//! * `search/evaluate-candidate`: one candidate scored by the fast path a search uses
//!   ([`Decision::evaluate`], the decision's samples already built); `search/sensitivities`, the
//!   scores of the action origin with their gradients, what a repair policy sees
//!   ([`Decision::sensitivities`], from the relocated spline itself).
//! * `tracker/command`: one [`Tracker::command`] of each preset's shipped tracker
//!   (`tracker-default`, which calls the MPC it corrects, and `tracker-thesis`), of the shipped
//!   direct tracker (`tracker-direct`, the network alone on its last three observations) and of
//!   the constrained MPC alone on each preset (`mpc-default`, `mpc-thesis`).
//!
//! * `autopilot/*`: one [`Autopilot::step`] of the shipped stack (`crazyflie` replanner,
//!   `tracker-stack`, the default error budget) on the first conflicts of `crazyflie` flights:
//!   `step/no-replan` when nothing new is sensed, beside `parts/command`, the same command of
//!   the stack tracker alone; `step/replan` when the conflicting obstacles arrive, beside
//!   `parts/replan+command`, the same replan and command called directly. The differences are
//!   what the autopilot adds.
//!
//! Before criterion runs, the per-call replan latency distribution (p50, p99, max over every
//! scenario, repeated) is printed, since criterion reports means and medians of batches.

use criterion::{Criterion, criterion_group};
use knotfly_envs::bspline::Point;
use knotfly_envs::bspline::Trajectory;
use knotfly_envs::forest::Obstacle;
use knotfly_envs::replanner::conflict::conflict_group;
use knotfly_envs::replanner::flight::{CONFLICT_GROUP_RADIUS, Event, Flight};
use knotfly_envs::replanner::{
    Decision, Relocator, ReplanOutcome, ReplannerConfig, ReplannerPreset, observation,
};
use knotfly_envs::tracker::{RigidBodyState, TrackerEnv, TrackerPreset, TrackerTrajectory};
use knotfly_envs::{Env, seeding::derive};
use knotfly_policies::tracker::Mpc;
use knotfly_policies::{Autopilot, FastPolicy, Replanner, SearchSettings, Tracker, pretrained};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// A replan's inputs: the plan, the time and what the sensor has seen.
struct Scenario {
    plan: Trajectory,
    u0: f64,
    sensed: Vec<Obstacle>,
    group: Vec<usize>,
}

/// The first conflict of each of `flights` forest flights.
fn scenarios(cfg: &ReplannerConfig, flights: u64) -> Vec<Scenario> {
    (0..flights)
        .filter_map(|i| {
            let forest = cfg.sample_forest(&mut StdRng::seed_from_u64(derive(1, i)));
            let mut flight = Flight::new(cfg, &forest).ok()?;
            match flight.next_event().ok()? {
                Event::Conflict { sensed, group, .. } => Some(Scenario {
                    plan: flight.plan.clone(),
                    u0: flight.u,
                    sensed,
                    group,
                }),
                Event::Goal => None,
            }
        })
        .collect()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Per-call latency of `replan` over every scenario, `rounds` times.
fn print_latency_distribution(replanner: &mut Replanner, scenarios: &[Scenario], rounds: usize) {
    // Every call, and apart the calls that flew the action origin (for a repair policy, the
    // replans it was not asked on) and those that asked the relocator.
    let (mut all, mut origin, mut moved) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        for s in scenarios {
            let started = Instant::now();
            let outcome = replanner.replan(&s.plan, s.u0, &s.sensed);
            let micros = started.elapsed().as_secs_f64() * 1e6;
            let checked = match &outcome {
                Ok(ReplanOutcome::Replanned { relocation, .. })
                | Ok(ReplanOutcome::NoFeasibleRelocation {
                    relocation: Some(relocation),
                    ..
                }) => Some(relocation.candidates_checked),
                _ => None,
            };
            if let Some(checked) = checked {
                let group = if checked == 0 {
                    &mut origin
                } else {
                    &mut moved
                };
                group.push(micros);
            }
            all.push(micros);
            black_box(outcome).ok();
        }
    }
    let summary = |micros: &mut Vec<f64>| {
        micros.sort_by(f64::total_cmp);
        format!(
            "p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            percentile(micros, 0.5),
            percentile(micros, 0.99),
            micros[micros.len() - 1]
        )
    };
    let search = replanner
        .search()
        .map_or(String::new(), |s| format!(", K = {}", s.candidates));
    println!(
        "replan latency ({}{search}, {} scenarios × {rounds}): {}",
        replanner.name(),
        scenarios.len(),
        summary(&mut all)
    );
    if !origin.is_empty() && !moved.is_empty() {
        let share = origin.len() as f64 / (origin.len() + moved.len()) as f64;
        println!(
            "  origin flown ({:.0} % of the calls): {}; relocator asked: {}",
            100.0 * share,
            summary(&mut origin),
            summary(&mut moved)
        );
    }
}

fn inference(c: &mut Criterion) {
    for shipped in [
        pretrained::REPLANNER_DEFAULT,
        pretrained::TRACKER_DEFAULT,
        pretrained::TRACKER_THESIS,
        pretrained::TRACKER_DIRECT,
    ] {
        let Ok(checkpoint) = shipped.checkpoint() else {
            continue;
        };
        let mut fast = FastPolicy::new(&checkpoint);
        let observation: Vec<f32> = checkpoint
            .meta
            .observation_normalization
            .mean
            .iter()
            .map(|&m| m as f32)
            .collect();
        let mut action = vec![0.0; fast.action_dim()];
        c.bench_function(&format!("inference/fast/{}", shipped.name), |b| {
            b.iter(|| fast.act_into(black_box(&observation), &mut action))
        });
    }
}

fn replan(c: &mut Criterion) {
    let cfg = ReplannerPreset::Default.config();
    let scenarios = scenarios(&cfg, 200);
    let Ok(mut replanner) = Replanner::default_policy() else {
        return;
    };
    print_latency_distribution(&mut replanner, &scenarios, 20);
    if let Ok(mut alone) = Replanner::default_policy().and_then(|r| r.with_candidates(1)) {
        print_latency_distribution(&mut alone, &scenarios, 20);
    }
    print_latency_distribution(
        &mut Replanner::heuristic(ReplannerPreset::Default),
        &scenarios,
        20,
    );
    let mut k = 0;
    let mut next = || {
        k = (k + 1) % scenarios.len();
        &scenarios[k]
    };
    c.bench_function("replan/full/default-policy", |b| {
        b.iter(|| {
            let s = next();
            replanner.replan(&s.plan, s.u0, &s.sensed)
        })
    });
    c.bench_function("replan/stage/detect", |b| {
        b.iter(|| {
            let s = next();
            conflict_group(
                &s.plan,
                s.u0,
                &s.sensed,
                cfg.clearance(),
                cfg.samples_per_span,
                CONFLICT_GROUP_RADIUS,
            )
        })
    });
    c.bench_function("replan/stage/decision", |b| {
        b.iter(|| {
            let s = next();
            Decision::new(&s.plan, s.u0, &s.sensed, &s.group, &cfg)
        })
    });
    let decisions: Vec<Decision> = scenarios
        .iter()
        .filter_map(|s| Decision::new(&s.plan, s.u0, &s.sensed, &s.group, &cfg).ok())
        .collect();
    let Ok(mut policy) = pretrained::REPLANNER_DEFAULT
        .checkpoint()
        .map(|c| FastPolicy::new(&c))
    else {
        return;
    };
    let mut obs = vec![0.0f32; cfg.observation_dim()];
    let zero = vec![0.0f32; cfg.action_dim()];
    let mut j = 0;
    let mut next_decision = || {
        j = (j + 1) % decisions.len();
        &decisions[j]
    };
    c.bench_function("replan/stage/observe+act", |b| {
        b.iter(|| {
            let d = next_decision();
            observation::write(d, &cfg, &mut obs);
            policy.relocate(d, &obs)
        })
    });
    c.bench_function("replan/stage/apply+check", |b| {
        b.iter(|| {
            let d = next_decision();
            d.apply(&d.displacements(&zero))
                .and_then(|plan| d.score_plan(&plan))
        })
    });
    c.bench_function("search/evaluate-candidate", |b| {
        b.iter(|| {
            let d = next_decision();
            d.evaluate(&d.displacements(&zero))
        })
    });
    c.bench_function("search/sensitivities", |b| {
        b.iter(|| {
            let d = next_decision();
            d.sensitivities(d.action_origin(), observation::REPAIR_STRIDE)
        })
    });
}

fn tracker(c: &mut Criterion) {
    for preset in [TrackerPreset::Default, TrackerPreset::Thesis] {
        let Ok(mut tracker) = Tracker::default_policy_for(preset) else {
            continue;
        };
        let cfg = tracker.config().clone();
        let Ok(mut env) = TrackerEnv::new(cfg.clone(), 0) else {
            continue;
        };
        let mut obs = vec![0.0f32; cfg.observation_dim()];
        if env.reset(Some(1), &mut obs).is_err() {
            continue;
        }
        let (Some(trajectory), Some(s)) = (env.trajectory().cloned(), env.snapshot()) else {
            continue;
        };
        let name = pretrained::tracker(preset).name;
        c.bench_function(&format!("tracker/command/{name}"), |b| {
            b.iter(|| tracker.command(black_box(&s.body), &trajectory, s.time))
        });
        if let Some(shipped) = pretrained::tracker_direct(preset)
            && let Ok(mut direct) = Tracker::direct_policy()
        {
            c.bench_function(&format!("tracker/command/{}", shipped.name), |b| {
                b.iter(|| direct.command(black_box(&s.body), &trajectory, s.time))
            });
        }
        let Ok(controller) = Mpc::tuned(&cfg) else {
            continue;
        };
        if let Ok(mut mpc) = Tracker::new(cfg, controller) {
            c.bench_function(&format!("tracker/command/mpc-{preset}"), |b| {
                b.iter(|| mpc.command(black_box(&s.body), &trajectory, s.time))
            });
        }
    }
}

/// `eval stack`'s default error budget, metres (docs/stack.md).
const STACK_ERROR_BUDGET_M: f64 = 0.0205;

/// The vehicle exactly on `plan` at normalised time `u`: (time, state, the plan as reference).
fn on_plan(plan: &Trajectory, u: f64) -> Option<(f64, RigidBodyState, TrackerTrajectory)> {
    let reference = TrackerTrajectory::shifted(plan, Point::zeros(), 1.0).ok()?;
    let time = u * plan.duration();
    let r = reference.reference(time).ok()?;
    let mut body = RigidBodyState::at_rest(r.position);
    body.body_velocity = r.velocity;
    Some((time, body, reference))
}

fn autopilot(c: &mut Criterion) {
    let (Ok(mut autopilot), Ok(mut tracker)) = (
        Autopilot::shipped(STACK_ERROR_BUDGET_M),
        Tracker::stack_policy(),
    ) else {
        return;
    };
    let Ok(mut replanner) = Replanner::default_policy_for(ReplannerPreset::Crazyflie)
        .and_then(|r| r.with_error_budget(STACK_ERROR_BUDGET_M))
    else {
        return;
    };
    let scenarios: Vec<_> = scenarios(replanner.config(), 100)
        .into_iter()
        .filter_map(|s| on_plan(&s.plan, s.u0).map(|at| (s, at)))
        .collect();
    let Some((first, (time, body, reference))) = scenarios.first() else {
        return;
    };
    if autopilot.begin(first.plan.clone(), Point::zeros()).is_err() {
        return;
    }
    // The first step checks the (empty) known set; later ones have nothing new to check.
    let _ = autopilot.step(*time, body, &[]);
    c.bench_function("autopilot/step/no-replan", |b| {
        b.iter(|| autopilot.step(*time, black_box(body), &[]))
    });
    c.bench_function("autopilot/parts/command", |b| {
        b.iter(|| tracker.command(black_box(body), reference, *time))
    });
    c.bench_function("autopilot/step/replan", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for (s, (time, body, _)) in scenarios.iter().cycle().take(iters as usize) {
                let _ = autopilot.begin(s.plan.clone(), Point::zeros());
                autopilot.reseed(1);
                let started = Instant::now();
                let _ = black_box(autopilot.step(*time, body, &s.sensed));
                total += started.elapsed();
            }
            total
        })
    });
    c.bench_function("autopilot/parts/replan+command", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for (s, (time, body, reference)) in scenarios.iter().cycle().take(iters as usize) {
                tracker.reset();
                replanner.reseed(1);
                let started = Instant::now();
                let _ = black_box(replanner.replan(&s.plan, s.u0, &s.sensed));
                let _ = black_box(tracker.command(body, reference, *time));
                total += started.elapsed();
            }
            total
        })
    });
}

criterion_group!(benches, inference, replan, tracker, autopilot);

/// `KNOTFLY_REPLAN_ROUNDS=N cargo bench --bench serving` replans every scenario N times and
/// exits: a fixed amount of work, for `perf stat` (cycles and instructions are steadier than
/// wall time on a shared machine) and `perf record`. `KNOTFLY_REPLAN_CANDIDATES=K` and
/// `KNOTFLY_REPLAN_NEWTON_STEPS=N` set the policy-guided search's K and Newton steps (default:
/// the embedding API's).
fn replan_rounds(rounds: usize) {
    let scenarios = scenarios(&ReplannerPreset::Default.config(), 200);
    let setting = |name: &str| std::env::var(name).ok().and_then(|k| k.parse().ok());
    let defaults = SearchSettings::default();
    let search = SearchSettings {
        candidates: setting("KNOTFLY_REPLAN_CANDIDATES").unwrap_or(defaults.candidates),
        newton_steps: setting("KNOTFLY_REPLAN_NEWTON_STEPS").unwrap_or(defaults.newton_steps),
        ..defaults
    };
    let Ok(mut replanner) = Replanner::default_policy().and_then(|r| r.with_search(search)) else {
        return;
    };
    eprintln!("{} scenarios × {rounds} rounds", scenarios.len());
    for _ in 0..rounds {
        for s in &scenarios {
            black_box(replanner.replan(&s.plan, s.u0, &s.sensed)).ok();
        }
    }
}

fn main() {
    if let Some(rounds) = std::env::var("KNOTFLY_REPLAN_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
    {
        return replan_rounds(rounds);
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
