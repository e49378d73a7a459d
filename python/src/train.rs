//! `knotfly._knotfly.train`: the `train` binary's trainer run from Python (docs/training.md,
//! "From Python"). The run trains on a thread of its own while the calling thread waits with
//! the GIL released; that thread takes the GIL back every few milliseconds to run Python's
//! signal handlers, so that Ctrl-C (KeyboardInterrupt) stops the run as it stops `train`: the
//! current update finishes, `checkpoints/last` is written, and the exception is raised. The
//! callback runs with the GIL held, on the training thread, after each held-out evaluation;
//! then the training thread waits until the calling thread has looked at the signals, so that
//! a Ctrl-C pressed before or by the callback stops the run there, however late the scheduler
//! wakes the calling thread.

use knotfly_training::cli::train_launched;
use knotfly_training::registry::Registry;
use knotfly_training::train_flow::{ConfigText, Launch};
use knotfly_training::trainer::{Callbacks, Evaluation, Flow, TrainSummary};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::Duration;

/// How often the waiting thread looks at Python's signals.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// What errors call a configuration given as a dict.
const CONFIG_ORIGIN: &str = "knotfly.train(config=...)";

/// The callback of a run: called with each evaluation; `False` stops the run. An exception it
/// raises stops the run too, and is raised again once the run has stopped.
struct PythonCallback {
    callback: Option<Py<PyAny>>,
    error: Option<PyErr>,
    /// To the calling thread: an evaluation is done; from it: the signals were looked at.
    evaluated: SyncSender<()>,
    signals_seen: Receiver<()>,
}

impl Callbacks for PythonCallback {
    fn after_evaluation(&mut self, evaluation: &Evaluation) -> Flow {
        let flow = self.call(evaluation);
        if self.evaluated.send(()).is_ok() {
            let _ = self.signals_seen.recv();
        }
        flow
    }
}

impl PythonCallback {
    /// The Python callback's answer to `evaluation` (continue when there is none).
    fn call(&mut self, evaluation: &Evaluation) -> Flow {
        let Some(callback) = &self.callback else {
            return Flow::Continue;
        };
        Python::with_gil(|py| {
            let answer = evaluation_dict(py, evaluation).and_then(|d| callback.call1(py, (d,)));
            match answer {
                Ok(value) if matches!(value.extract::<bool>(py), Ok(false)) => Flow::Stop,
                Ok(_) => Flow::Continue,
                Err(error) => {
                    self.error = Some(error);
                    Flow::Stop
                }
            }
        })
    }
}

/// An evaluation as the callback sees it.
fn evaluation_dict<'py>(py: Python<'py>, e: &Evaluation) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", e.step)?;
    d.set_item("seconds", e.seconds)?;
    d.set_item("training_seconds", e.training_seconds)?;
    d.set_item("score", e.score)?;
    d.set_item("best", e.best)?;
    d.set_item("improved", e.improved)?;
    Ok(d)
}

/// The summary `knotfly.train` returns.
fn summary_dict<'py>(py: Python<'py>, s: &TrainSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("steps", s.steps)?;
    d.set_item("steps_this_run", s.steps_this_run)?;
    d.set_item("seconds", s.seconds)?;
    d.set_item("steps_per_second", s.steps_per_second())?;
    d.set_item("rollout_seconds", s.rollout_seconds)?;
    d.set_item("update_seconds", s.update_seconds)?;
    d.set_item("best_score", s.best_score)?;
    d.set_item("last_score", s.last_score)?;
    d.set_item("checkpoints", s.checkpoints.to_string_lossy().into_owned())?;
    d.set_item("interrupted", s.interrupted)?;
    d.set_item("stopped", s.stopped)?;
    Ok(d)
}

/// A configuration given as JSON (a dict's `json.dumps`) as the TOML text `--config` reads.
fn config_toml(json: &str) -> PyResult<String> {
    let value: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| PyValueError::new_err(format!("{CONFIG_ORIGIN}: {e}")))?;
    if !value.is_object() {
        return Err(PyValueError::new_err(format!(
            "{CONFIG_ORIGIN}: a dict of tables (`ppo`, `evaluation`, `env`) is expected"
        )));
    }
    toml::to_string(&value).map_err(|e| {
        PyValueError::new_err(format!(
            "{CONFIG_ORIGIN}: {e} (TOML has no None; leave the key out)"
        ))
    })
}

/// Runs `train` on `args` (`train`'s command line without the program name, e.g.
/// `["pendulum", "--out", "runs/p"]`), with the configuration `config_json` (a dict as JSON)
/// and `callback`. Bad input raises `ValueError`, a failed run `RuntimeError`, Ctrl-C
/// `KeyboardInterrupt` once `checkpoints/last` is written.
#[pyfunction]
#[pyo3(signature = (args, config_json=None, callback=None))]
pub fn train(
    py: Python<'_>,
    args: Vec<String>,
    config_json: Option<&str>,
    callback: Option<Py<PyAny>>,
) -> PyResult<Py<PyDict>> {
    let config = config_json
        .map(|json| {
            config_toml(json).map(|text| ConfigText {
                origin: CONFIG_ORIGIN.to_string(),
                text,
            })
        })
        .transpose()?;
    let interrupt = Arc::new(AtomicBool::new(false));
    let launch = Launch {
        interrupt: Some(interrupt.clone()),
        config,
    };
    let (evaluated, mut evaluations) = sync_channel(0);
    let (seen, signals_seen) = sync_channel(1);
    let mut callbacks = PythonCallback {
        callback,
        error: None,
        evaluated,
        signals_seen,
    };
    let argv = std::iter::once("train".to_string()).chain(args);
    let mut signal = None;
    let result = std::thread::scope(|scope| {
        let run =
            scope.spawn(|| train_launched(&Registry::builtin(), argv, &launch, &mut callbacks));
        loop {
            // The receiver goes to the GIL-free wait and comes back (it is `Send`, not `Sync`).
            let (event, receiver) = py.allow_threads(move || {
                let event = evaluations.recv_timeout(SIGNAL_POLL);
                (event, evaluations)
            });
            evaluations = receiver;
            if signal.is_none()
                && let Err(error) = py.check_signals()
            {
                interrupt.store(true, Ordering::SeqCst);
                signal = Some(error);
            }
            match event {
                // The training thread waits for this after each evaluation.
                Ok(()) => {
                    let _ = seen.send(());
                }
                Err(RecvTimeoutError::Timeout) if !run.is_finished() => {}
                Err(_) => break,
            }
        }
        run.join()
    });
    let result = result.map_err(|_| PyRuntimeError::new_err("the training thread panicked"))?;
    if let Some(error) = signal.or(callbacks.error) {
        return Err(error);
    }
    match result {
        Ok(summary) => Ok(summary_dict(py, &summary)?.unbind()),
        Err(e) if e.exit_code() == 2 => Err(PyValueError::new_err(e.to_string())),
        Err(e) => Err(PyRuntimeError::new_err(e.to_string())),
    }
}
