"""``knotfly.train``: the ``train`` binary's trainer, run from Python.

::

    import knotfly
    summary = knotfly.train(
        "pendulum",
        {"ppo": {"total_steps": 50_000}, "evaluation": {"every_steps": 8192}},
        out="runs/pendulum-py",
        seed=2,
        callback=lambda e: print(e["step"], e["score"]),
    )
    summary["best_score"], summary["checkpoints"]

The run is the one ``train <task> --out <out> --config <file> ...`` makes, the same files and
the same numbers for a seed: ``config`` holds what the ``--config`` TOML file would (tables
``ppo``, ``evaluation``, ``env``), and every keyword is one of ``train <task>``'s flags
(``seed=2`` is ``--seed 2``, ``resume="runs/p/checkpoints/last"``, ``overwrite=True`` is
``--overwrite``, ``preset="crazyflie"``; docs/cli.md lists them).

The GIL is released while Rust trains. ``callback(evaluation)`` runs with the GIL held after
each held-out evaluation, once ``checkpoints/last`` (and ``best``) are written; it is given a
dict (``step``, ``seconds``, ``training_seconds``, ``score``, ``best``, ``improved``) and stops
the run by returning ``False``; an exception it raises stops the run and is raised again.
Ctrl-C (KeyboardInterrupt) finishes the current update, writes ``checkpoints/last`` and raises,
as Ctrl-C does in ``train``; resume with ``resume=<out>/checkpoints/last``.

Bad input (an unknown task or flag, a configuration field that does not exist, a bad value)
raises ``ValueError`` with ``train``'s message, before anything is written; a run that fails
raises ``RuntimeError``.
"""

from __future__ import annotations

import json
import os

from ._knotfly import train as _train

__all__ = ["train"]


def _flag(name, value):
    """``train``'s flag for a keyword: ``seed=2`` → ``--seed 2``, ``overwrite=True`` →
    ``--overwrite``, ``None`` or ``False`` → nothing."""
    if value is None or value is False:
        return []
    flag = "--" + name.replace("_", "-")
    if value is True:
        return [flag]
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    return [flag, str(value)]


def train(task, config=None, out=None, *, callback=None, **flags):
    """Trains ``task`` as ``train <task>`` does and returns the run's summary: a dict with
    ``steps``, ``steps_this_run``, ``seconds``, ``steps_per_second``, ``rollout_seconds``,
    ``update_seconds``, ``best_score``, ``last_score``, ``checkpoints`` (the directory),
    ``interrupted`` and ``stopped`` (by the callback).

    ``config``: a dict of the ``--config`` file's tables, or the path of such a TOML file.
    ``out``: the run directory (default ``runs/<task>-<unix time>``, as ``train``'s).
    """
    if not isinstance(task, str):
        raise TypeError(f"task must be a task name (str), not {type(task).__name__}")
    if callback is not None and not callable(callback):
        raise TypeError("callback must be callable (it is given each held-out evaluation)")
    args = [task]
    args += _flag("out", out)
    config_json = None
    if isinstance(config, dict):
        config_json = json.dumps(config, allow_nan=False)
    elif isinstance(config, (str, os.PathLike)):
        args += _flag("config", config)
    elif config is not None:
        raise TypeError(f"config must be a dict or a TOML file's path, not {type(config).__name__}")
    for name, value in flags.items():
        args += _flag(name, value)
    return _train(args, config_json, callback)
