//! Train PPO on your own environment: a two-link arm reaching for a target, written here and
//! trained by the same loop as knotfly's own tasks (docs/training.md, "Train PPO on your
//! environment").
//!
//!     cargo run --release -p knotfly-training --example reacher
//!     cargo run --release -p knotfly-training --example reacher -- --steps 50000 --out runs/r
//!
//! The world is Gymnasium's MuJoCo `Reacher` in spirit, not its physics: two links of 0.1 m and
//! 0.11 m in a plane, each joint driven by a torque in [−1, 1] through a damped double integrator
//! (q̈ = 40·a − 4·q̇, a 0.02 s step), a target drawn in the disc of radius 0.2 m, 50 steps per
//! episode, the reward −(fingertip-to-target distance) − 0.1·|a|². The observation is Reacher's:
//! cos q, sin q, the target, q̇, and the fingertip minus the target (10 numbers).
//!
//! Three pieces are all a task needs: an [`Env`] (deterministic for a seed and `Send`), a
//! [`TrainTask`] (its name, its environments and a held-out score), and a call to
//! [`train_task`]. The checkpoint it writes is served here through the Burn-free fast path.

use clap::Parser;
use knotfly_envs::env::check_len;
use knotfly_envs::seeding::derive;
use knotfly_envs::{Env, EnvError, EnvSpec, Step};
use knotfly_policies::{Checkpoint, FastPolicy};
use knotfly_training::config::EvaluationConfig;
use knotfly_training::trainer::{
    Callbacks, Evaluation, Flow, RunOptions, TrainError, TrainTask, train_task,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::path::PathBuf;
use std::process::ExitCode;

/// The links' lengths, m.
const LINKS: [f64; 2] = [0.1, 0.11];
/// Joint acceleration per unit of action, rad/s².
const TORQUE_GAIN: f64 = 40.0;
/// Joint damping, 1/s.
const DAMPING: f64 = 4.0;
/// The step, s.
const DT: f64 = 0.02;
/// The targets' disc, m.
const TARGET_RADIUS: f64 = 0.2;
/// The weight of the action's squared norm in the reward.
const CONTROL_COST: f64 = 0.1;
/// Steps per episode (then truncated).
const EPISODE_STEPS: u32 = 50;
const OBSERVATION_DIM: usize = 10;

/// The two-link arm.
struct Reacher {
    rng: StdRng,
    /// Joint angles and speeds, rad and rad/s.
    q: [f64; 2],
    q_dot: [f64; 2],
    target: [f64; 2],
    steps: u32,
    started: bool,
}

impl Reacher {
    fn new(seed: u64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            q: [0.0; 2],
            q_dot: [0.0; 2],
            target: [0.0; 2],
            steps: 0,
            started: false,
        }
    }

    /// The fingertip's position (forward kinematics).
    fn fingertip(&self) -> [f64; 2] {
        let (a, b) = (self.q[0], self.q[0] + self.q[1]);
        [
            LINKS[0] * a.cos() + LINKS[1] * b.cos(),
            LINKS[0] * a.sin() + LINKS[1] * b.sin(),
        ]
    }

    /// The fingertip's distance to the target, m.
    fn distance(&self) -> f64 {
        let tip = self.fingertip();
        (tip[0] - self.target[0]).hypot(tip[1] - self.target[1])
    }

    fn write_observation(&self, observation: &mut [f32]) {
        let tip = self.fingertip();
        let values = [
            self.q[0].cos(),
            self.q[1].cos(),
            self.q[0].sin(),
            self.q[1].sin(),
            self.target[0],
            self.target[1],
            self.q_dot[0],
            self.q_dot[1],
            tip[0] - self.target[0],
            tip[1] - self.target[1],
        ];
        for (o, v) in observation.iter_mut().zip(values) {
            *o = v as f32;
        }
    }
}

impl Env for Reacher {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(OBSERVATION_DIM, vec![-1.0; 2], vec![1.0; 2])
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len("observation", OBSERVATION_DIM, observation.len())?;
        if let Some(seed) = seed {
            self.rng = StdRng::seed_from_u64(seed);
        }
        self.q = [0.0; 2].map(|_| self.rng.random_range(-0.1..0.1));
        self.q_dot = [0.0; 2].map(|_| self.rng.random_range(-0.005..0.005));
        self.target = loop {
            let t = [0.0; 2].map(|_| self.rng.random_range(-TARGET_RADIUS..TARGET_RADIUS));
            if t[0].hypot(t[1]) < TARGET_RADIUS {
                break t;
            }
        };
        self.steps = 0;
        self.started = true;
        self.write_observation(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", 2, action.len())?;
        check_len("observation", OBSERVATION_DIM, observation.len())?;
        if !self.started {
            return Err(EnvError::NotReset);
        }
        let a = [0, 1].map(|i| f64::from(action[i]).clamp(-1.0, 1.0));
        let reward = -self.distance() - CONTROL_COST * (a[0] * a[0] + a[1] * a[1]);
        for ((q, q_dot), a) in self.q.iter_mut().zip(&mut self.q_dot).zip(a) {
            *q_dot += (TORQUE_GAIN * a - DAMPING * *q_dot) * DT;
            *q += *q_dot * DT;
        }
        self.steps += 1;
        self.write_observation(observation);
        Ok(Step {
            reward,
            terminated: false,
            truncated: self.steps >= EPISODE_STEPS,
        })
    }
}

/// One held-out episode's return and final distance (m) under the policy's deterministic
/// actions: the checkpoint served as an embedder serves it.
fn fly(policy: &mut FastPolicy, seed: u64) -> Result<(f64, f64), TrainError> {
    let mut env = Reacher::new(0);
    let mut observation = [0.0f32; OBSERVATION_DIM];
    let mut action = [0.0f32; 2];
    env.reset(Some(seed), &mut observation)?;
    let mut episode_return = 0.0;
    loop {
        policy
            .act_into(&observation, &mut action)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        let step = env.step(&action, &mut observation)?;
        episode_return += step.reward;
        if step.truncated || step.terminated {
            return Ok((episode_return, env.distance()));
        }
    }
}

/// The mean return and mean final distance (m) of `episodes` held-out episodes from `seed`.
fn evaluate(checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<(f64, f64), TrainError> {
    let mut policy = FastPolicy::new(checkpoint);
    let (mut returns, mut distances) = (0.0, 0.0);
    for i in 0..episodes {
        let (r, d) = fly(&mut policy, derive(seed, i))?;
        returns += r;
        distances += d;
    }
    let n = episodes.max(1) as f64;
    Ok((returns / n, distances / n))
}

/// The task the training loop sees.
struct ReacherTask;

impl TrainTask for ReacherTask {
    type Env = Reacher;

    fn name(&self) -> &str {
        "reacher"
    }

    fn make_env(&self) -> Result<Reacher, TrainError> {
        Ok(Reacher::new(0))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        Ok(evaluate(checkpoint, episodes, seed)?.0)
    }

    fn score_name(&self) -> &str {
        "mean_return"
    }
}

/// Stops the run once the held-out mean return reaches `target` (a callback may end a run).
struct StopAtScore {
    target: f64,
}

impl Callbacks for StopAtScore {
    fn after_evaluation(&mut self, evaluation: &Evaluation) -> Flow {
        if evaluation.score >= self.target {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// The run's PPO settings: knotfly's defaults (CleanRL's) with a larger batch, a larger learning
/// rate and a shorter horizon (γ 0.95: a reach takes about 20 of the 50 steps).
fn options(steps: u64, seed: u64, out: PathBuf) -> RunOptions {
    let ppo = knotfly_agents::PpoConfig {
        total_steps: steps,
        num_envs: 16,
        num_steps: 128,
        num_minibatches: 8,
        learning_rate: 1e-3,
        gamma: 0.95,
        seed,
        ..Default::default()
    };
    RunOptions {
        evaluation: EvaluationConfig {
            every_steps: 20_480,
            episodes: 100,
            seed: 1_000_003,
        },
        ..RunOptions::new(ppo, out)
    }
}

/// Train PPO on a two-link reacher written in this example.
#[derive(Parser)]
struct Cli {
    /// Environment steps to train for.
    #[arg(long, default_value_t = 307_200)]
    steps: u64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Run directory.
    #[arg(long, default_value = "runs/reacher")]
    out: PathBuf,
    /// Stop once the held-out mean return reaches this.
    #[arg(long, default_value_t = f64::INFINITY)]
    target: f64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let options = options(cli.steps, cli.seed, cli.out);
    let mut stop = StopAtScore { target: cli.target };
    let result = train_task(&ReacherTask, &options, &mut stop).and_then(|summary| {
        let best = summary.checkpoints.join("best");
        let checkpoint = Checkpoint::load(&best)?;
        let (mean_return, distance) = evaluate(&checkpoint, 100, 1)?;
        println!(
            "{} steps in {:.1} s; {} on 100 fresh episodes: mean return {mean_return:.2}, final distance {:.1} cm",
            summary.steps,
            summary.seconds,
            best.display(),
            100.0 * distance
        );
        Ok(())
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("reacher: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use knotfly_agents::Ppo;

    #[test]
    fn episodes_are_a_function_of_the_seed_and_last_fifty_steps() {
        let (mut a, mut b) = (Reacher::new(3), Reacher::new(4));
        let (mut oa, mut ob) = ([0.0f32; OBSERVATION_DIM], [0.0f32; OBSERVATION_DIM]);
        a.reset(Some(11), &mut oa).unwrap();
        b.reset(Some(11), &mut ob).unwrap();
        assert_eq!(oa, ob);
        for k in 1..=EPISODE_STEPS {
            let sa = a.step(&[0.5, -1.0], &mut oa).unwrap();
            let sb = b.step(&[0.5, -1.0], &mut ob).unwrap();
            assert_eq!((sa, oa), (sb, ob));
            assert_eq!(sa.truncated, k == EPISODE_STEPS);
        }
        assert!(Reacher::new(0).step(&[0.0; 2], &mut oa).is_err());
    }

    #[test]
    fn the_reward_is_the_distance_and_the_control_cost() {
        let mut env = Reacher::new(0);
        let mut o = [0.0f32; OBSERVATION_DIM];
        env.reset(Some(5), &mut o).unwrap();
        env.target = env.fingertip();
        let step = env.step(&[0.0, 0.0], &mut o).unwrap();
        assert_eq!(step.reward, 0.0);
        let (distance, step) = (env.distance(), env.step(&[1.0, -2.0], &mut o).unwrap());
        assert!((step.reward - (-distance - CONTROL_COST * 2.0)).abs() < 1e-12);
    }

    /// A short run learns, and its best checkpoint, loaded without Burn, serves the score the
    /// training loop recorded for it.
    #[test]
    fn a_short_run_learns_and_its_checkpoint_serves() {
        let out = std::env::temp_dir().join(format!("knotfly-reacher-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut run = options(40_960, 1, out.clone());
        run.evaluation.every_steps = 10_240;
        let untrained = {
            let envs = (0..run.ppo.num_envs).map(|_| Reacher::new(0)).collect();
            let ppo = Ppo::new(run.ppo.clone(), envs).unwrap();
            ReacherTask
                .score(&ppo.checkpoint("reacher", None), 100, run.evaluation.seed)
                .unwrap()
        };
        let summary = train_task(&ReacherTask, &run, &mut ()).unwrap();
        assert_eq!(summary.steps, 40_960);
        let best = Checkpoint::load(&out.join("checkpoints/best")).unwrap();
        assert_eq!(best.meta.task, "reacher");
        let served = ReacherTask.score(&best, 100, run.evaluation.seed).unwrap();
        assert_eq!(served, summary.best_score);
        assert!(
            served > untrained + 2.0,
            "trained {served:.2}, untrained {untrained:.2}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}
