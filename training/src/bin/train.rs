//! `train`: train a PPO agent on a knotfly task (docs/cli.md). Bad input exits with code 2.

use clap::Parser;
use knotfly_envs::replanner::Preset;
use knotfly_training::cli::TrainCli;
use knotfly_training::run_dir::{Existing, RunDirError, RunDirectory};
use knotfly_training::tasks::{ConfigFileError, Task, TrainConfig};
use knotfly_training::train::{TrainError, TrainRun, default_out_dir, train};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What can go wrong before or during training.
#[derive(Debug, thiserror::Error)]
enum Error {
    #[error("{0}")]
    ConfigFile(#[from] ConfigFileError),
    #[error("{0}")]
    Config(#[from] knotfly_agents::ConfigError),
    #[error("{0}")]
    Train(#[from] TrainError),
    #[error("cannot install the Ctrl-C handler: {0}")]
    Signal(#[from] ctrlc::Error),
    #[error("{0}")]
    RunDir(#[from] RunDirError),
    #[error("{path}: field `run.config`: {message}")]
    SavedConfig {
        path: std::path::PathBuf,
        message: String,
    },
    #[error(
        "--config changes `{field}` of the run saved in {}: a resume keeps its configuration, and only the total steps may change",
        checkpoint.display()
    )]
    ResumeChangesConfig {
        field: String,
        checkpoint: std::path::PathBuf,
    },
    #[error("--decision is the replanner's; `{0}` has no decisions")]
    DecisionWithoutReplanner(&'static str),
}

impl Error {
    fn exit_code(&self) -> u8 {
        match self {
            Error::ConfigFile(_)
            | Error::Config(_)
            | Error::RunDir(_)
            | Error::DecisionWithoutReplanner(_)
            | Error::SavedConfig { .. }
            | Error::ResumeChangesConfig { .. }
            | Error::Train(TrainError::NothingToTrain { .. }) => 2,
            Error::Train(TrainError::Ppo(knotfly_agents::PpoError::Config(_))) => 2,
            Error::Train(
                TrainError::World(_) | TrainError::TrackerWorld(_) | TrainError::Config(_),
            ) => 2,
            Error::Train(TrainError::Ppo(knotfly_agents::PpoError::Resume(_))) => 2,
            Error::Train(TrainError::Ppo(knotfly_agents::PpoError::Checkpoint(_))) => 2,
            Error::Train(TrainError::Device(_)) => 2,
            _ => 1,
        }
    }
}

fn main() -> ExitCode {
    let cli = TrainCli::parse();
    match run(cli) {
        Ok(false) => ExitCode::SUCCESS,
        Ok(true) => ExitCode::from(130),
        Err(e) => {
            eprintln!("train: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// The world preset a checkpoint was trained on (a tracker checkpoint without one is `thesis`).
fn saved_preset(dir: &std::path::Path, task: Task) -> Result<Option<Preset>, Error> {
    let checkpoint = knotfly_policies::Checkpoint::load(dir)
        .map_err(|e| TrainError::Ppo(knotfly_agents::PpoError::Checkpoint(e)))?;
    Ok(match checkpoint.meta.preset {
        Some(name) => name.parse().ok(),
        None if task == Task::Tracker => Some(Preset::Thesis),
        None => None,
    })
}

/// The configuration a resume of checkpoint `dir` trains with: the saved run's, whole (PPO from
/// `trainer.json` → `config`, evaluation and env options from `run.config`). With `--config`
/// (`given`), `asked` (that file over the defaults, with the flags) must equal it in everything
/// but the total steps, which it may raise. A checkpoint saved before the run state held the
/// configuration resumes with the task's evaluation and env options, as it did then.
fn resumed_config(
    dir: &std::path::Path,
    task: Task,
    asked: &TrainConfig,
    given: bool,
) -> Result<TrainConfig, Error> {
    let saved = knotfly_agents::resume::TrainerState::load(dir)
        .map_err(|e| TrainError::Ppo(knotfly_agents::PpoError::Resume(e)))?;
    let trainer = dir.join(knotfly_agents::resume::TRAINER_FILE);
    let mut config = match saved.run.get("config") {
        Some(rest) if !rest.is_null() => serde_json::from_value::<TrainConfig>(rest.clone())
            .map_err(|e| Error::SavedConfig {
                path: trainer.clone(),
                message: e.to_string(),
            })?,
        _ => {
            eprintln!(
                "train: warning: {} holds no evaluation or env options (saved before they were recorded): the task's defaults (or --config's) are used",
                trainer.display()
            );
            let mut old = asked.clone();
            // The decision is the checkpoint's.
            if task == Task::Replanner {
                let checkpoint = knotfly_policies::Checkpoint::load(dir)
                    .map_err(|e| TrainError::Ppo(knotfly_agents::PpoError::Checkpoint(e)))?;
                old.env.replanner_decision =
                    knotfly_policies::replanner::checkpoint_decision(&checkpoint.meta).ok();
            }
            old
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
            return Err(Error::ResumeChangesConfig {
                field,
                checkpoint: dir.to_path_buf(),
            });
        }
        config.ppo.total_steps = asked.ppo.total_steps;
    }
    Ok(config)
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

fn run(cli: TrainCli) -> Result<bool, Error> {
    // Ctrl-C finishes the current update, writes checkpoints/last, flushes TensorBoard, exits 130.
    let interrupt = Arc::new(AtomicBool::new(false));
    let flag = interrupt.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))?;
    // A device this build cannot use is refused before anything is read or written.
    cli.device.training_device().map_err(TrainError::from)?;
    let preset = match &cli.resume {
        Some(dir) => saved_preset(dir, cli.task)?
            .or(cli.preset)
            .unwrap_or(Preset::Default),
        None => cli.preset.unwrap_or(Preset::Default),
    };
    let defaults = cli.task.default_config(preset);
    let mut config = match &cli.config {
        Some(path) => TrainConfig::from_file(&defaults, path)?,
        None => defaults,
    };
    if let Some(steps) = cli.steps {
        config.ppo.total_steps = steps;
    }
    if let Some(envs) = cli.envs {
        config.ppo.num_envs = envs as usize;
    }
    if let Some(seed) = cli.seed {
        config.ppo.seed = seed;
    }
    if let Some(decision) = cli.decision {
        if cli.task != Task::Replanner {
            return Err(Error::DecisionWithoutReplanner(cli.task.name()));
        }
        config.env.replanner_decision = Some(decision);
    }
    config.ppo.validate()?;
    config.validate().map_err(TrainError::from)?;
    if let Some(dir) = &cli.resume {
        config = resumed_config(dir, cli.task, &config, cli.config.is_some())?;
        if let Some(steps) = cli.steps {
            config.ppo.total_steps = steps;
        }
    }
    let out = match (&cli.out, &cli.resume) {
        (Some(out), _) => out.clone(),
        // runs/X/checkpoints/last → runs/X
        (None, Some(dir)) => dir
            .parent()
            .and_then(|p| p.parent())
            .map(|p| p.to_path_buf())
            .unwrap_or_default(),
        (None, None) => default_out_dir(cli.task),
    };
    // One run owns its directory: refused while another trains there, or when it holds a run
    // that is neither resumed nor overwritten (docs/cli.md).
    let existing = match (&cli.resume, cli.overwrite) {
        (Some(_), _) => Existing::Resume,
        (None, true) => Existing::MoveAside,
        (None, false) => Existing::Refuse,
    };
    let claimed = RunDirectory::claim(&out, existing)?;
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
    let run = TrainRun {
        task: cli.task,
        preset,
        config,
        out,
        resume: cli.resume.clone(),
        device: cli.device,
        interrupt: Some(interrupt.clone()),
    };
    // Training runs whole updates of num_envs × num_steps samples.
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
    println!(
        "training {} for {planned} steps{rounded} ({} envs, seed {}) into {}",
        run.task.name(),
        run.config.ppo.num_envs,
        run.config.ppo.seed,
        run.out.display()
    );
    // The loop runs all Burn work inside one rayon pool (docs/training.md).
    let summary = train(&run, &mut ())?;
    println!(
        "done: {} steps{} in {:.1} s ({:.0} steps/s; rollout {:.1} s, update {:.1} s); last score {:.4}, best {:.4}; checkpoints in {}",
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
    Ok(summary.interrupted)
}
