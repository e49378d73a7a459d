//! Residual tracking (beyond the thesis; docs/tracker.md): the policy does not command roll and
//! pitch itself but corrects a classical baseline (the checkpoint names it: the flatness LQR, the
//! LQR on the attitude-loop model or the constrained MPC on it): the command is
//! base(state, reference) plus bound × action. The base is told the command sent
//! ([`TrackerController::sent`]), so that the MPC's estimate of the firmware's integral follows
//! what the firmware received.
//!
//! A fresh policy (mean ≈ 0) flies exactly the base, so PPO starts from a controller that tracks
//! to ≈ 8–15 cm and never has to learn not to crash from scratch.
//!
//! The policy sees its preset's observation (the thesis's (4.21), or the `default` preset's)
//! extended by the base command and the reference's acceleration (what both bases feed forward):
//! `[(4.21) × 9, φ_base, θ_base, P̈ₓ, P̈_y]` on `thesis` ([`RESIDUAL_OBSERVATION_DIM`]),
//! [`residual_observation_dim`] numbers on any preset.
//!
//! [`ResidualTrackerEnv`] is the training environment; [`TrainedTracker`] flies a checkpoint,
//! residual or not, exactly as it was trained. Both build the observation and the command here.

use super::{
    AttitudeLqr, ControllerError, ControllerInput, FlatnessController, Mpc, TrackerController,
};
use crate::checkpoint::{ATTITUDE_LQR_BASE, LQR_BASE, MPC_BASE, ResidualBase};
use crate::fast_mlp::FastPolicy;
use knotfly_envs::ObservationHistory;
use knotfly_envs::env::{Env, EnvError, EnvSpec, Step, check_len};
use knotfly_envs::tracker::env::ACTION_DIM;
use knotfly_envs::tracker::{
    OBSERVATION_DIM, TrackerConfig, TrackerEnv, TrackerSnapshot, applied_action,
};

/// What the residual observation adds to the task's: φ_base, θ_base, P̈ₓ, P̈_y.
pub const RESIDUAL_EXTRA: usize = 4;

/// Length of the residual policy's observation on the `thesis` preset.
pub const RESIDUAL_OBSERVATION_DIM: usize = OBSERVATION_DIM + RESIDUAL_EXTRA;

/// Length of the residual policy's observation on `task`.
pub fn residual_observation_dim(task: &TrackerConfig) -> usize {
    task.observation_dim() + RESIDUAL_EXTRA
}

/// `train tracker`'s residual bound: radians of roll or pitch per unit of action (≈ 5.7°).
pub const RESIDUAL_BOUND: f64 = 0.1;

/// A controller a residual policy corrects.
#[derive(Debug, Clone)]
pub enum BaseController {
    /// The tuned flatness LQR ([`FlatnessController::lqr`]).
    Lqr(FlatnessController),
    /// The LQR on the attitude-loop model ([`AttitudeLqr::tuned`]).
    AttitudeLqr(AttitudeLqr),
    /// The constrained MPC on the attitude-loop model ([`Mpc::tuned`]).
    Mpc(Mpc),
}

impl TrackerController for BaseController {
    fn name(&self) -> &str {
        match self {
            Self::Lqr(c) => c.name(),
            Self::AttitudeLqr(c) => c.name(),
            Self::Mpc(c) => c.name(),
        }
    }

    fn reset(&mut self) {
        match self {
            Self::Lqr(c) => c.reset(),
            Self::AttitudeLqr(c) => c.reset(),
            Self::Mpc(c) => c.reset(),
        }
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        match self {
            Self::Lqr(c) => c.command(input),
            Self::AttitudeLqr(c) => c.command(input),
            Self::Mpc(c) => c.command(input),
        }
    }

    fn sent(&mut self, command: [f64; 2]) {
        match self {
            Self::Lqr(c) => c.sent(command),
            Self::AttitudeLqr(c) => c.sent(command),
            Self::Mpc(c) => c.sent(command),
        }
    }
}

/// The base controller a residual checkpoint names.
pub fn base_controller(
    base: &ResidualBase,
    task: &TrackerConfig,
) -> Result<BaseController, ControllerError> {
    match base.controller.as_str() {
        LQR_BASE => Ok(BaseController::Lqr(FlatnessController::lqr(task)?)),
        ATTITUDE_LQR_BASE => Ok(BaseController::AttitudeLqr(AttitudeLqr::tuned(task)?)),
        MPC_BASE => Ok(BaseController::Mpc(Mpc::tuned(task)?)),
        _ => Err(ControllerError::Policy(format!(
            "unknown residual base controller `{}`",
            base.controller
        ))),
    }
}

/// The residual policy's observation: the task's (`task_observation`), the base command, the
/// reference acceleration.
pub fn observation(
    task_observation: &[f32],
    base_command: [f64; 2],
    state: &TrackerSnapshot,
) -> Vec<f32> {
    let a = state.reference.acceleration;
    let extra = [base_command[0], base_command[1], a.x, a.y];
    let mut out = Vec::with_capacity(task_observation.len() + RESIDUAL_EXTRA);
    out.extend_from_slice(task_observation);
    out.extend(extra.map(|x| if x.is_finite() { x as f32 } else { 0.0 }));
    out
}

/// base + bound × action, each action component clipped to [−1, 1] (non-finite counts as 0),
/// rounded to f32 as the environment's action interface carries it, so training and inference
/// apply the same numbers.
pub fn command(base_command: [f64; 2], action: &[f32], bound: f64) -> [f64; 2] {
    let a = |k: usize| {
        let x = f64::from(action.get(k).copied().unwrap_or(0.0));
        if x.is_finite() {
            x.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    [0, 1].map(|k| f64::from((base_command[k] + bound * a(k)) as f32))
}

/// The tracker environment as a residual policy sees it (module docs). The base command of the
/// current state is computed once per step and is both in the observation and what the action
/// corrects.
pub struct ResidualTrackerEnv {
    env: TrackerEnv,
    base: BaseController,
    bound: f64,
    /// The inner environment's observation (its preset's).
    task_observation: Vec<f32>,
    /// The base command at the current state.
    base_command: [f64; 2],
}

impl ResidualTrackerEnv {
    pub fn new(env: TrackerEnv, base: BaseController, bound: f64) -> Self {
        Self {
            task_observation: vec![0.0; env.config().observation_dim()],
            env,
            base,
            bound,
            base_command: [0.0; 2],
        }
    }

    /// The inner environment (snapshots, trajectory).
    pub fn inner(&self) -> &TrackerEnv {
        &self.env
    }

    /// Computes the base command at the current state and writes the observation.
    fn observe(&mut self, out: &mut [f32]) -> Result<(), EnvError> {
        let (Some(state), Some(trajectory)) = (self.env.measured_snapshot(), self.env.trajectory())
        else {
            return Err(EnvError::NotReset);
        };
        let input = ControllerInput {
            observation: &self.task_observation,
            state: &state,
            trajectory,
        };
        // A base controller that fails (a reference it cannot evaluate) contributes nothing.
        self.base_command = self.base.command(&input).unwrap_or([0.0; 2]);
        out.copy_from_slice(&observation(
            &self.task_observation,
            self.base_command,
            &state,
        ));
        Ok(())
    }
}

impl Env for ResidualTrackerEnv {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(
            residual_observation_dim(self.env.config()),
            vec![-1.0; ACTION_DIM],
            vec![1.0; ACTION_DIM],
        )
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        check_len(
            "observation",
            residual_observation_dim(self.env.config()),
            observation.len(),
        )?;
        self.env.reset(seed, &mut self.task_observation)?;
        self.base.reset();
        self.observe(observation)
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        check_len("action", ACTION_DIM, action.len())?;
        check_len(
            "observation",
            residual_observation_dim(self.env.config()),
            observation.len(),
        )?;
        let [roll, pitch] = command(self.base_command, action, self.bound);
        // The base hears what the vehicle receives: the command after the ±limit clip.
        self.base.sent(applied_action(
            [roll, pitch],
            self.env.config().action_limit,
        ));
        let step = self
            .env
            .step(&[roll as f32, pitch as f32], &mut self.task_observation)?;
        // After the last step too: a truncated episode bootstraps from this observation.
        self.observe(observation)?;
        Ok(step)
    }
}

/// The policy's action on `observation`, stacked over the last steps when it has a history.
fn act(
    policy: &mut FastPolicy,
    history: &mut Option<ObservationHistory>,
    observation: &[f32],
) -> Result<Vec<f32>, crate::PolicyError> {
    match history {
        None => policy.act(observation),
        Some(history) => {
            let length = crate::PolicyError::ObservationLength {
                dim: history.stacked_dim() / history.frames(),
                got: observation.len(),
            };
            history.push(observation).map_err(|_| length)?;
            policy.act(history.stacked())
        }
    }
}

/// A trained tracker checkpoint as a controller: a direct policy commands its action; a residual
/// one (the checkpoint names its base) adds its correction to the base controller's command.
#[derive(Debug, Clone)]
pub struct TrainedTracker {
    policy: FastPolicy,
    base: Option<(BaseController, f64)>,
    /// The observation length the policy must have on its task.
    observation_dim: usize,
    /// The policy's last observations, newest first, when its checkpoint stacks several
    /// (`observation_history`); `None` for a policy that sees one.
    history: Option<ObservationHistory>,
    /// The task's command clip: what the vehicle receives is what a base hears was sent.
    action_limit: f64,
}

impl TrainedTracker {
    /// The controller for `policy` on `task` (the base controller's gains are designed for it).
    pub fn new(policy: FastPolicy, task: &TrackerConfig) -> Result<Self, ControllerError> {
        let base = match &policy.meta().residual {
            Some(r) => Some((base_controller(r, task)?, r.bound)),
            None => None,
        };
        let one = match base {
            Some(_) => residual_observation_dim(task),
            None => task.observation_dim(),
        };
        let frames = policy.meta().observation_history;
        let history = (frames > 1).then(|| ObservationHistory::new(one, frames));
        Ok(Self {
            policy,
            base,
            observation_dim: one * frames,
            history,
            action_limit: task.action_limit,
        })
    }

    /// The base controller a residual policy corrects (`None`: a direct policy, which runs the
    /// network alone).
    pub fn base(&self) -> Option<&str> {
        self.base.as_ref().map(|(base, _)| base.name())
    }

    /// The observation length the policy must have.
    pub fn expected_observation_dim(&self) -> usize {
        self.observation_dim
    }

    pub fn policy(&self) -> &FastPolicy {
        &self.policy
    }
}

impl TrackerController for TrainedTracker {
    fn name(&self) -> &str {
        "ppo"
    }

    fn reset(&mut self) {
        if let Some((base, _)) = self.base.as_mut() {
            base.reset();
        }
        if let Some(history) = self.history.as_mut() {
            history.clear();
        }
    }

    fn command(&mut self, input: &ControllerInput<'_>) -> Result<[f64; 2], ControllerError> {
        match self.base.as_mut() {
            None => super::roll_pitch(act(&mut self.policy, &mut self.history, input.observation)),
            Some((base, bound)) => {
                let base_command = base.command(input)?;
                let obs = observation(input.observation, base_command, input.state);
                let action = super::roll_pitch(act(&mut self.policy, &mut self.history, &obs))?;
                let sent = command(base_command, &action.map(|a| a as f32), *bound);
                base.sent(applied_action(sent, self.action_limit));
                Ok(sent)
            }
        }
    }

    /// A residual tracker's base hears what the vehicle received when another controller flew
    /// (a teacher labelling a student's flight).
    fn sent(&mut self, command: [f64; 2]) {
        if let Some((base, _)) = self.base.as_mut() {
            base.sent(applied_action(command, self.action_limit));
        }
    }
}
