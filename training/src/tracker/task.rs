//! `train tracker` as a task of `train` and `eval`: its defaults, its `[env]` table
//! ([`TrackerEnvOptions`]), and its training on the generic loop: the thesis's direct policy
//! (roll and pitch commanded, thesis ch. 4) or, the default, a residual policy correcting a
//! classical base controller (docs/tracker.md, "The trained tracker"), both scored by
//! [`tracker_score`].

use super::args::TrackerArgs;
use super::eval::evaluate_tracker;
use super::report::TrackerSummary;
use crate::config::{EvaluationConfig, TrainConfig, TrainConfigError};
use crate::stack::evaluate_stack;
use crate::stack::references::{StackReferences, stack_tracker_score};
use crate::task::{BoxError, CommandError, RunOf, Task, WorldPreset};
use crate::trainer::{Callbacks, TrainError, TrainSummary, TrainTask, train_task};
use knotfly_agents::{PpoConfig, PpoError};
use knotfly_envs::tracker::{TrackerConfig, TrackerEnv, TrackerPreset};
use knotfly_policies::checkpoint::{CheckpointMeta, RESIDUAL_BASES};
use knotfly_policies::tracker::residual::{RESIDUAL_BOUND, base_controller};
use knotfly_policies::tracker::{ResidualTrackerEnv, TrainedTracker};
use knotfly_policies::{
    Checkpoint, ControllerError, FastPolicy, PolicyRole, ResidualBase, TrackerController,
};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The tracker: command roll and pitch to a Crazyflie following a random trajectory (thesis
/// ch. 4).
#[derive(Debug, Clone, Copy, Default)]
pub struct TrackerTask;

impl WorldPreset for TrackerPreset {
    fn all() -> &'static [Self] {
        &[TrackerPreset::Default, TrackerPreset::Thesis]
    }

    fn name(self) -> &'static str {
        TrackerPreset::name(self)
    }
}

/// The thesis's reward for leaving the tracker's box.
pub const THESIS_TERMINATION_REWARD: f64 = -100.0;

/// `train tracker`'s `[env]` table. Its `Default` is the thesis's direct policy; the task's
/// defaults ([`TrackerTask`]) train a residual one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerEnvOptions {
    /// The reward of the step that leaves the box (the thesis's −100, the default). A *direct*
    /// policy learns to crash under it (docs/tracker.md, "The trained tracker": a poor tracker
    /// earns ≈ −4 per step, so crashing is the cheapest way out); −1000 helps there. The residual
    /// policy trains under the thesis's value.
    pub tracker_termination_reward: f64,
    /// 0 trains the thesis's policy, which commands roll and pitch itself; a positive value
    /// trains a residual policy whose action corrects a classical baseline by up to this many
    /// radians (docs/tracker.md, "The trained tracker"; `train tracker` uses 0.1).
    pub tracker_residual_bound: f64,
    /// The baseline a residual policy corrects, one of [`RESIDUAL_BASES`]
    /// ([`tracker_residual_base`] says which `train tracker` uses).
    pub tracker_residual_base: String,
    /// What the episodes follow: `random`, the preset's random splines (the default), or
    /// `stack`, the stack's crossings as the shipped `crazyflie` replanner plans and replans
    /// them (`default` preset only; docs/stack.md, "The stack tracker"). The held-out
    /// evaluation then flies the stack ([`crate::stack::references::stack_tracker_score`]).
    pub tracker_references: TrackerReferences,
}

/// Where `train tracker`'s episodes draw their references ([`TrackerEnvOptions`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum TrackerReferences {
    /// The preset's random splines (thesis §4.3).
    #[default]
    Random,
    /// The stack's crossings and their replans.
    Stack,
}

impl Default for TrackerEnvOptions {
    fn default() -> Self {
        Self {
            tracker_termination_reward: THESIS_TERMINATION_REWARD,
            tracker_residual_bound: 0.0,
            tracker_residual_base: knotfly_policies::checkpoint::ATTITUDE_LQR_BASE.into(),
            tracker_references: TrackerReferences::Random,
        }
    }
}

impl TrackerEnvOptions {
    /// Checks the values: a bound in [0, 1] rad, a known base, a finite penalty of at most 0.
    pub fn validate(&self) -> Result<(), TrainConfigError> {
        let bound = self.tracker_residual_bound;
        if !(bound.is_finite() && (0.0..=1.0).contains(&bound)) {
            return Err(TrainConfigError::new(
                "env.tracker_residual_bound",
                format!("{bound} must be in [0, 1] radians"),
            ));
        }
        let base = &self.tracker_residual_base;
        if !RESIDUAL_BASES.contains(&base.as_str()) {
            return Err(TrainConfigError::new(
                "env.tracker_residual_base",
                format!("`{base}`: expected one of {RESIDUAL_BASES:?}"),
            ));
        }
        let termination = self.tracker_termination_reward;
        if !(termination.is_finite() && termination <= 0.0) {
            return Err(TrainConfigError::new(
                "env.tracker_termination_reward",
                format!("{termination} must be finite and at most 0"),
            ));
        }
        Ok(())
    }
}

/// The controller `train tracker`'s residual policy corrects on `preset`: on `thesis` the
/// attitude-model LQR (the shipped `tracker-thesis`), on `default` the constrained MPC, the best
/// classical controller there (docs/tracker.md, "The trained tracker").
pub fn tracker_residual_base(preset: TrackerPreset) -> &'static str {
    match preset {
        TrackerPreset::Thesis => knotfly_policies::checkpoint::ATTITUDE_LQR_BASE,
        TrackerPreset::Default => knotfly_policies::checkpoint::MPC_BASE,
    }
}

/// `train tracker`'s own flags.
#[derive(Debug, Clone, clap::Args)]
pub struct TrackerFlags {
    /// What the episodes follow: `random` (the preset's random splines) or `stack` (the stack's
    /// crossings and their replans; `default` preset only); sets `[env] tracker_references`.
    #[arg(long, value_enum)]
    pub references: Option<TrackerReferences>,
}

impl Task for TrackerTask {
    type Preset = TrackerPreset;
    type Env = TrackerEnvOptions;
    type TrainFlags = TrackerFlags;
    type EvalArgs = TrackerArgs;

    fn name(&self) -> &'static str {
        "tracker"
    }

    fn about(&self) -> &'static str {
        "Command roll and pitch to a Crazyflie following a random trajectory (thesis ch. 4)."
    }

    fn eval_about(&self) -> &'static str {
        "Monte-Carlo trajectory tracking by LQR/LQI baselines (thesis §4.5, Table 4.3)."
    }

    /// The residual base, learning rate and length are the preset's.
    fn defaults(&self, preset: TrackerPreset) -> TrainConfig<TrackerEnvOptions> {
        let ppo = PpoConfig {
            // On `default` the residual corrects the MPC, already close to its floor: small
            // steps for longer learn more (lr 1e-3 / 3e-4 / 1e-4 / 5e-5 compared in
            // docs/experiments.md). `thesis` keeps the settings `tracker-thesis` was trained
            // with.
            total_steps: match preset {
                TrackerPreset::Thesis => 2_000_000,
                TrackerPreset::Default => 3_000_000,
            },
            learning_rate: match preset {
                TrackerPreset::Thesis => 3e-4,
                TrackerPreset::Default => 5e-5,
            },
            num_envs: 16,
            num_steps: 256,
            num_minibatches: 8,
            // σ = e⁻¹ of the residual bound (≈ 2°): exploration around the base that rarely
            // throws the vehicle out of the box.
            log_std_init: -1.0,
            ..PpoConfig::default()
        };
        TrainConfig {
            ppo,
            evaluation: EvaluationConfig {
                every_steps: 200_000,
                episodes: 50,
                ..EvaluationConfig::default()
            },
            env: TrackerEnvOptions {
                tracker_residual_bound: RESIDUAL_BOUND,
                tracker_residual_base: tracker_residual_base(preset).into(),
                ..TrackerEnvOptions::default()
            },
        }
    }

    fn apply_flags(&self, flags: &TrackerFlags, config: &mut TrainConfig<TrackerEnvOptions>) {
        if let Some(references) = flags.references {
            config.env.tracker_references = references;
        }
    }

    /// A tracker checkpoint that names no preset was trained before there were presets: on
    /// `thesis`.
    fn checkpoint_preset(&self, meta: &CheckpointMeta) -> Option<TrackerPreset> {
        match meta.preset.as_deref() {
            None => Some(TrackerPreset::Thesis),
            Some(name) => TrackerPreset::all()
                .iter()
                .copied()
                .find(|p| p.name() == name),
        }
    }

    fn check(&self, run: &RunOf<Self>) -> Result<(), BoxError> {
        run.config.env.validate()?;
        if run.config.env.tracker_references == TrackerReferences::Stack
            && run.preset != TrackerPreset::Default
        {
            return Err(Box::new(TrainConfigError::new(
                "env.tracker_references",
                format!(
                    "`stack` flies the `default` preset's vehicle; this run is on `{}`",
                    run.preset.name()
                ),
            )));
        }
        Ok(())
    }

    fn train(
        &self,
        run: &RunOf<Self>,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError> {
        let env = &run.config.env;
        let world = run.preset.config();
        let mut direct = TrackerTraining::new(world, env.tracker_termination_reward);
        if env.tracker_references == TrackerReferences::Stack {
            direct.stack = Some(Arc::new(stack_references().map_err(TrainError::Task)?));
        }
        // A resumed run keeps the base its checkpoint was trained on, whatever the config says.
        let residual = match &run.resume {
            Some(dir) => Checkpoint::load(dir).map_err(PpoError::from)?.meta.residual,
            None => (env.tracker_residual_bound > 0.0).then(|| ResidualBase {
                controller: env.tracker_residual_base.clone(),
                bound: env.tracker_residual_bound,
            }),
        };
        let options = run.options();
        match residual {
            Some(base) => {
                let task = ResidualTrackerTraining {
                    tracker: direct,
                    base,
                };
                train_task(&task, &options, callbacks)
            }
            None => train_task(&direct, &options, callbacks),
        }
    }

    fn eval(&self, args: TrackerArgs) -> Result<(), CommandError> {
        super::run(args).map_err(|e| CommandError::new(e.exit_code(), e))
    }
}

/// `[env] tracker_residual_bound = 0`: the thesis's policy, commanding roll and pitch itself;
/// scored by [`tracker_score`].
struct TrackerTraining {
    /// The evaluated world (the preset's).
    world: TrackerConfig,
    /// The world trained in: the preset's with the configured termination reward.
    training_world: TrackerConfig,
    /// With `[env] tracker_references = "stack"`: the stack's crossings, trained on and
    /// evaluated by flying the stack.
    stack: Option<Arc<StackReferences>>,
}

/// The stack's crossings planned by the shipped `crazyflie` replanner, held to
/// [`crate::stack::REFERENCE_ERROR_BUDGET_M`]: crossings as `eval stack` flies them.
fn stack_references() -> Result<StackReferences, BoxError> {
    Ok(StackReferences {
        world: crate::stack::world(None, crate::stack::REFERENCE_ERROR_BUDGET_M)?,
        relocation: crate::stack::relocation(None, None)?,
    })
}

impl TrackerTraining {
    /// Training in `world` with `termination_reward` for leaving the box (configurable, the
    /// thesis's −100 by default); the held-out evaluation measures RMS errors and terminations,
    /// which do not depend on it.
    fn new(world: TrackerConfig, termination_reward: f64) -> Self {
        let training_world = TrackerConfig {
            termination_reward,
            ..world.clone()
        };
        Self {
            world,
            training_world,
            stack: None,
        }
    }
}

impl TrainTask for TrackerTraining {
    type Env = TrackerEnv;

    fn name(&self) -> &str {
        "tracker"
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<TrackerEnv, TrainError> {
        let env = TrackerEnv::new(self.training_world.clone(), 0)
            .map_err(|e| TrainError::Task(e.into()))?;
        Ok(match &self.stack {
            Some(references) => env.with_references(references.clone()),
            None => env,
        })
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        let world = &self.world;
        let tracker = TrainedTracker::new(FastPolicy::new(checkpoint), world)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        let make = || -> Result<Box<dyn TrackerController>, ControllerError> {
            Ok(Box::new(tracker.clone()))
        };
        if let Some(stack) = &self.stack {
            let planning = stack.world.planning();
            let evaluation = |e: &dyn std::fmt::Display| TrainError::Evaluation(e.to_string());
            let (agent, _) = stack
                .relocation
                .agent(&planning)
                .map_err(|e| evaluation(&e))?;
            let make: crate::tracker::eval::Factory<'_> = Box::new(make);
            let flights = evaluate_stack(&stack.world, agent, &make, episodes, seed)
                .map_err(|e| evaluation(&e))?;
            return Ok(stack_tracker_score(&flights));
        }
        let results = evaluate_tracker(world, make, episodes, seed, None)
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        let summary = TrackerSummary::new("ppo", world.preset, seed, &results);
        Ok(tracker_score(&summary))
    }

    fn score_name(&self) -> &str {
        "tracker_score"
    }
}

/// The default: a residual policy correcting `base`, scored as the direct one.
struct ResidualTrackerTraining {
    tracker: TrackerTraining,
    base: ResidualBase,
}

impl TrainTask for ResidualTrackerTraining {
    type Env = ResidualTrackerEnv;

    fn name(&self) -> &str {
        self.tracker.name()
    }

    fn preset(&self) -> Option<&str> {
        self.tracker.preset()
    }

    fn make_env(&self) -> Result<ResidualTrackerEnv, TrainError> {
        let controller = base_controller(&self.base, &self.tracker.world)
            .map_err(|e| TrainError::Task(e.into()))?;
        let env = self.tracker.make_env()?;
        Ok(ResidualTrackerEnv::new(env, controller, self.base.bound))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        self.tracker.score(checkpoint, episodes, seed)
    }

    fn score_name(&self) -> &str {
        self.tracker.score_name()
    }

    fn role(&self) -> PolicyRole {
        PolicyRole::Residual(self.base.clone())
    }
}

/// Points a held-out episode that left the box costs in [`tracker_score`]: more than any RMS a
/// flown episode can have, so fewer crashes always rank first.
pub const TRACKER_CRASH_COST: f64 = 1000.0;

/// The tracker's held-out score (higher is better): −([`TRACKER_CRASH_COST`] × episodes that left
/// the box + the RMS position error in cm, x and y averaged, capped below the crash cost).
/// Crashes come first because the RMS alone is over the steps flown, so a policy that crashes
/// early (and flies few, poorly tracked steps) could score as well as one that flies every
/// trajectory to its end.
pub fn tracker_score(summary: &TrackerSummary) -> f64 {
    crash_ranked_score(
        summary.terminated,
        (summary.rms.x_cm + summary.rms.y_cm) / 2.0,
    )
}

/// −([`TRACKER_CRASH_COST`] × `crashes` + `rms_cm` capped below the crash cost; a non-finite RMS
/// is the cap): [`tracker_score`] of any count of crashes and RMS.
pub fn crash_ranked_score(crashes: u64, rms_cm: f64) -> f64 {
    let rms_cm = if rms_cm.is_finite() {
        rms_cm.min(TRACKER_CRASH_COST - 1.0)
    } else {
        TRACKER_CRASH_COST - 1.0
    };
    -(TRACKER_CRASH_COST * crashes as f64 + rms_cm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracker::report::Rms;

    fn summary(rms_cm: f64, terminated: u64) -> TrackerSummary {
        TrackerSummary {
            task: "tracker",
            controller: "ppo".into(),
            preset: "default",
            episodes: 50,
            seed: 1,
            rms: Rms {
                x_cm: rms_cm,
                y_cm: rms_cm,
                vx_mps: 0.0,
                vy_mps: 0.0,
            },
            terminated,
            mismatch: None,
        }
    }

    #[test]
    fn tracker_score_ranks_fewer_crashes_first_then_rms() {
        // A poor tracker that flies every trajectory beats a good one that crashes once.
        assert!(tracker_score(&summary(900.0, 0)) > tracker_score(&summary(1.0, 1)));
        // Equal crashes: the smaller RMS wins.
        assert!(tracker_score(&summary(10.0, 3)) > tracker_score(&summary(20.0, 3)));
        // A diverged RMS is the worst RMS, never better than a finite one.
        assert!(tracker_score(&summary(5e3, 2)) > tracker_score(&summary(1.0, 3)));
        assert!(tracker_score(&summary(f64::NAN, 0)) < tracker_score(&summary(50.0, 0)));
        assert!(tracker_score(&summary(f64::NAN, 0)) > tracker_score(&summary(1.0, 1)));
    }

    #[test]
    fn the_defaults_correct_the_presets_base() {
        let default = TrackerTask.defaults(TrackerPreset::Default);
        assert_eq!(default.env.tracker_residual_base, "mpc");
        assert!(default.env.validate().is_ok());
        let thesis = TrackerTask.defaults(TrackerPreset::Thesis);
        assert_eq!(thesis.env.tracker_residual_base, "lqr-attitude");
        let bad = TrackerEnvOptions {
            tracker_termination_reward: 1.0,
            ..TrackerEnvOptions::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().field,
            "env.tracker_termination_reward"
        );
    }
}
