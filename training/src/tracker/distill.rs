//! DAgger distillation of a tracker into a direct policy (Ross, Gordon & Bagnell 2011;
//! docs/tracker.md, "The direct tracker"): the teacher (the shipped residual tracker, an MPC
//! with a learned correction) labels every state with its command; the student, a direct policy
//! on the task's own observation, is fitted to the labels ([`knotfly_agents::Ppo::imitate`]).
//! Round 0 flies the teacher; every later round flies the student, so that it is taught on the
//! states its own mistakes lead to, and the labels of every round are kept. After each round the
//! student flies the held-out trajectories and the best is kept. The teacher runs only here,
//! at training time.
//!
//! With `randomize_plant`, every labelled trajectory flies a plant drawn at random
//! ([`randomized_plant`]): the teacher and the student are still built for the nominal vehicle.
//!
//! Everything is a function of the seeds: episode i of round r flies trajectory
//! derive(seed, r · episodes + i), the rounds' labels are gathered in episode order, and the
//! fit's minibatch order comes from the run seed and the round.

use super::eval::{TrackerEvalError, evaluate_tracker, start_episode};
use super::report::TrackerSummary;
use super::task::tracker_score;
use crate::config::EvaluationConfig;
use crate::trainer::{TrainError, TrainSummary};
use knotfly_agents::{ImitationSettings, Ppo, PpoConfig};
use knotfly_envs::env::{Env, EnvError};
use knotfly_envs::seeding::derive;
use knotfly_envs::tracker::env::ACTION_DIM;
use knotfly_envs::tracker::{
    MismatchCase, PlantMismatch, TrackerConfig, TrackerEnv, applied_action,
};
use knotfly_envs::{FrameStack, ObservationHistory};
use knotfly_policies::tracker::{ControllerInput, TrainedTracker};
use knotfly_policies::{Checkpoint, ControllerError, FastPolicy, TrackerController};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// How the student is taught.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistillSettings {
    /// DAgger rounds (the first flies the teacher).
    pub rounds: u32,
    /// Trajectories flown per round.
    pub episodes_per_round: u64,
    /// Passes over all the labels gathered so far, per round.
    pub epochs: usize,
    /// Labels per Adam step.
    pub minibatch: usize,
    /// The first round's learning rate; the later rounds' fall geometrically to
    /// `final_learning_rate` at the last.
    pub learning_rate: f64,
    pub final_learning_rate: f64,
    /// Fly each labelled trajectory on a plant drawn from [`randomized_plant`] instead of the
    /// nominal one (domain randomization; the held-out trajectories stay nominal).
    pub randomize_plant: bool,
    /// The observations the student sees at once, newest first (1: the task's observation
    /// alone; `knotfly_envs::FrameStack`).
    pub observation_history: usize,
}

/// A plant drawn for one labelled trajectory: mass ×[0.85, 1.15] and maximum thrust ×[0.9, 1.1]
/// with no worse a thrust-to-weight ratio than mass ×1.15 alone, drag ×[0.5, 2] (log-uniform), a
/// latency of 0–2 steps, a motor lag of 0–50 ms, and half the time
/// the observation noise of [`MismatchCase::Noise`]: the ranges `eval tracker --mismatch` spans.
pub fn randomized_plant(seed: u64) -> PlantMismatch {
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = MismatchCase::Noise.mismatch();
    let noisy = rng.random::<bool>();
    // No worse thrust-to-weight than the heaviest case alone (×1.15 at nominal thrust).
    let (mass_scale, thrust_scale) = loop {
        let (mass, thrust) = (rng.random_range(0.85..=1.15), rng.random_range(0.9..=1.1));
        if thrust / mass >= 1.0 / 1.15 {
            break (mass, thrust);
        }
    };
    PlantMismatch {
        mass_scale,
        drag_scale: rng.random_range(0.5f64.ln()..=2f64.ln()).exp(),
        thrust_scale,
        latency_steps: rng.random_range(0..=2),
        motor_lag_s: rng.random_range(0.0..=0.05),
        position_noise_m: if noisy { noise.position_noise_m } else { 0.0 },
        velocity_noise_mps: if noisy { noise.velocity_noise_mps } else { 0.0 },
    }
}

impl DistillSettings {
    /// Round `round`'s learning rate.
    pub fn learning_rate(&self, round: u32) -> f64 {
        let span = f64::from(self.rounds.saturating_sub(1).max(1));
        let t = f64::from(round).min(span) / span;
        self.learning_rate * (self.final_learning_rate / self.learning_rate).powf(t)
    }
}

/// One round, as `evaluations.csv` records it.
#[derive(Debug, Clone, PartialEq)]
pub struct DistillRound {
    pub round: u32,
    /// Labels gathered so far.
    pub labels: usize,
    /// The fit's mean squared error on its last pass, rad².
    pub loss: f64,
    /// The student's held-out score ([`tracker_score`]) and summary.
    pub score: f64,
    pub summary: TrackerSummary,
}

/// Why a distillation stopped.
fn failed(e: impl std::fmt::Display) -> TrainError {
    TrainError::Evaluation(e.to_string())
}

/// The observations and the teacher's commands (as the vehicle would receive them) of episodes
/// `first..first + count` of run `seed`, flown by the teacher, or by `student` when one is
/// given.
fn collect(
    world: &TrackerConfig,
    teacher: &TrainedTracker,
    student: Option<&TrainedTracker>,
    seed: u64,
    (first, count): (u64, u64),
    (randomize, history): (bool, usize),
) -> Result<(Vec<f32>, Vec<f32>), TrackerEvalError> {
    let episodes: Vec<(Vec<f32>, Vec<f32>)> = (first..first + count)
        .into_par_iter()
        .map(|episode| {
            let episode_seed = derive(seed, episode);
            let flown = TrackerConfig {
                plant: match randomize {
                    true => randomized_plant(derive(episode_seed, 1)),
                    false => world.plant.clone(),
                },
                ..world.clone()
            };
            fly_and_label(&flown, teacher, student, history, episode_seed)
        })
        .collect::<Result<_, _>>()?;
    let mut observations = Vec::new();
    let mut labels = Vec::new();
    for (o, l) in episodes {
        observations.extend(o);
        labels.extend(l);
    }
    Ok((observations, labels))
}

/// One episode: every step's observation (stacked over the last `history` steps) and the
/// teacher's command there.
fn fly_and_label(
    world: &TrackerConfig,
    teacher: &TrainedTracker,
    student: Option<&TrainedTracker>,
    history: usize,
    episode_seed: u64,
) -> Result<(Vec<f32>, Vec<f32>), TrackerEvalError> {
    let (mut env, mut obs, trajectory) = start_episode(world, episode_seed)?;
    let mut stacked = ObservationHistory::new(obs.len(), history);
    let mut teacher = teacher.clone();
    teacher.reset();
    let mut student = student.cloned();
    if let Some(s) = student.as_mut() {
        s.reset();
    }
    let (mut observations, mut labels) = (Vec::new(), Vec::new());
    loop {
        let state = env.measured_snapshot().ok_or(EnvError::NotReset)?;
        let input = ControllerInput {
            observation: &obs,
            state: &state,
            trajectory: &trajectory,
        };
        let label = applied_action(teacher.command(&input)?, world.action_limit);
        let flown = match student.as_mut() {
            Some(s) => {
                let command = applied_action(s.command(&input)?, world.action_limit);
                // The teacher's memory follows what the vehicle received.
                teacher.sent(command);
                command
            }
            None => label,
        };
        stacked.push(&obs)?;
        observations.extend_from_slice(stacked.stacked());
        labels.extend(label.map(|x| x as f32));
        let step = env.step(&flown.map(|x| x as f32), &mut obs)?;
        if step.terminated || step.truncated {
            return Ok((observations, labels));
        }
    }
}

/// The student's checkpoint as a tracker.
fn as_tracker(
    checkpoint: &Checkpoint,
    world: &TrackerConfig,
) -> Result<TrainedTracker, TrainError> {
    TrainedTracker::new(FastPolicy::new(checkpoint), world).map_err(failed)
}

/// Where and how a distillation runs.
pub struct DistillRun<'a> {
    /// The world flown and evaluated.
    pub world: &'a TrackerConfig,
    pub teacher: &'a TrainedTracker,
    /// The student's network, normalisation, optimizer and seed (`num_envs` environments are
    /// made so that a PPO run can later resume the student; no rollout is collected).
    pub ppo: &'a PpoConfig,
    pub settings: &'a DistillSettings,
    pub evaluation: &'a EvaluationConfig,
    /// The run directory: `checkpoints/best`, `checkpoints/last`, `evaluations.csv`.
    pub out: &'a Path,
    /// The run configuration saved with the checkpoints (`trainer.json` → `run.config`).
    pub config: serde_json::Value,
    /// The preset named in the checkpoints.
    pub preset: &'a str,
}

/// Runs every round and writes the checkpoints; `after_round` sees each round.
pub fn distill(
    run: &DistillRun<'_>,
    mut after_round: impl FnMut(&DistillRound),
) -> Result<TrainSummary, TrainError> {
    let started = Instant::now();
    let world = run.world;
    let history = run.settings.observation_history;
    let envs = (0..run.ppo.num_envs)
        .map(|_| TrackerEnv::new(world.clone(), 0).map(|env| FrameStack::new(env, history)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| TrainError::Task(e.into()))?;
    let mut ppo = Ppo::new(run.ppo.clone(), envs)?;
    let checkpoints = run.out.join("checkpoints");
    let curve = run.out.join("evaluations.csv");
    std::fs::create_dir_all(run.out).map_err(|source| TrainError::Io {
        path: run.out.to_path_buf(),
        source,
    })?;
    let mut csv = String::from("round,labels,loss,score,rms_x_cm,rms_y_cm,terminated,seconds\n");
    let (mut observations, mut labels) = (Vec::new(), Vec::new());
    let (mut best, mut last) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut student: Option<TrainedTracker> = None;
    for round in 0..run.settings.rounds {
        let first = u64::from(round) * run.settings.episodes_per_round;
        let (o, l) = collect(
            world,
            run.teacher,
            student.as_ref(),
            run.ppo.seed,
            (first, run.settings.episodes_per_round),
            (run.settings.randomize_plant, history),
        )
        .map_err(failed)?;
        ppo.update_observation_statistics(&o);
        observations.extend(o);
        labels.extend(l);
        let settings = ImitationSettings {
            epochs: run.settings.epochs,
            minibatch: run.settings.minibatch,
            learning_rate: run.settings.learning_rate(round),
            seed: derive(run.ppo.seed, u64::from(round)),
        };
        let loss = ppo.imitate(&observations, &labels, &settings)?;
        let mut checkpoint = ppo.checkpoint("tracker", Some(run.preset));
        checkpoint.meta.observation_history = history;
        let tracker = as_tracker(&checkpoint, world)?;
        let eval = run.evaluation;
        let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
            Ok(Box::new(tracker.clone()))
        };
        let results =
            evaluate_tracker(world, make, eval.episodes, eval.seed, None).map_err(failed)?;
        let summary = TrackerSummary::new("student", world.preset, eval.seed, &results);
        last = tracker_score(&summary);
        let improved = last >= best;
        let count = labels.len() / ACTION_DIM;
        // The run's configuration and where the distillation stood (it does not resume).
        let state = serde_json::json!({
            "config": run.config,
            "distilled": {"round": round, "labels": count},
        });
        if improved {
            best = last;
            ppo.save(&checkpoints.join("best"), &checkpoint, state.clone())?;
        }
        ppo.save(&checkpoints.join("last"), &checkpoint, state)?;
        let seconds = started.elapsed().as_secs_f64();
        csv.push_str(&format!(
            "{round},{count},{loss},{last},{},{},{},{seconds:.1}\n",
            summary.rms.x_cm, summary.rms.y_cm, summary.terminated
        ));
        std::fs::write(&curve, &csv).map_err(|source| TrainError::Io {
            path: curve.clone(),
            source,
        })?;
        after_round(&DistillRound {
            round,
            labels: count,
            loss,
            score: last,
            summary,
        });
        student = Some(tracker);
    }
    Ok(TrainSummary {
        steps: 0,
        steps_this_run: 0,
        seconds: started.elapsed().as_secs_f64(),
        best_score: best,
        last_score: last,
        rollout_seconds: 0.0,
        update_seconds: 0.0,
        checkpoints,
        interrupted: false,
        stopped: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use knotfly_envs::tracker::TrackerPreset;

    #[test]
    fn every_randomized_plant_flies_and_stays_in_its_ranges() {
        let nominal = TrackerPreset::Default.config();
        let mut noisy = 0;
        for seed in 0..2000 {
            let plant = randomized_plant(seed);
            assert!((0.85..=1.15).contains(&plant.mass_scale));
            assert!((0.5..=2.0).contains(&plant.drag_scale));
            assert!((0.9..=1.1).contains(&plant.thrust_scale));
            assert!(plant.latency_steps <= 2 && plant.motor_lag_s <= 0.05);
            noisy += usize::from(plant.has_noise());
            let cfg = TrackerConfig {
                plant,
                ..nominal.clone()
            };
            assert!(cfg.validate().is_ok(), "seed {seed}: {:?}", cfg.plant);
        }
        assert!((800..1200).contains(&noisy), "{noisy} of 2000 noisy");
        assert_eq!(randomized_plant(7), randomized_plant(7));
    }
}
