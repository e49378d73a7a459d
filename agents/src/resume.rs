//! What a checkpoint holds beyond the policy, so a run resumes exactly (docs/training.md, "Resume";
//! docs/checkpoint-format.md): `trainer.json` ([`TrainerState`]: config, step counters, every environment's
//! position, reward-scaling statistics, the caller's run state) and `optimizer.bpk` (Adam's
//! moments and step counts, Burn's burnpack format). Random streams need no saving: action noise
//! and minibatch order are drawn from a generator reseeded from (seed, update index) at every
//! update, and environment episodes from (seed, env, episode).

use crate::config::PpoConfig;
use crate::normalize::RewardScaler;
use knotfly_envs::vec_env::EnvCounters;
use knotfly_policies::checksum::{self, Checksums, Mismatch};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The trainer-state file inside a checkpoint directory.
pub const TRAINER_FILE: &str = "trainer.json";
/// The optimizer-state file inside a checkpoint directory.
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";
/// The trainer-state format this code writes and reads.
pub const TRAINER_FORMAT_VERSION: u32 = 1;

/// Everything but the weights, the observation statistics and the optimizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerState {
    pub format_version: u32,
    pub config: PpoConfig,
    pub global_step: u64,
    pub updates: u64,
    pub envs: Vec<EnvCounters>,
    pub reward_scaler: Option<RewardScaler>,
    /// The caller's own state (the training loop's best score, next evaluation, …).
    pub run: serde_json::Value,
    /// Checksums of `optimizer.bpk` and of this file (as `policy.json` records its own,
    /// `knotfly_policies::checksum`), written by every save and verified at load. Absent in
    /// trainer states written before they were recorded: those load with a warning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksums: Option<ResumeChecksums>,
}

/// The checksums `trainer.json` records.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumeChecksums {
    /// Of `optimizer.bpk`.
    pub optimizer: String,
    /// Of `trainer.json` itself, its own 16 digits read as zeros.
    pub trainer: String,
}

/// A checkpoint that cannot be resumed from.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: invalid trainer state: {message}")]
    Json { path: PathBuf, message: String },
    #[error(
        "{path}: trainer format_version {found} is not supported (this build reads {expected})"
    )]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: invalid optimizer state: {message}")]
    Optimizer { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Mismatch { path: PathBuf, message: String },
    #[error(
        "{path}: checksum {recorded} recorded in trainer.json, {computed} computed: the file was changed or damaged"
    )]
    Damaged {
        path: PathBuf,
        recorded: String,
        computed: String,
    },
}

/// Verifies `sums`, read from the `trainer.json` text `text` of checkpoint `dir`, against that
/// text and `optimizer.bpk`.
fn verify(dir: &Path, sums: &ResumeChecksums, text: &str) -> Result<(), ResumeError> {
    let optimizer = dir.join(OPTIMIZER_FILE);
    let bytes = std::fs::read(&optimizer).map_err(|source| ResumeError::Io {
        path: optimizer.clone(),
        source,
    })?;
    let recorded = Checksums {
        weights: sums.optimizer.clone(),
        meta: sums.trainer.clone(),
    };
    checksum::verify(&recorded, text, &bytes).map_err(|mismatch| match mismatch {
        Mismatch::Meta { recorded, computed } => ResumeError::Damaged {
            path: dir.join(TRAINER_FILE),
            recorded,
            computed,
        },
        Mismatch::Weights { recorded, computed } => ResumeError::Damaged {
            path: optimizer,
            recorded,
            computed,
        },
    })
}

impl TrainerState {
    /// Reads `trainer.json` from a checkpoint directory.
    pub fn load(dir: &Path) -> Result<Self, ResumeError> {
        let path = dir.join(TRAINER_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| ResumeError::Io {
            path: path.clone(),
            source,
        })?;
        let state: TrainerState = serde_json::from_str(&text).map_err(|e| ResumeError::Json {
            path: path.clone(),
            message: e.to_string(),
        })?;
        if state.format_version != TRAINER_FORMAT_VERSION {
            return Err(ResumeError::Version {
                path,
                found: state.format_version,
                expected: TRAINER_FORMAT_VERSION,
            });
        }
        match &state.checksums {
            Some(sums) => verify(dir, sums, &text)?,
            None => eprintln!(
                "warning: {}: no checksums (written before they were recorded): damage to it or to {OPTIMIZER_FILE} cannot be detected",
                path.display()
            ),
        }
        Ok(state)
    }
}
