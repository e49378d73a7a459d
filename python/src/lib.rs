//! `knotfly._knotfly`, the compiled half of the Python package (python/README.md): the
//! environments `train` trains on, one at a time ([`RustEnv`]) or as the rayon vector env
//! ([`RustVecEnv`], the GIL released while it steps), and checkpoints served on the fast path
//! ([`Policy`], what `eval act` computes), and the `train` binary's trainer ([`train::train`]).
//! The Gymnasium classes are Python (`knotfly/`).
//!
//! Every Rust error becomes a Python `ValueError` carrying the Rust message; nothing panics
//! across the boundary.

use knotfly_envs::env::{ActionSpace, Env, EnvSpec};
use knotfly_envs::vec_env::VecEnv;
use knotfly_policies::task_envs::training_env;
use knotfly_policies::{Checkpoint, FastPolicy};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

mod train;

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// What a mutex holds, through `&mut` (no locking: Python's borrow of the object is exclusive);
/// a mutex poisoned by a panic still gives its value.
fn env_of<T>(slot: &mut Mutex<T>) -> &mut T {
    slot.get_mut()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// What both env classes tell Python about their spaces.
fn spec_parts(spec: &EnvSpec) -> (usize, Option<usize>, Vec<f32>, Vec<f32>) {
    match &spec.action_space {
        ActionSpace::Discrete { n } => (spec.observation_dim, Some(*n), Vec::new(), Vec::new()),
        ActionSpace::Box { low, high } => (spec.observation_dim, None, low.clone(), high.clone()),
    }
}

/// One environment: `reset(seed)` and `step(action)` as Gymnasium calls them.
#[pyclass(module = "knotfly._knotfly")]
struct RustEnv {
    /// Behind a mutex so that the class is `Sync` and any Python thread may use it; the calls
    /// take `&mut self` and so never wait on it.
    env: Mutex<Box<dyn Env>>,
    spec: EnvSpec,
    observation: Vec<f32>,
}

#[pymethods]
impl RustEnv {
    #[new]
    #[pyo3(signature = (task, preset=None, density=None))]
    fn new(task: &str, preset: Option<&str>, density: Option<f64>) -> PyResult<Self> {
        let env = training_env(task, preset, density, 0).map_err(value_error)?;
        let spec = env.spec();
        Ok(Self {
            observation: vec![0.0; spec.observation_dim],
            env: Mutex::new(env),
            spec,
        })
    }

    /// (observation length, discrete action count or None, box low, box high).
    fn spaces(&self) -> (usize, Option<usize>, Vec<f32>, Vec<f32>) {
        spec_parts(&self.spec)
    }

    /// Starts an episode (`seed`: reseeded, as Rust's `reset(Some(seed))`); the observation.
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, seed: Option<u64>) -> PyResult<Vec<f32>> {
        env_of(&mut self.env)
            .reset(seed, &mut self.observation)
            .map_err(value_error)?;
        Ok(self.observation.clone())
    }

    /// (observation, reward, terminated, truncated). A discrete action is its index.
    fn step(&mut self, action: Vec<f32>) -> PyResult<(Vec<f32>, f64, bool, bool)> {
        let step = env_of(&mut self.env)
            .step(&action, &mut self.observation)
            .map_err(value_error)?;
        Ok((
            self.observation.clone(),
            step.reward,
            step.terminated,
            step.truncated,
        ))
    }
}

/// `num_envs` environments stepped in parallel by rayon, each reset as it ends (its seed
/// derived from the run seed and its index, as in training).
#[pyclass(module = "knotfly._knotfly")]
struct RustVecEnv {
    /// Behind a mutex for `Sync`, as [`RustEnv`]'s environment.
    envs: Mutex<VecEnv<Box<dyn Env>>>,
}

#[pymethods]
impl RustVecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, seed=0, preset=None, density=None))]
    fn new(
        task: &str,
        num_envs: usize,
        seed: u64,
        preset: Option<&str>,
        density: Option<f64>,
    ) -> PyResult<Self> {
        let envs = (0..num_envs)
            .map(|_| training_env(task, preset, density, 0))
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_error)?;
        let envs = VecEnv::new(envs, seed).map_err(value_error)?;
        Ok(Self {
            envs: Mutex::new(envs),
        })
    }

    fn spaces(&mut self) -> (usize, Option<usize>, Vec<f32>, Vec<f32>) {
        spec_parts(env_of(&mut self.envs).spec())
    }

    fn num_envs(&mut self) -> usize {
        env_of(&mut self.envs).num_envs()
    }

    /// The observations now, `num_envs × observation length`, row-major.
    fn observations(&mut self) -> Vec<f32> {
        env_of(&mut self.envs).observations().to_vec()
    }

    /// Resets every environment; the observations, `num_envs × observation length`, row-major.
    fn reset(&mut self) -> PyResult<Vec<f32>> {
        let envs = env_of(&mut self.envs);
        envs.reset_all().map_err(value_error)?;
        Ok(envs.observations().to_vec())
    }

    /// Steps every environment with its row of `actions`, the GIL released meanwhile:
    /// (observations, rewards, terminated, truncated); an environment that ended is already
    /// reset, its last observation in `final_observation(i)`.
    #[allow(clippy::type_complexity)]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: Vec<f32>,
    ) -> PyResult<(Vec<f32>, Vec<f64>, Vec<bool>, Vec<bool>)> {
        let envs = env_of(&mut self.envs);
        py.allow_threads(|| envs.step(&actions))
            .map_err(value_error)?;
        Ok((
            envs.observations().to_vec(),
            envs.rewards().to_vec(),
            envs.terminated().to_vec(),
            envs.truncated().to_vec(),
        ))
    }

    /// The last observation of environment `i`'s episode that ended at the last step.
    fn final_observation(&mut self, i: usize) -> Option<Vec<f32>> {
        env_of(&mut self.envs)
            .final_observation(i)
            .map(<[f32]>::to_vec)
    }
}

/// A checkpoint on the fast inference path: `act` is `eval act`'s deterministic action.
#[pyclass(module = "knotfly._knotfly")]
struct Policy {
    policy: FastPolicy,
}

#[pymethods]
impl Policy {
    /// The checkpoint in directory `path`; with `task`, one trained for another task is refused.
    #[staticmethod]
    #[pyo3(signature = (path, task=None))]
    fn load(path: PathBuf, task: Option<&str>) -> PyResult<Self> {
        let checkpoint = match task {
            Some(task) => Checkpoint::load_for_task(&path, task),
            None => Checkpoint::load(&path),
        }
        .map_err(value_error)?;
        Ok(Self {
            policy: FastPolicy::new(&checkpoint),
        })
    }

    /// The task the checkpoint was trained for.
    #[getter]
    fn task(&self) -> String {
        self.policy.meta().task.clone()
    }

    #[getter]
    fn observation_dim(&self) -> usize {
        self.policy.observation_dim()
    }

    /// The deterministic action for one raw observation (a discrete policy's: its index).
    fn act(&mut self, observation: Vec<f32>) -> PyResult<Vec<f32>> {
        let expected = self.policy.observation_dim();
        if observation.len() != expected {
            return Err(value_error(format!(
                "the observation has {} numbers, the checkpoint's task `{}` observes {expected}",
                observation.len(),
                self.policy.meta().task
            )));
        }
        self.policy.act(&observation).map_err(value_error)
    }
}

#[pymodule]
fn _knotfly(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RustEnv>()?;
    m.add_class::<RustVecEnv>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    Ok(())
}
