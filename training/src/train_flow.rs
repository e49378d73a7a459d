//! How `train <task>` runs any [`Task`] (docs/cli.md): its command line (the flags every task
//! takes, `--preset` where it has presets, and its own), the configuration (defaults, then the
//! `--config` file, then the flags), a resume's saved configuration, the run directory, and the
//! lines it prints. Bad input is refused with exit code 2 before anything is written.

use crate::config::{EnvTable, TrainConfig};
use crate::run_dir::{Existing, RunDirectory};
use crate::task::{CommandError, RunOf, Task, TrainRun, WorldPreset};
use crate::trainer::{Callbacks, TrainError, TrainSummary};
use clap::{Arg, ArgMatches, Args, Command, FromArgMatches};
use knotfly_agents::PpoError;
use knotfly_agents::resume::{TRAINER_FILE, TrainerState};
use knotfly_policies::Checkpoint;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The flags `train <task>` takes for every task.
#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Environment steps to train for (overrides the config).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=knotfly_agents::config::MAX_TOTAL_STEPS))]
    pub steps: Option<u64>,
    /// Parallel environments (overrides the config).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=knotfly_agents::config::MAX_ENVS as u64))]
    pub envs: Option<u64>,
    /// Run seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory (default: `runs/<task>-<unix time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// TOML file overriding the task's default hyper-parameters. With --resume it must give the
    /// saved run's configuration, and may change only the total steps.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Train into an --out that already holds a run: that run is moved aside to
    /// `<out>.previous-<n>` first (without it, such an --out is refused).
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Continue the run saved in this checkpoint directory (e.g. runs/X/checkpoints/last), with
    /// its saved configuration; --steps may raise the total (the learning-rate schedule then
    /// follows the new total).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Start a fresh run from this checkpoint's policy (fine-tuning): its actor and observation
    /// statistics, which stay frozen; a fresh critic, log σ and optimizer. The checkpoint must be
    /// of this task and preset, with this run's network; `[ppo] value_warmup_updates` trains
    /// the critic alone first. The policy is scored before the first update.
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// Where Burn trains: `cpu`, `wgpu` or `cuda` (the GPU ones need the binary built with the
    /// `wgpu` or `cuda` feature; docs/training.md, "Devices").
    #[arg(long, value_parser = crate::values::parse_device, default_value = "cpu")]
    pub device: knotfly_agents::ComputeDevice,
}

/// `train <name>`'s command line for `task`.
pub fn command<T: Task>(task: &T) -> Command {
    // Negative numbers reach the value parsers (and get "invalid value '-5' for '--steps'"), not
    // clap's "unexpected argument '-5'" with a tip that does not help.
    let mut command = Command::new(task.name()).allow_negative_numbers(true);
    let presets = T::Preset::all();
    if presets.len() > 1 {
        let names: Vec<&'static str> = presets.iter().map(|p| p.name()).collect();
        command = command.arg(
            Arg::new("preset")
                .long("preset")
                .value_name("PRESET")
                .value_parser(clap::builder::PossibleValuesParser::new(names))
                .help(format!(
                    "World preset (default `{}`, or the resumed checkpoint's)",
                    presets[0].name()
                )),
        );
    }
    // The flag structs' own doc comments would otherwise be the command's description.
    T::TrainFlags::augment_args(TrainArgs::augment_args(command)).about(task.about())
}

/// The checks that `train` makes of a configuration before any work: the PPO fields and the
/// evaluation schedule.
pub fn validate<E>(config: &TrainConfig<E>) -> Result<(), CommandError> {
    config.ppo.validate().map_err(CommandError::bad_input)?;
    config
        .evaluation
        .validate()
        .map_err(CommandError::bad_input)
}

/// What can go wrong in resolving a run, besides the task's own errors.
#[derive(Debug, thiserror::Error)]
enum FlowError {
    #[error("{path}: field `run.config`: {message}")]
    SavedConfig { path: PathBuf, message: String },
    #[error(
        "--config changes `{field}` of the run saved in {}: a resume keeps its configuration, and only the total steps may change",
        checkpoint.display()
    )]
    ResumeChangesConfig { field: String, checkpoint: PathBuf },
    #[error("the configuration is given twice: as --config {} and as {origin}", path.display())]
    ConfigTwice { path: PathBuf, origin: String },
    #[error("{origin}: {message}")]
    ConfigText { origin: String, message: String },
}

/// What a run is given besides its command line: by the `train` binary, its Ctrl-C flag; by a
/// program (`knotfly.train` in Python), also the configuration as TOML text.
#[derive(Debug, Clone, Default)]
pub struct Launch {
    /// Set to stop the run after the current update, with `checkpoints/last` written.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// The configuration `--config` would read from a file, as text.
    pub config: Option<ConfigText>,
}

/// A configuration given as TOML text, and what its errors call it.
#[derive(Debug, Clone)]
pub struct ConfigText {
    /// The name errors give it (as they give `--config`'s path), e.g. `knotfly.train(config=)`.
    pub origin: String,
    pub text: String,
}

/// Runs `train <task>` from its parsed command line: resolves the run, refuses bad input with
/// exit code 2, trains, and prints the plan and the summary.
pub fn train<T: Task>(
    task: &T,
    matches: &ArgMatches,
    launch: &Launch,
    callbacks: &mut (dyn Callbacks + Send),
) -> Result<TrainSummary, CommandError> {
    let args = TrainArgs::from_arg_matches(matches).map_err(CommandError::bad_input)?;
    let run = resolve(task, &args, matches, launch)?;
    task.check(&run).map_err(CommandError::bad_input)?;
    // Held until the run ends: another `train` into the same directory is refused meanwhile.
    let _claimed = claim(&run.out, run.resume.is_some(), args.overwrite)?;
    match task.plan(&run) {
        Some(plan) => println!("{plan}"),
        None => println!("{}", ppo_plan(task.name(), &run)),
    }
    // The loop runs all Burn work inside one rayon pool (docs/training.md).
    let summary = task
        .train(&run, callbacks)
        .map_err(|e| CommandError::new(train_error_code(&e), e))?;
    let steps = match summary.steps {
        // A run that trains no PPO steps (a distillation) says only its time.
        0 => format!("done in {:.1} s", summary.seconds),
        _ => format!(
            "done: {} steps{} in {:.1} s ({:.0} steps/s; rollout {:.1} s, update {:.1} s)",
            summary.steps,
            if summary.steps_this_run == summary.steps {
                String::new()
            } else {
                format!(" ({} after the resumed checkpoint)", summary.steps_this_run)
            },
            summary.seconds,
            summary.steps_per_second(),
            summary.rollout_seconds,
            summary.update_seconds,
        ),
    };
    println!(
        "{steps}; last score {:.4}, best {:.4}; checkpoints in {}",
        summary.last_score,
        summary.best_score,
        summary.checkpoints.display()
    );
    if summary.interrupted {
        eprintln!(
            "train: interrupted; resume with --resume {}",
            summary.checkpoints.join("last").display()
        );
    }
    Ok(summary)
}

/// The PPO run's plan: whole updates of num_envs × num_steps samples.
fn ppo_plan<P, E>(task: &str, run: &TrainRun<P, E>) -> String {
    let ppo = &run.config.ppo;
    let planned = ppo.num_updates() * ppo.batch_size() as u64;
    let rounded = match planned == ppo.total_steps {
        true => String::new(),
        false => format!(
            " ({} asked, in whole updates of {})",
            ppo.total_steps,
            ppo.batch_size()
        ),
    };
    format!(
        "training {task} for {planned} steps{rounded} ({} envs, seed {}) into {}",
        ppo.num_envs,
        ppo.seed,
        run.out.display()
    )
}

/// The exit code of a training that stopped on `error`: 2 where the input was bad (the
/// configuration, the resumed files, the device), 1 where the run itself failed.
fn train_error_code(error: &TrainError) -> u8 {
    match error {
        TrainError::NothingToTrain { .. }
        | TrainError::Device(_)
        | TrainError::Ppo(
            PpoError::Config(_)
            | PpoError::Resume(_)
            | PpoError::Checkpoint(_)
            | PpoError::WarmStart(_),
        ) => 2,
        _ => 1,
    }
}

/// The run `train <task>` is asked for: the preset (the resumed checkpoint's, else `--preset`,
/// else the default), the configuration (the defaults, the `--config` file, the flags; a
/// resume's saved one), the run directory and the device, from the common flags `args` and the
/// task's own in `matches`.
pub fn resolve<T: Task>(
    task: &T,
    args: &TrainArgs,
    matches: &ArgMatches,
    launch: &Launch,
) -> Result<RunOf<T>, CommandError> {
    let flags = T::TrainFlags::from_arg_matches(matches).map_err(CommandError::bad_input)?;
    // A device this build cannot use is refused before anything is read or written.
    args.device
        .training_device()
        .map_err(CommandError::bad_input)?;
    let asked = matches
        .try_get_one::<String>("preset")
        .ok()
        .flatten()
        .and_then(|name| T::Preset::all().iter().copied().find(|p| p.name() == name));
    let saved = match &args.resume {
        Some(dir) => {
            let checkpoint = Checkpoint::load(dir).map_err(CommandError::bad_input)?;
            task.checkpoint_preset(&checkpoint.meta)
        }
        None => None,
    };
    let preset = saved.or(asked).unwrap_or(T::Preset::all()[0]);
    let init = match &args.init {
        Some(dir) => Some(initial_policy(task, dir, preset)?),
        None => None,
    };
    let defaults = task.defaults(preset);
    let mut config = match (&args.config, &launch.config) {
        (Some(path), Some(given)) => {
            return Err(CommandError::bad_input(FlowError::ConfigTwice {
                path: path.clone(),
                origin: given.origin.clone(),
            }));
        }
        (Some(path), None) => {
            TrainConfig::from_file(&defaults, path).map_err(CommandError::bad_input)?
        }
        (None, Some(given)) => {
            TrainConfig::from_toml(&defaults, &given.text).map_err(|message| {
                CommandError::bad_input(FlowError::ConfigText {
                    origin: given.origin.clone(),
                    message,
                })
            })?
        }
        (None, None) => defaults,
    };
    let config_given = args.config.is_some() || launch.config.is_some();
    if let Some(steps) = args.steps {
        config.ppo.total_steps = steps;
    }
    if let Some(envs) = args.envs {
        config.ppo.num_envs = envs as usize;
    }
    if let Some(seed) = args.seed {
        config.ppo.seed = seed;
    }
    task.apply_flags(&flags, &mut config);
    validate(&config)?;
    if let Some(dir) = &args.resume {
        config = resumed_config(task.name(), dir, &config, config_given)?;
        if let Some(steps) = args.steps {
            config.ppo.total_steps = steps;
        }
    }
    let out = match (&args.out, &args.resume) {
        (Some(out), _) => out.clone(),
        // runs/X/checkpoints/last → runs/X
        (None, Some(dir)) => dir
            .parent()
            .and_then(|p| p.parent())
            .map(|p| p.to_path_buf())
            .unwrap_or_default(),
        (None, None) => default_out_dir(task.name()),
    };
    Ok(TrainRun {
        preset,
        config,
        out,
        resume: args.resume.clone(),
        init,
        device: args.device,
        interrupt: launch.interrupt.clone(),
    })
}

/// Why `--init` refused a checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    #[error("--init {path}: a checkpoint of task `{found}`, not `{expected}`")]
    Task {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("--init {path}: trained on preset `{found}`, this run is on `{expected}`")]
    Preset {
        path: PathBuf,
        found: String,
        expected: String,
    },
}

/// The policy `--init dir` starts from: a checkpoint of `task` on `preset`.
fn initial_policy<T: Task>(
    task: &T,
    dir: &Path,
    preset: T::Preset,
) -> Result<Checkpoint, CommandError> {
    let checkpoint = Checkpoint::load(dir).map_err(CommandError::bad_input)?;
    let path = dir.to_path_buf();
    if checkpoint.meta.task != task.name() {
        let found = checkpoint.meta.task.clone();
        let expected = task.name().to_string();
        let error = InitError::Task {
            path,
            found,
            expected,
        };
        return Err(CommandError::bad_input(error));
    }
    match task.checkpoint_preset(&checkpoint.meta) {
        Some(found) if found.name() == preset.name() => Ok(checkpoint),
        // A task with one preset names none in its checkpoints.
        None if T::Preset::all().len() == 1 => Ok(checkpoint),
        found => Err(CommandError::bad_input(InitError::Preset {
            path,
            found: found.map_or("unknown", |p| p.name()).to_string(),
            expected: preset.name().to_string(),
        })),
    }
}

/// Claims the run directory: refused while another run trains there, or when it holds a run
/// that is neither resumed nor overwritten (docs/cli.md).
fn claim(out: &Path, resume: bool, overwrite: bool) -> Result<RunDirectory, CommandError> {
    let existing = match (resume, overwrite) {
        (true, _) => Existing::Resume,
        (false, true) => Existing::MoveAside,
        (false, false) => Existing::Refuse,
    };
    let claimed = RunDirectory::claim(out, existing).map_err(CommandError::bad_input)?;
    if let Some(aside) = &claimed.moved_aside {
        eprintln!(
            "train: moved the run in {} aside to {}",
            out.display(),
            aside.display()
        );
    }
    if let Some(owner) = &claimed.stale_owner {
        eprintln!(
            "train: warning: took over the lock of {}, left by process {owner}, which ended without finishing",
            out.display()
        );
    }
    Ok(claimed)
}

/// The configuration a resume of checkpoint `dir` trains with: the saved run's, whole (PPO from
/// `trainer.json` → `config`, evaluation and env options from `run.config`). With `--config`
/// (`given`), `asked` (that file over the defaults, with the flags) must equal it in everything
/// but the total steps, which it may raise. A checkpoint saved before the run state held the
/// configuration resumes with the task's evaluation and env options, as it did then.
fn resumed_config<E: EnvTable>(
    task: &str,
    dir: &Path,
    asked: &TrainConfig<E>,
    given: bool,
) -> Result<TrainConfig<E>, CommandError> {
    let saved = TrainerState::load(dir)
        .map_err(|e| CommandError::bad_input(TrainError::Ppo(PpoError::Resume(e))))?;
    let trainer = dir.join(TRAINER_FILE);
    let mut config = match saved.run.get("config") {
        Some(rest) if !rest.is_null() => saved_config(task, rest.clone()).map_err(|message| {
            CommandError::bad_input(FlowError::SavedConfig {
                path: trainer.clone(),
                message,
            })
        })?,
        _ => {
            eprintln!(
                "train: warning: {} holds no evaluation or env options (saved before they were recorded): the task's defaults (or --config's) are used",
                trainer.display()
            );
            asked.clone()
        }
    };
    config.ppo = saved.config;
    if given {
        let mut wanted = asked.clone();
        wanted.ppo.total_steps = config.ppo.total_steps;
        let (a, b) = (
            serde_json::to_value(&wanted).unwrap_or_default(),
            serde_json::to_value(&config).unwrap_or_default(),
        );
        if let Some(field) = first_difference(&a, &b, String::new()) {
            return Err(CommandError::bad_input(FlowError::ResumeChangesConfig {
                field,
                checkpoint: dir.to_path_buf(),
            }));
        }
        config.ppo.total_steps = asked.ppo.total_steps;
    }
    Ok(config)
}

/// A saved `run.config` ({evaluation, env}) with the PPO fields the loop saves apart. Before each
/// task had its own `[env]` table, `env` held every built-in task's keys, each named after its
/// task (`replanner_…`, `tracker_…`): such a table keeps its own task's keys.
fn saved_config<E: EnvTable>(
    task: &str,
    mut rest: serde_json::Value,
) -> Result<TrainConfig<E>, String> {
    let strict = serde_json::from_value::<TrainConfig<E>>(rest.clone());
    let Err(error) = strict else {
        return strict.map_err(|e| e.to_string());
    };
    let prefix = format!("{task}_");
    let Some(env) = rest.get_mut("env").and_then(|v| v.as_object_mut()) else {
        return Err(error.to_string());
    };
    if env.keys().all(|k| k.starts_with(&prefix)) {
        return Err(error.to_string());
    }
    env.retain(|k, _| k.starts_with(&prefix));
    serde_json::from_value(rest).map_err(|_| error.to_string())
}

/// The dotted path of the first field where `a` and `b` differ (`None` when equal).
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, path: String) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let field = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, field),
                    _ => Some(field),
                }
            })
        }
        _ if a == b => None,
        _ => Some(if path.is_empty() {
            "(the whole config)".into()
        } else {
            path
        }),
    }
}

/// The default run directory: `runs/<task>-<unix seconds>`.
pub fn default_out_dir(task: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    Path::new("runs").join(format!("{task}-{secs}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NoEnvOptions;
    use serde_json::json;

    #[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Options {
        replanner_episodes: String,
    }

    #[test]
    fn an_old_flat_env_table_keeps_its_own_tasks_keys() {
        let rest = json!({
            "evaluation": {"every_steps": 5, "episodes": 2, "seed": 3},
            "env": {"replanner_episodes": "repair", "tracker_residual_bound": 0.1},
        });
        let config: TrainConfig<Options> = saved_config("replanner", rest.clone()).unwrap();
        assert_eq!(config.env.replanner_episodes, "repair");
        assert_eq!(config.evaluation.episodes, 2);
        let sanity: TrainConfig<NoEnvOptions> = saved_config("pendulum", rest).unwrap();
        assert_eq!(sanity.evaluation.every_steps, 5);
        // A key of its own that is wrong stays an error.
        let wrong = json!({"env": {"replanner_bogus": 1}});
        assert!(saved_config::<Options>("replanner", wrong).is_err());
    }

    #[test]
    fn the_first_difference_is_named_by_its_dotted_path() {
        let a = json!({"env": {"forest": {"side": 20.0}}, "ppo": {"seed": 1}});
        let b = json!({"env": {"forest": {"side": 24.0}}, "ppo": {"seed": 1}});
        assert_eq!(
            first_difference(&a, &b, String::new()).as_deref(),
            Some("env.forest.side")
        );
        assert_eq!(first_difference(&a, &a, String::new()), None);
    }
}
