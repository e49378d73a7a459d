//! The checkpoint format of docs/checkpoint-format.md: a directory with
//!
//! * `policy.safetensors` — every parameter as an f32 tensor under a stable name:
//!   `actor.{i}.weight` `[d_in, d_out]` and `actor.{i}.bias` `[d_out]` for layer i (y = x·W + b,
//!   Burn's layout: transpose W for PyTorch's `nn.Linear`), the same for `critic.{i}.*`, and
//!   for a Gaussian policy `log_std` `[action_dim]` (unclamped; a categorical one has none);
//! * `policy.json` — [`CheckpointMeta`]: format version, task, preset, observation/action spec
//!   and bounds, network config, observation-normalisation statistics, training config, steps,
//!   seed, crate version and git commit.
//!
//! Writing is atomic: both files go to a temporary sibling directory, are fsynced, and the
//! directory is swapped into place ([`write_dir_atomically`]), so at every instant — also when
//! the writer is killed mid-write — the directory holds the old checkpoint or the new one, never
//! a mixture or nothing. Loading validates everything — version, fields, dimensions, tensor
//! names, shapes, dtypes, finiteness — and returns a [`CheckpointError`] naming the file and
//! what is wrong. The files load in Python with `safetensors.numpy.load_file` and `json.load`.
//!
//! A [`Checkpoint`] is the two files' contents — metadata and named f32 tensors — with no
//! network library behind it: serving reads it straight into the fast path
//! ([`crate::FastPolicy`]), training builds its Burn network from it
//! (`knotfly_agents::network::ActorCritic::from_checkpoint`) and back
//! (`ActorCritic::named_tensors`).

use crate::checksum::{self, Checksums, Mismatch};
use crate::network::{ActionDistribution, NetworkConfig};
use crate::normalization::RunningMeanStd;
use knotfly_envs::env::{ActionSpace, EnvSpec, EnvSpecFile};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The version this code writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// The weights file inside a checkpoint directory.
pub const WEIGHTS_FILE: &str = "policy.safetensors";
/// The metadata file inside a checkpoint directory.
pub const META_FILE: &str = "policy.json";

/// Everything in `policy.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    pub format_version: u32,
    /// `pendulum`, `replanner` or `tracker`.
    pub task: String,
    /// The world preset (`thesis`, `default`), where the task has presets.
    pub preset: Option<String>,
    pub env: EnvSpec,
    pub network: NetworkConfig,
    /// Applied, frozen, to every observation before the network sees it.
    pub observation_normalization: RunningMeanStd,
    /// The training configuration that produced the weights, as it was given.
    pub training: serde_json::Value,
    /// Environment steps trained.
    pub steps: u64,
    pub seed: u64,
    pub crate_version: String,
    pub git_commit: Option<String>,
    /// Set for a residual policy: its action corrects this base controller's command
    /// ([`crate::tracker::residual`]). Absent for a policy that commands directly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual: Option<ResidualBase>,
    /// Set for a replanner *repair* policy: it acts only where the check rejects the action
    /// origin, and observes the task's observation followed by the origin's scores and their
    /// slopes (`knotfly_envs::replanner::observation::write_repair`). Absent (false) for a policy
    /// that relocates every decision.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub repair: bool,
    /// For a replanner policy, the decision it acts in (`knot` or `horizon`,
    /// `knotfly_envs::replanner::DecisionKind`). Absent: the knot decision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<String>,
    /// The task's observations the policy sees at once, newest first (a frame stack,
    /// `knotfly_envs::FrameStack`): `env.observation_dim` is this many times the task's own.
    /// Absent: 1, the observation alone.
    #[serde(
        default = "one_observation",
        skip_serializing_if = "is_one_observation"
    )]
    pub observation_history: usize,
    /// Checksums of `policy.safetensors` and of this file ([`crate::checksum`]), written by every
    /// save and verified at load (a loaded checkpoint holds `None`). Absent in checkpoints
    /// written before they were recorded: those load with a warning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksums: Option<Checksums>,
}

fn one_observation() -> usize {
    1
}

fn is_one_observation(n: &usize) -> bool {
    *n == 1
}

/// The most observations a policy may stack ([`CheckpointMeta::observation_history`]).
pub const MAX_OBSERVATION_HISTORY: usize = 64;

/// The controller a residual policy corrects: the command is base + `bound` × action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResidualBase {
    /// The base controller, one of [`RESIDUAL_BASES`]: `lqr` (the tracker's tuned flatness LQR),
    /// `lqr-attitude` (the LQR on the attitude-loop model) or `mpc` (the constrained MPC on it).
    pub controller: String,
    /// Command units (radians for the tracker) per unit of action.
    pub bound: f64,
}

/// [`ResidualBase::controller`] of the tracker's LQR baseline.
pub const LQR_BASE: &str = "lqr";

/// [`ResidualBase::controller`] of the tracker's LQR on the attitude-loop model.
pub const ATTITUDE_LQR_BASE: &str = "lqr-attitude";

/// [`ResidualBase::controller`] of the tracker's constrained MPC on the attitude-loop model.
pub const MPC_BASE: &str = "mpc";

/// The base controllers a residual checkpoint may name.
pub const RESIDUAL_BASES: [&str; 3] = [LQR_BASE, ATTITUDE_LQR_BASE, MPC_BASE];

/// How a policy's action is used: what a learner does not need to know and a server must.
/// `policy.json` stores it in two fields, `residual` and `repair` (at most one of them set).
#[derive(Debug, Clone, Default, PartialEq)]
pub enum PolicyRole {
    /// The action is the command (every task's default).
    #[default]
    Direct,
    /// The action corrects a base controller's command ([`crate::tracker::residual`]).
    Residual(ResidualBase),
    /// A replanner repair policy, asked only where the check rejects the action origin
    /// ([`CheckpointMeta::repair`]).
    Repair,
}

impl CheckpointMeta {
    /// Metadata of the current format for a `task` network acting in `env`: no preset, an empty
    /// training config, step and seed 0, this crate's version, no git commit. Callers override
    /// the fields they know (`CheckpointMeta { steps, ..CheckpointMeta::new(…) }`).
    pub fn new(
        task: &str,
        env: EnvSpec,
        network: NetworkConfig,
        observation_normalization: RunningMeanStd,
    ) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            task: task.into(),
            preset: None,
            env,
            network,
            observation_normalization,
            training: serde_json::json!({}),
            steps: 0,
            seed: 0,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            git_commit: None,
            residual: None,
            repair: false,
            decision: None,
            observation_history: 1,
            checksums: None,
        }
    }

    /// How the policy's action is used (a repair flag wins over a residual base; loading refuses
    /// a file that sets both).
    pub fn role(&self) -> PolicyRole {
        match (&self.residual, self.repair) {
            (_, true) => PolicyRole::Repair,
            (Some(base), false) => PolicyRole::Residual(base.clone()),
            (None, false) => PolicyRole::Direct,
        }
    }

    /// This metadata with its role set to `role`.
    pub fn with_role(self, role: PolicyRole) -> Self {
        let (residual, repair) = match role {
            PolicyRole::Direct => (None, false),
            PolicyRole::Residual(base) => (Some(base), false),
            PolicyRole::Repair => (None, true),
        };
        Self {
            residual,
            repair,
            ..self
        }
    }
}

/// A loaded (or about to be saved) policy: metadata plus the network's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    pub meta: CheckpointMeta,
    /// Every parameter by its stable name, in [`expected_tensors`] order.
    pub tensors: Vec<NamedTensor>,
}

/// What can be wrong with a checkpoint directory.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: format_version {found} is not supported (this build reads {expected})")]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: checkpoint is for task `{found}`, expected `{expected}`")]
    WrongTask {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("{path}: not a valid safetensors file: {message}")]
    Safetensors { path: PathBuf, message: String },
    #[error("{path}: tensor `{name}` is missing")]
    MissingTensor { path: PathBuf, name: String },
    #[error("{path}: unexpected tensor `{name}`")]
    UnexpectedTensor { path: PathBuf, name: String },
    #[error("{path}: tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("{path}: tensor `{name}` has dtype {found}, expected F32")]
    Dtype {
        path: PathBuf,
        name: String,
        found: String,
    },
    #[error(
        "{path}: damaged: its checksum is {computed}, the checkpoint records {recorded} (policy.json, field `checksums`)"
    )]
    Checksum {
        path: PathBuf,
        recorded: String,
        computed: String,
    },
    #[error("{path}: tensor `{name}` element {index} is not finite")]
    NonFinite {
        path: PathBuf,
        name: String,
        index: usize,
    },
}

/// One named parameter tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

/// The names and shapes every checkpoint of this network must hold, in a fixed order.
pub fn expected_tensors(cfg: &NetworkConfig) -> Vec<(String, Vec<usize>)> {
    let mut out = Vec::new();
    for (part, value) in [("actor", false), ("critic", true)] {
        for (i, w) in cfg.layer_sizes(value).windows(2).enumerate() {
            out.push((format!("{part}.{i}.weight"), vec![w[0], w[1]]));
            out.push((format!("{part}.{i}.bias"), vec![w[1]]));
        }
    }
    if let Some(shape) = cfg.log_std_shape() {
        out.push(("log_std".to_string(), shape));
    }
    out
}

/// Inputs of the load-time probe ([`probe_actor`]), in units of the clip bound: the normalised
/// observation at 0 and at either bound, in every component.
const PROBE_INPUTS: [f32; 3] = [0.0, 1.0, -1.0];

/// Runs the actor (tanh hidden layers, a linear output; f32, as served) on the probe inputs and
/// names the first output that is not finite: weights that are finite each but overflow
/// together, which would fail at serving instead.
fn probe_actor(tensors: &[NamedTensor], meta: &CheckpointMeta) -> Option<String> {
    let sizes = meta.network.layer_sizes(false);
    // Normalised observations lie within ±clip; an unclipped normaliser is probed at ±10.
    let clip = (meta.observation_normalization.clip as f32).min(10.0);
    let layer = |i: usize, part: &str| {
        tensors
            .iter()
            .find(|t| t.name == format!("actor.{i}.{part}"))
            .map(|t| t.values.as_slice())
    };
    for scale in PROBE_INPUTS {
        let mut x = vec![scale * clip; sizes[0]];
        for (i, w) in sizes.windows(2).enumerate() {
            let (weight, bias) = (layer(i, "weight")?, layer(i, "bias")?);
            let mut y = bias.to_vec();
            for (r, xr) in x.iter().enumerate() {
                for (c, yc) in y.iter_mut().enumerate() {
                    *yc += xr * weight[r * w[1] + c];
                }
            }
            if i + 2 < sizes.len() {
                y.iter_mut().for_each(|v| *v = v.tanh());
            }
            x = y;
        }
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Some(format!(
                "the actor's output {k} is {} on the normalised observation {} in every component: the weights overflow",
                x[k],
                scale * clip
            ));
        }
    }
    None
}

impl Checkpoint {
    /// The parameter named `name` (`actor.0.weight`, …, `log_std`).
    pub fn tensor(&self, name: &str) -> Option<&NamedTensor> {
        self.tensors.iter().find(|t| t.name == name)
    }

    /// Writes the checkpoint to `dir` atomically (replacing what is there).
    pub fn save(&self, dir: &Path) -> Result<(), CheckpointError> {
        self.save_with(dir, &[])
    }

    /// Writes the checkpoint plus `extra` files (e.g. training state) to `dir` atomically.
    pub fn save_with(&self, dir: &Path, extra: &[(&str, &[u8])]) -> Result<(), CheckpointError> {
        let weights =
            serialize_tensors(&self.tensors).map_err(|message| CheckpointError::Safetensors {
                path: dir.join(WEIGHTS_FILE),
                message,
            })?;
        let meta = CheckpointMeta {
            checksums: Some(Checksums::unsealed(&weights)),
            ..self.meta.clone()
        };
        let json = serde_json::to_string_pretty(&meta).map_err(|e| CheckpointError::Json {
            path: dir.join(META_FILE),
            message: e.to_string(),
        })?;
        let json = checksum::seal(&json);
        let mut files = vec![
            (WEIGHTS_FILE, weights.as_slice()),
            (META_FILE, json.as_bytes()),
        ];
        files.extend_from_slice(extra);
        write_dir_atomically(dir, &files)
    }

    /// Loads and validates the checkpoint in `dir`.
    pub fn load(dir: &Path) -> Result<Self, CheckpointError> {
        let meta_path = dir.join(META_FILE);
        let text = std::fs::read_to_string(&meta_path).map_err(|source| CheckpointError::Io {
            path: meta_path.clone(),
            source,
        })?;
        let weights_path = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&weights_path).map_err(|source| CheckpointError::Io {
            path: weights_path.clone(),
            source,
        })?;
        Self::from_bytes(dir, &text, &bytes)
    }

    /// Validates and loads a checkpoint from the contents of its two files (`policy.json` text
    /// and `policy.safetensors` bytes); `dir` only names them in errors. The shipped policies
    /// ([`crate::pretrained`]) are compiled in and loaded this way.
    pub fn from_bytes(
        dir: &Path,
        meta_text: &str,
        weights: &[u8],
    ) -> Result<Self, CheckpointError> {
        let mut meta = parse_meta(&dir.join(META_FILE), meta_text)?;
        let mut values = validate_tensors(&dir.join(WEIGHTS_FILE), weights, &meta.network)?;
        // What the checks above name is named; what they pass, the checksums still catch.
        // Verified, the checksums are dropped: they belong to the files, not to the policy
        // (saving computes them anew).
        match meta.checksums.take() {
            None => eprintln!(
                "warning: {} records no checksums (written before they were), so damage to it would go unseen; save it again",
                dir.join(META_FILE).display()
            ),
            Some(sums) => {
                checksum::verify(&sums, meta_text, weights).map_err(|m| match m {
                    Mismatch::Meta { recorded, computed } => CheckpointError::Checksum {
                        path: dir.join(META_FILE),
                        recorded,
                        computed,
                    },
                    Mismatch::Weights { recorded, computed } => CheckpointError::Checksum {
                        path: dir.join(WEIGHTS_FILE),
                        recorded,
                        computed,
                    },
                })?;
            }
        }
        let tensors: Vec<NamedTensor> = expected_tensors(&meta.network)
            .into_iter()
            .map(|(name, shape)| NamedTensor {
                values: values.remove(&name).unwrap_or_default(),
                name,
                shape,
            })
            .collect();
        Ok(Self { meta, tensors })
    }

    /// Loads `dir` and checks that it holds a policy for `task`.
    pub fn load_for_task(dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        Self::load(dir)?.for_task(dir, task)
    }

    /// This checkpoint if it holds a policy for `task` that can act: its actor gives finite
    /// outputs on the probe inputs ([`probe_actor`]). `dir` names it in the errors.
    pub fn for_task(self, dir: &Path, task: &str) -> Result<Self, CheckpointError> {
        if self.meta.task != task {
            return Err(CheckpointError::WrongTask {
                path: dir.join(META_FILE),
                expected: task.into(),
                found: self.meta.task,
            });
        }
        if let Some(message) = probe_actor(&self.tensors, &self.meta) {
            return Err(CheckpointError::Invalid {
                path: dir.join(WEIGHTS_FILE),
                field: "actor".to_string(),
                message,
            });
        }
        Ok(self)
    }
}

/// Parses and validates `policy.json`.
pub fn parse_meta(path: &Path, text: &str) -> Result<CheckpointMeta, CheckpointError> {
    // Read the version first, so an old or future file gets a version error, not a field error.
    let value =
        serde_json::from_str::<serde_json::Value>(text).map_err(|e| CheckpointError::Json {
            path: path.into(),
            message: e.to_string(),
        })?;
    let version = value
        .get("format_version")
        .and_then(serde_json::Value::as_u64);
    if let Some(found) = version
        && found != u64::from(FORMAT_VERSION)
    {
        return Err(CheckpointError::Version {
            path: path.into(),
            found: u32::try_from(found).unwrap_or(u32::MAX),
            expected: FORMAT_VERSION,
        });
    }
    // The `env` object first, so a bad action space is an error naming its field (the typed
    // parse below would report it as a JSON error).
    if let Some(env) = value.get("env")
        && let Ok(file) = serde_json::from_value::<EnvSpecFile>(env.clone())
    {
        EnvSpec::try_from(file).map_err(|e| CheckpointError::Invalid {
            path: path.into(),
            field: format!("env.{}", e.field),
            message: e.message,
        })?;
    }
    let meta: CheckpointMeta = serde_json::from_str(text).map_err(|e| CheckpointError::Json {
        path: path.into(),
        message: e.to_string(),
    })?;
    let invalid = |field: &str, message: String| CheckpointError::Invalid {
        path: path.into(),
        field: field.into(),
        message,
    };
    meta.network
        .validate()
        .map_err(|e| invalid("network", e.to_string()))?;
    let (net, env) = (&meta.network, &meta.env);
    if env.observation_dim != net.observation_dim {
        let message = format!(
            "{} ≠ network.observation_dim {}",
            env.observation_dim, net.observation_dim
        );
        return Err(invalid("env.observation_dim", message));
    }
    match (&env.action_space, net.distribution) {
        (
            ActionSpace::Box { .. },
            ActionDistribution::Gaussian | ActionDistribution::StateDependent,
        ) => {
            if env.action_dim() != net.action_dim {
                let message = format!(
                    "{} ≠ network.action_dim {}",
                    env.action_dim(),
                    net.action_dim
                );
                return Err(invalid("env.action_dim", message));
            }
        }
        (ActionSpace::Discrete { n }, ActionDistribution::Categorical) => {
            if *n != net.action_dim {
                let message = format!(
                    "{} logits for env.action_space.n = {n} choices",
                    net.action_dim
                );
                return Err(invalid("network.action_dim", message));
            }
        }
        (space, distribution) => {
            let message = format!("a {distribution:?} policy cannot act in {space:?}");
            return Err(invalid("network.distribution", message));
        }
    }
    let history = meta.observation_history;
    if !(1..=MAX_OBSERVATION_HISTORY).contains(&history) || env.observation_dim % history != 0 {
        let message = format!(
            "{history}: need 1 to {MAX_OBSERVATION_HISTORY} observations that divide env.observation_dim {}",
            env.observation_dim
        );
        return Err(invalid("observation_history", message));
    }
    let norm = &meta.observation_normalization;
    if norm.dim() != env.observation_dim || !norm.is_valid() {
        let message = format!(
            "need {} finite means, non-negative variances, positive count and clip",
            env.observation_dim
        );
        return Err(invalid("observation_normalization", message));
    }
    if let Some(r) = &meta.residual {
        if !RESIDUAL_BASES.contains(&r.controller.as_str()) {
            let message = format!("`{}`: expected one of {RESIDUAL_BASES:?}", r.controller);
            return Err(invalid("residual.controller", message));
        }
        if !(r.bound.is_finite() && r.bound > 0.0) {
            let message = format!("{} must be a positive number", r.bound);
            return Err(invalid("residual.bound", message));
        }
    }
    if meta.repair && meta.residual.is_some() {
        let message = "a repair policy cannot also be residual".to_string();
        return Err(invalid("repair", message));
    }
    if meta.repair && meta.task != "replanner" {
        let message = format!("a `{}` policy cannot be a repair policy", meta.task);
        return Err(invalid("repair", message));
    }
    Ok(meta)
}

/// Parses the safetensors bytes and checks them against the network's expected tensors.
pub fn validate_tensors(
    path: &Path,
    bytes: &[u8],
    cfg: &NetworkConfig,
) -> Result<BTreeMap<String, Vec<f32>>, CheckpointError> {
    let file = SafeTensors::deserialize(bytes).map_err(|e| CheckpointError::Safetensors {
        path: path.into(),
        message: e.to_string(),
    })?;
    let expected = expected_tensors(cfg);
    for name in file.names() {
        if !expected.iter().any(|(n, _)| n == name) {
            return Err(CheckpointError::UnexpectedTensor {
                path: path.into(),
                name: name.into(),
            });
        }
    }
    let mut out = BTreeMap::new();
    for (name, shape) in expected {
        let view = file
            .tensor(&name)
            .map_err(|_| CheckpointError::MissingTensor {
                path: path.into(),
                name: name.clone(),
            })?;
        if view.dtype() != Dtype::F32 {
            let found = format!("{:?}", view.dtype());
            return Err(CheckpointError::Dtype {
                path: path.into(),
                name,
                found,
            });
        }
        if view.shape() != shape.as_slice() {
            let found = view.shape().to_vec();
            return Err(CheckpointError::Shape {
                path: path.into(),
                name,
                expected: shape,
                found,
            });
        }
        let values: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(index) = values.iter().position(|x| !x.is_finite()) {
            return Err(CheckpointError::NonFinite {
                path: path.into(),
                name,
                index,
            });
        }
        out.insert(name, values);
    }
    Ok(out)
}

/// Serialises named f32 tensors (little-endian) to safetensors bytes.
pub fn serialize_tensors(tensors: &[NamedTensor]) -> Result<Vec<u8>, String> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|t| {
            (
                t.name.clone(),
                t.shape.clone(),
                t.values.iter().flat_map(|x| x.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(name, shape, data)| {
            Ok((
                name.as_str(),
                TensorView::new(Dtype::F32, shape.clone(), data)?,
            ))
        })
        .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()
        .map_err(|e| e.to_string())?;
    safetensors::serialize(views, None).map_err(|e| e.to_string())
}

/// Writes `files` into a fresh sibling of `dir`, fsyncs them, and puts the sibling in place of
/// `dir`. On Linux an existing `dir` is swapped with the sibling in one `renameat2`
/// (`RENAME_EXCHANGE`), so `dir` exists and is complete at every instant — a process killed at
/// any moment leaves the old checkpoint or the new one; elsewhere (or on a filesystem without
/// the exchange) the old `dir` is renamed aside first, which leaves a short window without it.
/// Temporaries left by a killed writer (`.NAME.tmp-*`, `.NAME.old-*`) are removed by the next
/// write; one process writes a given checkpoint directory at a time.
pub fn write_dir_atomically(dir: &Path, files: &[(&str, &[u8])]) -> Result<(), CheckpointError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CheckpointError::Io { path, source }
    };
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    remove_leftovers(&parent, &name);
    let unique = format!("{}-{}", std::process::id(), unique_suffix());
    let tmp = parent.join(format!(".{name}.tmp-{unique}"));
    let old = parent.join(format!(".{name}.old-{unique}"));
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    for (file, contents) in files {
        let path = tmp.join(file);
        let mut f = std::fs::File::create(&path).map_err(io(&path))?;
        std::io::Write::write_all(&mut f, contents).map_err(io(&path))?;
        f.sync_all().map_err(io(&path))?;
    }
    sync_dir(&tmp).map_err(io(&tmp))?;
    let previous = if !dir.exists() {
        std::fs::rename(&tmp, dir).map_err(io(dir))?;
        None
    } else if exchange(&tmp, dir).is_ok() {
        // `tmp` now holds the previous checkpoint.
        Some(tmp)
    } else {
        std::fs::rename(dir, &old).map_err(io(dir))?;
        std::fs::rename(&tmp, dir).map_err(io(dir))?;
        Some(old)
    };
    sync_dir(&parent).map_err(io(&parent))?;
    if let Some(previous) = previous {
        std::fs::remove_dir_all(&previous).map_err(io(&previous))?;
    }
    Ok(())
}

/// Swaps two paths atomically (Linux `renameat2` with `RENAME_EXCHANGE`).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE).map_err(std::io::Error::from)
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::ErrorKind::Unsupported.into())
}

/// Removes the temporaries an interrupted [`write_dir_atomically`] of `parent/name` left behind
/// (`train` also calls it when a run starts, for checkpoints it may not write again).
/// Best effort: a leftover that cannot be removed only costs disk space.
pub fn remove_leftovers(parent: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    let prefixes = [format!(".{name}.tmp-"), format!(".{name}.old-")];
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let file_name = file_name.to_string_lossy();
        if prefixes.iter().any(|p| file_name.starts_with(p.as_str())) {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

fn unique_suffix() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}
