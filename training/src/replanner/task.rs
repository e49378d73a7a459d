//! `train replanner` as a task of `train` and `eval`: its defaults, its `[env]` table
//! ([`ReplannerEnvOptions`]), `--decision`, and its training on the generic loop, one
//! [`TrainTask`] per decision (the knot decision, thesis ch. 3; the horizon decision,
//! docs/replanner.md, "The horizon decision"), each scored by the share of held-out crossings
//! flown to the goal.

use super::args::ReplannerArgs;
use super::eval::{ReplannerAgent, evaluate_replanner};
use crate::config::{EvaluationConfig, TrainConfig};
use crate::task::{BoxError, CommandError, RunOf, Task, WorldPreset};
use crate::trainer::{Callbacks, TrainError, TrainSummary, TrainTask, train_task};
use knotfly_agents::PpoConfig;
use knotfly_envs::forest::ForestConfig;
use knotfly_envs::replanner::horizon::HorizonEnv;
use knotfly_envs::replanner::{
    DecisionKind, EpisodeKind, Outcome, ReplannerConfig, ReplannerEnv, ReplannerPreset,
};
use knotfly_policies::replanner::checkpoint_decision;
use knotfly_policies::{
    Checkpoint, FastPolicy, HorizonPolicy, PolicyRole, PolicySearch, SearchSettings,
};
use serde::{Deserialize, Serialize};

/// The replanner: relocate the new control point(s) after knot insertion (thesis ch. 3).
#[derive(Debug, Clone, Copy, Default)]
pub struct ReplannerTask;

impl WorldPreset for ReplannerPreset {
    fn all() -> &'static [Self] {
        &[
            ReplannerPreset::Default,
            ReplannerPreset::Thesis,
            ReplannerPreset::Crazyflie,
        ]
    }

    fn name(self) -> &'static str {
        ReplannerPreset::name(self)
    }
}

/// `train replanner`'s `[env]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplannerEnvOptions {
    /// The episodes trained on: `repair` (the default: one decision among those whose action
    /// origin the check rejects, for a policy asked only there; docs/replanner.md, "Trained
    /// policies") or `one_decision` (the thesis: any first decision, a policy asked at every
    /// replan).
    pub replanner_episodes: EpisodeKind,
    /// The forest crossing's lengths for training, each replacing the preset's
    /// (`[env.replanner_forest]`; docs/replanner.md, "World"). `eval` flies the preset's world.
    pub replanner_forest: ForestOverrides,
    /// The decision trained (`knot` or `horizon`; docs/replanner.md, "The horizon decision"),
    /// replacing the preset's; `--decision` sets it too.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replanner_decision: Option<DecisionKind>,
}

impl Default for ReplannerEnvOptions {
    fn default() -> Self {
        Self {
            replanner_episodes: EpisodeKind::Repair,
            replanner_forest: ForestOverrides::default(),
            replanner_decision: None,
        }
    }
}

/// Forest-crossing lengths that replace the preset's (metres); a field left out keeps it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForestOverrides {
    /// The square's side.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side: Option<f64>,
    /// The shortest chord through the square.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_chord: Option<f64>,
    /// The start's distance from the square.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_up: Option<f64>,
    /// The goal's distance beyond the chord's exit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_out: Option<f64>,
}

impl ForestOverrides {
    /// `forest` with these fields replaced.
    pub fn apply(&self, forest: &mut ForestConfig) {
        let fields = [
            (self.side, &mut forest.side),
            (self.min_chord, &mut forest.min_chord),
            (self.run_up, &mut forest.run_up),
            (self.run_out, &mut forest.run_out),
        ];
        for (value, slot) in fields {
            if let Some(v) = value {
                *slot = v;
            }
        }
    }
}

/// `train replanner`'s own flag.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplannerFlags {
    /// The replanner's decision, `knot` or `horizon` (default: the preset's, or the resumed
    /// checkpoint's; docs/replanner.md, "The horizon decision").
    #[arg(long, value_parser = crate::values::parse_decision)]
    pub decision: Option<DecisionKind>,
}

impl ReplannerTask {
    /// The world a run trains in: the preset's, with the run's `[env.replanner_forest]`
    /// lengths and decision. A resumed run keeps the decision its checkpoint acts in.
    pub fn training_world(&self, run: &RunOf<Self>) -> Result<ReplannerConfig, BoxError> {
        let env = &run.config.env;
        let mut cfg = run.preset.config();
        env.replanner_forest.apply(&mut cfg.forest);
        if let Some(decision) = env.replanner_decision {
            cfg.decision = decision;
        }
        if let Some(dir) = &run.resume {
            let checkpoint = Checkpoint::load(dir)?;
            cfg.decision = checkpoint_decision(&checkpoint.meta)?;
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

impl Task for ReplannerTask {
    type Preset = ReplannerPreset;
    type Env = ReplannerEnvOptions;
    type TrainFlags = ReplannerFlags;
    type EvalArgs = ReplannerArgs;

    fn name(&self) -> &'static str {
        "replanner"
    }

    fn about(&self) -> &'static str {
        "Relocate the new control point after knot insertion (thesis ch. 3)."
    }

    fn eval_about(&self) -> &'static str {
        "Closed-loop forest flights with a replanning policy (thesis §3.5)."
    }

    fn defaults(&self, preset: ReplannerPreset) -> TrainConfig<ReplannerEnvOptions> {
        let ppo = PpoConfig {
            // Length is the one setting that kept paying on `default`'s knot decision: 102,400
            // / 307,200 / 1,228,800 steps fly 67.2 / 72.4 / 75.0 % of the crossings (NdArray;
            // docs/experiments.md); on 2 cores this is ≈ 12 min (its horizon decision ≈ 13 min).
            // `thesis`, where almost no conflict has a feasible relocation, keeps 307,200
            // (≈ 1 min); `crazyflie` takes `default`'s length (≈ 7 min).
            total_steps: match preset {
                ReplannerPreset::Thesis => 307_200,
                ReplannerPreset::Default | ReplannerPreset::Crazyflie => 1_228_800,
            },
            num_envs: 32,
            num_steps: 64,
            num_minibatches: 4,
            // σ = e⁻² ≈ 0.14 of the 0.5 m action bound (≈ 7 cm): in the forest crossing a
            // repair needs decimetres, and e⁻⁴ (≈ 1 cm, the first world's choice) explores
            // too little (docs/experiments.md).
            log_std_init: -2.0,
            ..PpoConfig::default()
        };
        TrainConfig {
            ppo,
            evaluation: EvaluationConfig::default(),
            env: ReplannerEnvOptions::default(),
        }
    }

    fn apply_flags(&self, flags: &ReplannerFlags, config: &mut TrainConfig<ReplannerEnvOptions>) {
        if let Some(decision) = flags.decision {
            config.env.replanner_decision = Some(decision);
        }
    }

    fn check(&self, run: &RunOf<Self>) -> Result<(), BoxError> {
        self.training_world(run).map(|_| ())
    }

    fn train(
        &self,
        run: &RunOf<Self>,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError> {
        let world = self.training_world(run).map_err(TrainError::Task)?;
        let episodes = run.config.env.replanner_episodes;
        let options = run.options();
        match world.decision {
            DecisionKind::Knot => {
                train_task(&ReplannerTraining { world, episodes }, &options, callbacks)
            }
            DecisionKind::Horizon => {
                train_task(&HorizonTraining { world, episodes }, &options, callbacks)
            }
        }
    }

    fn eval(&self, args: ReplannerArgs) -> Result<(), CommandError> {
        super::run(args).map_err(|e| CommandError::new(e.exit_code(), e))
    }
}

/// The share of `episodes` held-out crossings of run `seed` that `agent` flies to the goal: the
/// replanner's training score, for either decision.
fn success_rate(
    world: &ReplannerConfig,
    agent: ReplannerAgent<'_>,
    episodes: u64,
    seed: u64,
) -> Result<f64, TrainError> {
    let flights = evaluate_replanner(world, agent, episodes, seed)
        .map_err(|e| TrainError::Evaluation(e.to_string()))?;
    let successes = flights
        .iter()
        .filter(|f| f.report.outcome == Outcome::Success)
        .count();
    Ok(successes as f64 / flights.len().max(1) as f64)
}

/// Repair episodes train a repair policy, asked only where the action origin fails.
fn replanner_role(episodes: EpisodeKind) -> PolicyRole {
    match episodes {
        EpisodeKind::Repair => PolicyRole::Repair,
        _ => PolicyRole::Direct,
    }
}

/// The knot decision: scored by the share of held-out forest crossings flown to the goal.
struct ReplannerTraining {
    world: ReplannerConfig,
    episodes: EpisodeKind,
}

impl TrainTask for ReplannerTraining {
    type Env = ReplannerEnv;

    fn name(&self) -> &str {
        "replanner"
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<ReplannerEnv, TrainError> {
        Ok(ReplannerEnv::with_episodes(
            self.world.clone(),
            self.episodes,
            0,
        ))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        // The policy alone (one candidate): what training improves.
        let policy = FastPolicy::new(checkpoint);
        let search = PolicySearch::new(policy, SearchSettings::default().with_candidates(1))
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        success_rate(
            &self.world,
            ReplannerAgent::Trained(&search),
            episodes,
            seed,
        )
    }

    fn score_name(&self) -> &str {
        "success_rate"
    }

    fn role(&self) -> PolicyRole {
        replanner_role(self.episodes)
    }
}

/// `--decision horizon`: the horizon decision, scored as the knot decision is.
struct HorizonTraining {
    world: ReplannerConfig,
    episodes: EpisodeKind,
}

impl TrainTask for HorizonTraining {
    type Env = HorizonEnv;

    fn name(&self) -> &str {
        "replanner"
    }

    fn preset(&self) -> Option<&str> {
        Some(self.world.preset.name())
    }

    fn make_env(&self) -> Result<HorizonEnv, TrainError> {
        Ok(HorizonEnv::new(self.world.clone(), self.episodes, 0))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        // The loop scores checkpoints labelled with the role and decision they are saved with.
        let planner = HorizonPolicy::new(FastPolicy::new(checkpoint))
            .map_err(|e| TrainError::Evaluation(e.to_string()))?;
        success_rate(
            &self.world,
            ReplannerAgent::Learned(&planner),
            episodes,
            seed,
        )
    }

    fn score_name(&self) -> &str {
        "success_rate"
    }

    fn role(&self) -> PolicyRole {
        replanner_role(self.episodes)
    }

    fn decision(&self) -> Option<&str> {
        Some(DecisionKind::Horizon.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_sets_the_episode_kind() {
        let defaults = ReplannerTask.defaults(ReplannerPreset::Default);
        assert_eq!(defaults.env.replanner_episodes, EpisodeKind::Repair);
        let text = "[env]\nreplanner_episodes = \"one_decision\"\n";
        let cfg = TrainConfig::from_toml(&defaults, text).unwrap();
        assert_eq!(cfg.env.replanner_episodes, EpisodeKind::OneDecision);
        let unknown = TrainConfig::from_toml(&defaults, "[env]\nreplanner_episodes = \"flight\"\n");
        assert!(unknown.is_err_and(|e| e.contains("flight")));
        // The tracker's keys are the tracker's.
        let other = TrainConfig::from_toml(&defaults, "[env]\ntracker_residual_bound = 0.1\n");
        assert!(other.is_err_and(|e| e.contains("unknown field `tracker_residual_bound`")));
    }
}
