//! A task of the user's own, registered beside the built-in ones through the public registry,
//! trains and evaluates through the same command lines as they do: its `[env]` table is read
//! from `--config`, its checkpoints name it, `eval <name>` runs its own evaluation, and bad
//! input to it exits with 2 naming the field.

use knotfly_envs::seeding::mix;
use knotfly_envs::{Env, EnvError, EnvSpec, Step};
use knotfly_policies::{Checkpoint, FastPolicy};
use knotfly_training::cli;
use knotfly_training::config::{EvaluationConfig, TrainConfig};
use knotfly_training::registry::{Registry, RegistryError};
use knotfly_training::task::{CommandError, NoFlags, NoPreset, RunOf, Task};
use knotfly_training::trainer::{Callbacks, TrainError, TrainSummary, TrainTask, train_task};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Steps per homing episode.
const STEPS: u32 = 16;

/// A point on a line, pushed towards 0: reward −penalty · x² per step.
struct Homing {
    penalty: f64,
    x: f64,
    steps: u32,
    stream: u64,
}

impl Homing {
    fn new(penalty: f64) -> Self {
        Self {
            penalty,
            x: 0.0,
            steps: 0,
            stream: 1,
        }
    }

    fn observe(&self, observation: &mut [f32]) {
        observation[0] = self.x as f32;
    }
}

impl Env for Homing {
    fn spec(&self) -> EnvSpec {
        EnvSpec::continuous(1, vec![-1.0], vec![1.0])
    }

    fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<(), EnvError> {
        if let Some(seed) = seed {
            self.stream = seed;
        }
        self.stream = mix(self.stream);
        self.x = (self.stream >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        self.steps = 0;
        self.observe(observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Result<Step, EnvError> {
        self.x += 0.2 * f64::from(action[0].clamp(-1.0, 1.0));
        self.steps += 1;
        self.observe(observation);
        Ok(Step {
            reward: -self.penalty * self.x * self.x,
            terminated: false,
            truncated: self.steps >= STEPS,
        })
    }
}

/// The mean return of `episodes` homing episodes from `seed` under `checkpoint`.
fn mean_return(checkpoint: &Checkpoint, penalty: f64, episodes: u64, seed: u64) -> f64 {
    let mut policy = FastPolicy::new(checkpoint);
    let (mut obs, mut action) = ([0.0f32], [0.0f32]);
    let mut total = 0.0;
    for i in 0..episodes {
        let mut env = Homing::new(penalty);
        env.reset(Some(seed + i), &mut obs).unwrap();
        loop {
            policy.act_into(&obs, &mut action).unwrap();
            let step = env.step(&action, &mut obs).unwrap();
            total += step.reward;
            if step.truncated {
                break;
            }
        }
    }
    total / episodes as f64
}

/// The toy task's `[env]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct HomingOptions {
    penalty: f64,
}

impl Default for HomingOptions {
    fn default() -> Self {
        Self { penalty: 1.0 }
    }
}

/// `eval homing`'s arguments.
#[derive(Debug, clap::Args)]
struct HomingEvalArgs {
    #[arg(long)]
    checkpoint: PathBuf,
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Where the mean return is written.
    #[arg(long)]
    out: PathBuf,
}

struct HomingTask;

/// The loop's view of it: a fresh environment and a held-out score.
struct HomingTraining {
    penalty: f64,
}

impl TrainTask for HomingTraining {
    type Env = Homing;

    fn name(&self) -> &str {
        "homing"
    }

    fn make_env(&self) -> Result<Homing, TrainError> {
        Ok(Homing::new(self.penalty))
    }

    fn score(&self, checkpoint: &Checkpoint, episodes: u64, seed: u64) -> Result<f64, TrainError> {
        Ok(mean_return(checkpoint, self.penalty, episodes, seed))
    }
}

/// Why a homing run is refused.
#[derive(Debug, thiserror::Error)]
#[error("config field `env.penalty`: {0} must be positive")]
struct BadPenalty(f64);

impl Task for HomingTask {
    type Preset = NoPreset;
    type Env = HomingOptions;
    type TrainFlags = NoFlags;
    type EvalArgs = HomingEvalArgs;

    fn name(&self) -> &'static str {
        "homing"
    }

    fn about(&self) -> &'static str {
        "Push a point on a line home."
    }

    fn eval_about(&self) -> &'static str {
        "Homing episodes under a trained policy."
    }

    fn defaults(&self, _preset: NoPreset) -> TrainConfig<HomingOptions> {
        let mut config = TrainConfig::<HomingOptions>::default();
        config.ppo.total_steps = 2048;
        config.ppo.num_envs = 4;
        config.ppo.num_steps = 64;
        config.ppo.num_minibatches = 4;
        config.evaluation = EvaluationConfig {
            every_steps: 512,
            episodes: 4,
            seed: 7,
        };
        config
    }

    fn check(&self, run: &RunOf<Self>) -> Result<(), knotfly_training::task::BoxError> {
        let penalty = run.config.env.penalty;
        if !(penalty.is_finite() && penalty > 0.0) {
            return Err(BadPenalty(penalty).into());
        }
        Ok(())
    }

    fn train(
        &self,
        run: &RunOf<Self>,
        callbacks: &mut (dyn Callbacks + Send),
    ) -> Result<TrainSummary, TrainError> {
        let task = HomingTraining {
            penalty: run.config.env.penalty,
        };
        train_task(&task, &run.options(), callbacks)
    }

    fn eval(&self, args: HomingEvalArgs) -> Result<(), CommandError> {
        let checkpoint = Checkpoint::load(&args.checkpoint).map_err(CommandError::bad_input)?;
        let mean = mean_return(&checkpoint, 1.0, args.episodes, 1);
        std::fs::write(&args.out, format!("{} {mean}", args.episodes)).map_err(CommandError::failed)
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("knotfly-registry-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn path(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

#[test]
fn a_registered_task_trains_and_evaluates_through_the_command_lines() {
    let registry = Registry::builtin().with(HomingTask).unwrap();
    let help = cli::train_command(&registry).render_help().to_string();
    assert!(
        help.contains("homing") && help.contains("Push a point"),
        "{help}"
    );
    assert!(help.contains("replanner"), "{help}");

    let dir = scratch("homing");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("homing.toml");
    std::fs::write(&config, "[env]\npenalty = 2.5\n").unwrap();
    let out = dir.join("run");
    let summary = cli::train(
        &registry,
        [
            "train",
            "homing",
            "--steps",
            "1024",
            "--config",
            &path(&config),
            "--out",
            &path(&out),
        ],
    )
    .unwrap();
    assert_eq!(summary.steps, 1024);
    assert!(summary.best_score.is_finite() && summary.best_score < 0.0);
    let best = out.join("checkpoints/best");
    let checkpoint = Checkpoint::load(&best).unwrap();
    assert_eq!(checkpoint.meta.task, "homing");
    // The [env] table reached the run, and is saved for a resume.
    let trainer: serde_json::Value =
        serde_json::from_slice(&std::fs::read(best.join("trainer.json")).unwrap()).unwrap();
    assert_eq!(trainer["run"]["config"]["env"]["penalty"], 2.5);

    let report = dir.join("eval.txt");
    cli::eval(
        &registry,
        [
            "eval",
            "homing",
            "--checkpoint",
            &path(&best),
            "--episodes",
            "6",
            "--out",
            &path(&report),
        ],
    )
    .unwrap();
    let text = std::fs::read_to_string(&report).unwrap();
    let (episodes, mean) = text.split_once(' ').unwrap();
    assert_eq!(episodes, "6");
    let mean: f64 = mean.parse().unwrap();
    assert_eq!(mean, mean_return(&checkpoint, 1.0, 6, 1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_to_a_registered_task_is_refused_with_2_naming_the_field() {
    let registry = Registry::builtin().with(HomingTask).unwrap();
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let refused = |toml: &str| -> CommandError {
        let config = dir.join("bad.toml");
        std::fs::write(&config, toml).unwrap();
        let out = dir.join("run");
        let args = [
            "train",
            "homing",
            "--config",
            &path(&config),
            "--out",
            &path(&out),
        ];
        let error = cli::train(&registry, args).unwrap_err();
        assert!(!out.join("checkpoints").exists(), "{toml}: trained anyway");
        error
    };
    let negative = refused("[env]\npenalty = -1.0\n");
    assert_eq!(negative.exit_code(), 2);
    assert!(negative.to_string().contains("env.penalty"), "{negative}");
    let unknown = refused("[env]\nreplanner_episodes = \"repair\"\n");
    assert_eq!(unknown.exit_code(), 2);
    assert!(
        unknown
            .to_string()
            .contains("unknown field `replanner_episodes`"),
        "{unknown}"
    );
    // A flag of another task is no flag of this one.
    let error = cli::train(&registry, ["train", "homing", "--decision", "horizon"]).unwrap_err();
    assert_eq!(error.exit_code(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_name_is_registered_once_and_never_as_an_eval_tool() {
    let registry = Registry::builtin().with(HomingTask).unwrap();
    assert!(registry.find("homing").is_some());
    let names: Vec<&str> = registry.tasks().map(|t| t.name()).collect();
    assert_eq!(
        names,
        [
            "pendulum",
            "cartpole",
            "replanner",
            "tracker",
            "tracker-direct",
            "homing"
        ]
    );
    assert_eq!(
        registry.with(HomingTask).err(),
        Some(RegistryError::Duplicate("homing"))
    );

    struct Report;
    impl Task for Report {
        type Preset = NoPreset;
        type Env = HomingOptions;
        type TrainFlags = NoFlags;
        type EvalArgs = HomingEvalArgs;
        fn name(&self) -> &'static str {
            "report"
        }
        fn about(&self) -> &'static str {
            ""
        }
        fn eval_about(&self) -> &'static str {
            ""
        }
        fn defaults(&self, preset: NoPreset) -> TrainConfig<HomingOptions> {
            HomingTask.defaults(preset)
        }
        fn train(
            &self,
            run: &RunOf<Self>,
            callbacks: &mut (dyn Callbacks + Send),
        ) -> Result<TrainSummary, TrainError> {
            HomingTask.train(run, callbacks)
        }
        fn eval(&self, args: HomingEvalArgs) -> Result<(), CommandError> {
            HomingTask.eval(args)
        }
    }
    assert_eq!(
        Registry::new().with(Report).err(),
        Some(RegistryError::Reserved("report"))
    );
}
