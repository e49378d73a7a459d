//! Probe (temporary): PPO residual on top of LQR for the tracker.
use knotfly_agents::{Ppo, PpoConfig};
use knotfly_envs::env::{Env, EnvError, EnvSpec, Step};
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv};
use knotfly_policies::tracker::{ControllerInput, FlatnessController};
use knotfly_policies::{ControllerError, FastPolicy, Policy, TrackerController};
use knotfly_training::tracker_eval::{TrackerSummary, evaluate_tracker};

const EXTRA: usize = 4;

fn bound() -> f64 {
    std::env::var("BOUND")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.2)
}

fn extended(obs: &[f32], base: [f64; 2], acc: [f64; 2]) -> Vec<f32> {
    let mut v = obs.to_vec();
    v.extend([base[0] as f32, base[1] as f32, acc[0] as f32, acc[1] as f32]);
    v
}

struct Residual {
    env: TrackerEnv,
    lqr: FlatnessController,
    inner: Vec<f32>,
}
impl Residual {
    fn base(&mut self) -> ([f64; 2], [f64; 2]) {
        let (Some(s), Some(t)) = (self.env.snapshot(), self.env.trajectory()) else {
            return ([0.0; 2], [0.0; 2]);
        };
        let t = t.clone();
        let c = self
            .lqr
            .command(&ControllerInput {
                observation: &self.inner,
                state: &s,
                trajectory: &t,
            })
            .unwrap_or([0.0; 2]);
        (c, [s.reference.acceleration.x, s.reference.acceleration.y])
    }
}
impl Env for Residual {
    fn spec(&self) -> EnvSpec {
        EnvSpec {
            observation_dim: 9 + EXTRA,
            action_dim: 2,
            action_low: vec![-1.0; 2],
            action_high: vec![1.0; 2],
        }
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.env.reset(seed, &mut self.inner)?;
        self.lqr.reset();
        let (b, a) = self.base();
        obs.copy_from_slice(&extended(&self.inner, b, a));
        Ok(())
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        let (b, _) = self.base();
        let k = bound();
        let cmd = [
            (b[0] + k * f64::from(action[0]).clamp(-1.0, 1.0)) as f32,
            (b[1] + k * f64::from(action[1]).clamp(-1.0, 1.0)) as f32,
        ];
        let step = self.env.step(&cmd, &mut self.inner)?;
        // the base command for the next step is computed lazily in the next call; observation uses a fresh LQR query
        let mut probe = self.lqr.clone();
        let (Some(s), Some(t)) = (self.env.snapshot(), self.env.trajectory()) else {
            obs.copy_from_slice(&extended(&self.inner, [0.0; 2], [0.0; 2]));
            return Ok(step);
        };
        let nb = probe
            .command(&ControllerInput {
                observation: &self.inner,
                state: &s,
                trajectory: t,
            })
            .unwrap_or([0.0; 2]);
        obs.copy_from_slice(&extended(
            &self.inner,
            nb,
            [s.reference.acceleration.x, s.reference.acceleration.y],
        ));
        Ok(step)
    }
}

struct ResidualController {
    lqr: FlatnessController,
    policy: FastPolicy,
}
impl TrackerController for ResidualController {
    fn name(&self) -> &str {
        "residual"
    }
    fn reset(&mut self) {
        self.lqr.reset();
    }
    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        let mut probe = self.lqr.clone();
        let b = probe.command(input)?;
        let r = &input.state.reference;
        let obs = extended(input.observation, b, [r.acceleration.x, r.acceleration.y]);
        let b = self.lqr.command(input)?;
        let a = self
            .policy
            .act(&obs)
            .map_err(|e| ControllerError::Policy(e.to_string()))?;
        let k = bound();
        Ok([
            b[0] + k * f64::from(a[0]).clamp(-1.0, 1.0),
            b[1] + k * f64::from(a[1]).clamp(-1.0, 1.0),
        ])
    }
}

fn main() {
    let steps: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2_000_000);
    let log_std: f32 = std::env::var("LOGSTD")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(-1.0);
    let world = TrackerConfig::thesis();
    let train_world = TrackerConfig {
        termination_reward: -1000.0,
        ..world.clone()
    };
    let cfg = PpoConfig {
        total_steps: steps,
        num_envs: 16,
        num_steps: 256,
        num_minibatches: 8,
        log_std_init: log_std,
        ..PpoConfig::default()
    };
    let pool = rayon::ThreadPoolBuilder::new().build().unwrap();
    pool.install(|| {
        let envs: Vec<Residual> = (0..16)
            .map(|_| Residual {
                env: TrackerEnv::new(train_world.clone(), 0).unwrap(),
                lqr: FlatnessController::lqr(&world).unwrap(),
                inner: vec![0.0; 9],
            })
            .collect();
        let mut ppo = Ppo::new(cfg, envs).unwrap();
        let t = std::time::Instant::now();
        let mut best = (f64::NEG_INFINITY, None);
        let mut next = 0u64;
        while !ppo.finished() {
            let r = ppo.update().unwrap();
            if r.global_step >= next {
                next += 200_000;
                let fast = FastPolicy::from(&Policy::new(ppo.checkpoint("tracker", None)));
                let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
                    Ok(Box::new(ResidualController {
                        lqr: FlatnessController::lqr(&world)?,
                        policy: fast.clone(),
                    }))
                };
                let res = evaluate_tracker(&world, make, 50, 1_000_003, None).unwrap();
                let s = TrackerSummary::new("residual", 1_000_003, &res);
                let score = -(1000.0 * s.terminated as f64 + (s.rms.x_cm + s.rms.y_cm) / 2.0);
                println!(
                    "step {} {:.0}s: val rms {:.2}/{:.2} cm, {:.3}/{:.3} m/s, terminated {}",
                    r.global_step,
                    t.elapsed().as_secs_f64(),
                    s.rms.x_cm,
                    s.rms.y_cm,
                    s.rms.vx_mps,
                    s.rms.vy_mps,
                    s.terminated
                );
                if score > best.0 {
                    best = (score, Some(fast));
                }
            }
        }
        let fast = best.1.unwrap();
        let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
            Ok(Box::new(ResidualController {
                lqr: FlatnessController::lqr(&world)?,
                policy: fast.clone(),
            }))
        };
        let res = evaluate_tracker(&world, make, 500, 1, None).unwrap();
        let s = TrackerSummary::new("residual", 1, &res);
        println!(
            "BEST on seed 1 (500): rms {:.2}/{:.2} cm, {:.3}/{:.3} m/s, terminated {}",
            s.rms.x_cm, s.rms.y_cm, s.rms.vx_mps, s.rms.vy_mps, s.terminated
        );
    });
}
