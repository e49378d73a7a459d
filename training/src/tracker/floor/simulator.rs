//! The simulator floor (docs/tracker.md, "What limits tracking"): the whole command sequence of
//! one trajectory chosen at once, knowing the entire reference, by Gauss–Newton on the simulator
//! itself. What it reaches is flown, so it is achievable; it is a local optimum, not a bound.

use super::FloorError;
use super::qp::{Measured, solve_box_qp};
use crate::tracker::eval::{EpisodeResult, run_episode};
use knotfly_envs::Env;
use knotfly_envs::env::EnvError;
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv};
use knotfly_policies::tracker::{AttitudeLqr, ControllerError, ControllerInput, TrackerController};

/// The settings of the Gauss–Newton search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimulatorSettings {
    /// Gauss–Newton rounds at most (each measures the response once); it stops earlier when a
    /// round finds no improvement.
    pub rounds: usize,
    /// FISTA iterations per round's QP.
    pub iterations: usize,
}

/// One trajectory's simulator floor and the flight it started from, each flown by
/// `eval tracker`'s own episode loop ([`run_episode`]), so their errors are summed as `eval
/// tracker` sums them.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorFlight {
    /// The attitude-model LQR's flight (`lqr-attitude`).
    pub lqr: EpisodeResult,
    /// The best command sequence found, flown open loop; the LQR's flight where that one left
    /// the box (no search is made from a lost flight).
    pub floor: EpisodeResult,
    /// The floor's commands, [roll, pitch] per step as the environment receives them, within
    /// ±`action_limit` (as f32).
    pub commands: Vec<[f32; 2]>,
    /// Rounds that found an improvement.
    pub rounds_improved: usize,
}

/// A controller that flies another and keeps the commands it sent, as the environment got them.
struct Recording<C> {
    inner: C,
    commands: Vec<[f32; 2]>,
}

impl<C: TrackerController> TrackerController for Recording<C> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.commands.clear();
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let command = self.inner.command(input)?;
        self.commands.push([command[0] as f32, command[1] as f32]);
        Ok(command)
    }
}

/// A controller that replays a command sequence, open loop.
struct Replay<'a> {
    commands: &'a [[f32; 2]],
    next: usize,
}

impl TrackerController for Replay<'_> {
    fn name(&self) -> &str {
        "floor"
    }

    fn reset(&mut self) {
        self.next = 0;
    }

    fn command(&mut self, _: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let command = self.commands.get(self.next).ok_or_else(|| {
            ControllerError::Policy("the replayed command sequence ended before the flight".into())
        })?;
        self.next += 1;
        Ok(command.map(f64::from))
    }
}

/// Flies `commands` ([roll, pitch] per step, open loop) from `env`'s state to the episode's end:
/// the position errors (x, y; position − reference) after every step, or `None` if it left the
/// box.
fn fly(mut env: TrackerEnv, commands: &[[f32; 2]]) -> Result<Option<Vec<[f64; 2]>>, FloorError> {
    let mut obs = vec![0f32; env.config().observation_dim()];
    let mut errors = Vec::with_capacity(commands.len());
    for command in commands {
        let step = env.step(command, &mut obs)?;
        let e = env.snapshot().ok_or(EnvError::NotReset)?.errors();
        errors.push([-e[0], -e[1]]);
        if step.terminated {
            return Ok(None);
        }
        if step.truncated {
            break;
        }
    }
    Ok(Some(errors))
}

/// Σ e² per axis.
fn sums(errors: &[[f64; 2]]) -> [f64; 2] {
    [0, 1].map(|a| errors.iter().map(|e| e[a] * e[a]).sum::<f64>())
}

/// Σ e² over both axes: what the search minimises.
fn cost(errors: &[[f64; 2]]) -> f64 {
    let [x, y] = sums(errors);
    x + y
}

/// The finite-difference step on a command, rad.
const PERTURBATION: f32 = 1e-4;
/// The trust region's first radius and its largest, rad.
const FIRST_RADIUS: f64 = 0.1;
const LARGEST_RADIUS: f64 = 1.0;
/// Halvings of the trust region a round tries before it gives up.
const TRUST_REGION_TRIES: usize = 5;

/// The simulator floor on trajectory `episode` of run `seed` (the trajectory `eval tracker`
/// flies as its episode `episode`): Gauss–Newton on the whole command sequence of the simulator
/// itself, from the attitude-model LQR's flight.
///
/// Each round measures each axis's response to its own command by finite differences (from a
/// clone of the environment at the step perturbed), solves the box QP on it (the commands within
/// ±`action_limit`) inside a trust region |Δₖ| ≤ ρ, and flies the correction open loop. The
/// correction is kept only if the flight stays in the box and its Σ (x² + y²) is lower; else ρ
/// is halved, up to [`TRUST_REGION_TRIES`] times, after which the search stops. The commands
/// kept are thus always the best flown so far: the floor's Σ (x² + y²) is at most the LQR's on
/// every trajectory (each axis's own sum is not guaranteed to fall).
pub fn simulator_floor(
    cfg: &TrackerConfig,
    seed: u64,
    episode: u64,
    settings: &SimulatorSettings,
) -> Result<FloorFlight, FloorError> {
    let mut recording = Recording {
        inner: AttitudeLqr::tuned(cfg)?,
        commands: Vec::new(),
    };
    let lqr = run_episode(cfg, &mut recording, seed, episode, false)?;
    let mut commands = recording.commands;
    if lqr.terminated {
        return Ok(FloorFlight {
            floor: lqr.clone(),
            lqr,
            commands,
            rounds_improved: 0,
        });
    }
    let limit = cfg.action_limit as f32;
    // What the LQR sent is within ±limit (it clamps, and f32 rounding is monotone); a command
    // outside (or not finite) would have been applied clipped (or as 0), so the same here.
    for c in commands.iter_mut().flatten() {
        *c = if c.is_finite() {
            c.clamp(-limit, limit)
        } else {
            0.0
        };
    }
    let mut start = TrackerEnv::new(cfg.clone(), 0)?;
    let mut obs = vec![0f32; cfg.observation_dim()];
    start.reset(Some(derive(seed, episode)), &mut obs)?;
    let mut errors = fly(start.clone(), &commands)?.ok_or(FloorError::Replay { episode })?;
    let n = commands.len();
    // The axes' commands: x by pitch (index 1), y by −roll (index 0).
    let (index, sign) = ([1, 0], [1.0f32, -1.0]);
    let mut radius = FIRST_RADIUS;
    let mut rounds_improved = 0;
    for _ in 0..settings.rounds {
        // The environment before each step of the current flight.
        let mut before = Vec::with_capacity(n);
        let mut walk = start.clone();
        for command in &commands {
            before.push(walk.clone());
            walk.step(command, &mut obs)?;
        }
        let mut responses = Vec::with_capacity(2);
        for axis in 0..2 {
            let mut columns = Vec::with_capacity(n);
            for j in 0..n {
                let mut perturbed = commands[j..].to_vec();
                let c = perturbed[0][index[axis]];
                let h = if c + PERTURBATION <= limit {
                    PERTURBATION
                } else {
                    -PERTURBATION
                };
                perturbed[0][index[axis]] = c + h;
                let h = f64::from(perturbed[0][index[axis]] - c) * f64::from(sign[axis]);
                let column = match fly(before[j].clone(), &perturbed)? {
                    Some(e) if e.len() == n - j => e
                        .iter()
                        .zip(&errors[j..])
                        .map(|(p, e)| (p[axis] - e[axis]) / h)
                        .collect(),
                    _ => vec![0.0; n - j],
                };
                columns.push(column);
            }
            responses.push(Measured::new(columns)?);
        }
        let mut improved = false;
        for _ in 0..TRUST_REGION_TRIES {
            let mut corrections = Vec::with_capacity(2);
            for axis in 0..2 {
                let u: Vec<f64> = commands
                    .iter()
                    .map(|c| f64::from(c[index[axis]] * sign[axis]))
                    .collect();
                let d: Vec<f64> = errors.iter().map(|e| e[axis]).collect();
                let lo: Vec<f64> = u
                    .iter()
                    .map(|u| (-f64::from(limit) - u).max(-radius))
                    .collect();
                let hi: Vec<f64> = u
                    .iter()
                    .map(|u| (f64::from(limit) - u).min(radius))
                    .collect();
                let solution = solve_box_qp(&responses[axis], &d, &lo, &hi, settings.iterations)?;
                corrections.push(solution.delta);
            }
            let mut candidate = commands.clone();
            for (k, c) in candidate.iter_mut().enumerate() {
                for axis in 0..2 {
                    let v = c[index[axis]] + sign[axis] * corrections[axis][k] as f32;
                    c[index[axis]] = v.clamp(-limit, limit);
                }
            }
            if let Some(e) = fly(start.clone(), &candidate)?
                && cost(&e) < cost(&errors)
            {
                (commands, errors, improved) = (candidate, e, true);
                radius = (radius * 1.5).min(LARGEST_RADIUS);
                break;
            }
            radius *= 0.5;
        }
        if !improved {
            break;
        }
        rounds_improved += 1;
    }
    let mut replay = Replay {
        commands: &commands,
        next: 0,
    };
    let floor = run_episode(cfg, &mut replay, seed, episode, false)?;
    // The replay is the flight the search measured, step for step.
    let [x, y] = sums(&errors);
    if floor.terminated
        || floor.steps != n as u64
        || floor.sum_squares[0] != x
        || floor.sum_squares[1] != y
        || cost(&errors) > lqr.sum_squares[0] + lqr.sum_squares[1]
    {
        return Err(FloorError::Replay { episode });
    }
    Ok(FloorFlight {
        lqr,
        floor,
        commands,
        rounds_improved,
    })
}
