//! `eval act`: a checkpoint's deterministic action for one raw observation (for a discrete
//! policy, the index of its choice).

use knotfly_policies::{Checkpoint, CheckpointError, FastPolicy, PolicyError};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ActArgs {
    /// A checkpoint directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The raw (unnormalised) observation, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        // `--obs -1,2,3`: "-1,2,3" is no number, so allow_negative_numbers alone refuses it.
        allow_hyphen_values = true,
        required = true
    )]
    pub obs: Vec<f32>,
}

/// What can go wrong in `eval act` (all of it bad input: exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ActError {
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("--obs has {given} numbers, the checkpoint's task `{task}` observes {expected}")]
    ObservationLength {
        given: usize,
        task: String,
        expected: usize,
    },
    #[error("observation: {0}")]
    Observation(#[from] PolicyError),
}

/// Prints the action as a comma list (a discrete policy's: its index); says on stderr how a
/// discrete, repair or residual policy's action is used.
pub fn run(args: ActArgs) -> Result<(), ActError> {
    let mut policy = Checkpoint::load(&args.checkpoint).map(|c| FastPolicy::new(&c))?;
    let expected = policy.observation_dim();
    if args.obs.len() != expected {
        return Err(ActError::ObservationLength {
            given: args.obs.len(),
            task: policy.meta().task.clone(),
            expected,
        });
    }
    let action = policy.act(&args.obs)?;
    let text: Vec<String> = action.iter().map(|a| a.to_string()).collect();
    println!("{}", text.join(","));
    if let Some(n) = policy.meta().env.action_space.discrete_n() {
        eprintln!("eval: a discrete policy: the action is the index of one of {n} choices");
    }
    if policy.meta().repair {
        eprintln!(
            "eval: a repair policy: a replan flies the action origin where the check accepts it, and asks the policy (observation + repair block) only where it does not"
        );
    }
    if let Some(base) = &policy.meta().residual {
        eprintln!(
            "eval: a residual policy: the command is the {} command + {} × this action",
            base.controller, base.bound
        );
    }
    Ok(())
}
