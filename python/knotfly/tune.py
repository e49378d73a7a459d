"""Ray Tune sweeps of knotfly runs: ``python -m knotfly.tune`` (docs/training.md, "Sweeps").

Each trial is one ``knotfly.train`` run. It reports every held-out evaluation to Tune as it
arrives (``score``, ``best``, ``step``, ``training_seconds``), with the run's
``checkpoints/last`` as Tune's checkpoint of it; the run directory (TensorBoard files,
``evaluations.csv``, ``checkpoints/best`` and ``last``) stays in the trial's directory. Tune
picks the best trial by the held-out score: the highest ``score`` any of its evaluations
reported, as ``checkpoints/best`` keeps it.

A sweep is a grid and random draws over the ``--config`` file's keys, written with dots
(``ppo.seed``, ``ppo.learning_rate``, ``env.replanner_density``)::

    python -m knotfly.tune pendulum --grid ppo.seed=1,2,3 --loguniform ppo.learning_rate=1e-4:3e-3 \\
        --samples 4 --set evaluation.every_steps=8192 --cpus-per-trial 1 --storage runs/tune

runs 3 × 4 trials, each seed with four learning rates. ``--address auto`` (or ``ray://HEAD:10001``)
runs it on a Ray cluster started with ``ray start --head`` and joined with ``ray start
--address HEAD:6379``: every node needs this package (and Ray) installed, and ``--storage``
must then be a directory every node reaches (a shared file system or a bucket URI). From
Python: ``knotfly.tune.sweep(task, {"ppo.seed": tune.grid_search([1, 2])}, ...)``.

It prints one JSON line: the best trial's configuration, score and checkpoint, and every
trial's best score.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from .training import train

__all__ = ["sweep", "main"]

#: What Tune ranks the trials by: the held-out score of each evaluation, the best of all of a
#: trial's evaluations (scope "all").
METRIC = "score"


def _nested(flat: dict) -> dict:
    """``{"ppo.seed": 1}`` → ``{"ppo": {"seed": 1}}``: the ``--config`` file's tables."""
    config: dict = {}
    for key, value in flat.items():
        *tables, field = key.split(".")
        table = config
        for name in tables:
            table = table.setdefault(name, {})
            if not isinstance(table, dict):
                raise ValueError(f"config key `{key}`: `{name}` is a value, not a table")
        table[field] = value
    return config


def _trial(config, *, task, flags, cpus):
    """One Tune trial: a ``knotfly.train`` run in the trial's directory, each evaluation
    reported with its checkpoint."""
    from ray import tune

    # The trial's share of the node: the trainer's rayon pool takes this many threads.
    os.environ["RAYON_NUM_THREADS"] = str(cpus)
    out = Path(tune.get_context().get_trial_dir()) / "run"

    def report(evaluation):
        metrics = {
            METRIC: evaluation["score"],
            "best": evaluation["best"],
            "step": evaluation["step"],
            "training_seconds": evaluation["training_seconds"],
        }
        checkpoint = tune.Checkpoint.from_directory(str(out / "checkpoints" / "last"))
        tune.report(metrics, checkpoint=checkpoint)

    train(task, _nested(config), out=out, callback=report, overwrite=True, **flags)


def sweep(
    task: str,
    param_space: dict,
    *,
    num_samples: int = 1,
    cpus_per_trial: int = 1,
    storage: str | os.PathLike = "runs/tune",
    name: str | None = None,
    address: str | None = None,
    flags: dict | None = None,
):
    """Runs a Tune sweep of ``task`` over ``param_space`` (dotted ``--config`` keys → values or
    Tune search spaces such as ``tune.grid_search``) and returns Tune's ``ResultGrid``; its
    ``get_best_result(METRIC, "max", scope="all")`` is the best trial. ``flags`` are
    ``train``'s other flags for every trial (``{"preset": "crazyflie"}``). Starts a local Ray
    instance unless one is running or ``address`` names a cluster."""
    import ray
    from ray import tune

    if cpus_per_trial < 1:
        raise ValueError(f"cpus_per_trial must be at least 1, not {cpus_per_trial}")
    if num_samples < 1:
        raise ValueError(f"num_samples must be at least 1, not {num_samples}")
    _nested(param_space)  # a key that is both a value and a table is refused here
    # Tune warns when one-evaluation checkpoints come faster than every 5 s (short runs do).
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    flags = dict(flags or {})
    for reserved in ("out", "config", "overwrite", "resume"):
        if reserved in flags:
            raise ValueError(f"flags: `{reserved}` is set by the sweep for each trial")
    trainable = tune.with_resources(
        tune.with_parameters(_trial, task=task, flags=flags, cpus=cpus_per_trial),
        {"cpu": cpus_per_trial},
    )
    tuner = tune.Tuner(
        trainable,
        param_space=param_space,
        tune_config=tune.TuneConfig(metric=METRIC, mode="max", num_samples=num_samples),
        run_config=tune.RunConfig(
            name=name or f"{task}-sweep",
            storage_path=str(Path(storage).absolute()) if "://" not in str(storage) else storage,
            verbose=0,
            # Tune keeps each trial's best-scoring checkpoint (its run directory keeps the rest).
            checkpoint_config=tune.CheckpointConfig(
                num_to_keep=1, checkpoint_score_attribute=METRIC, checkpoint_score_order="max"
            ),
        ),
    )
    return tuner.fit()


def _values(text: str) -> list:
    """``1,2,3`` → ``[1, 2, 3]``; numbers, ``true``/``false``, else strings."""
    return [_value(v) for v in text.split(",")]


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def _pair(text: str, option: str):
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{option} takes KEY=VALUES, not `{text}`")
    return key, value


def _range(text: str, option: str):
    low, sep, high = text.partition(":")
    try:
        low, high = float(low), float(high)
    except ValueError:
        low = high = math.nan
    if not sep or not low < high:
        raise argparse.ArgumentTypeError(f"{option} takes KEY=LOW:HIGH with LOW < HIGH, not `{text}`")
    return low, high


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m knotfly.tune",
        description="A Ray Tune sweep of knotfly training runs (docs/training.md, \"Sweeps\").",
    )
    p.add_argument("task", help="the task to train (pendulum, cartpole, replanner, tracker, ...)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                   help="a grid over a config key (every combination of the grids is run)")
    p.add_argument("--choice", action="append", default=[], metavar="KEY=V1,V2",
                   help="a value drawn at random from these for each sample")
    p.add_argument("--uniform", action="append", default=[], metavar="KEY=LOW:HIGH")
    p.add_argument("--loguniform", action="append", default=[], metavar="KEY=LOW:HIGH")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a config value of every trial")
    p.add_argument("--steps", type=int, help="ppo.total_steps of every trial")
    p.add_argument("--preset", help="train's --preset for every trial")
    p.add_argument("--samples", type=int, default=1,
                   help="random draws per grid point (default 1)")
    p.add_argument("--cpus-per-trial", type=int, default=1)
    p.add_argument("--storage", default="runs/tune",
                   help="where Tune keeps the trials (shared by every node of a cluster)")
    p.add_argument("--name", help="the experiment's name (default TASK-sweep)")
    p.add_argument("--address", help="a Ray cluster to run on (auto, HOST:PORT, ray://HOST:PORT)")
    return p


def param_space_of(args) -> dict:
    """The Tune search space that the command line asks for."""
    from ray import tune

    space: dict = {}
    for text in args.set:
        key, value = _pair(text, "--set")
        space[key] = _value(value)
    for text in args.grid:
        key, values = _pair(text, "--grid")
        space[key] = tune.grid_search(_values(values))
    for text in args.choice:
        key, values = _pair(text, "--choice")
        space[key] = tune.choice(_values(values))
    for option, draw in (("--uniform", tune.uniform), ("--loguniform", tune.loguniform)):
        for text in getattr(args, option[2:]):
            key, value = _pair(text, option)
            space[key] = draw(*_range(value, option))
    if args.steps is not None:
        space["ppo.total_steps"] = args.steps
    return space


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        space = param_space_of(args)
    except argparse.ArgumentTypeError as e:
        parser.error(str(e))
    flags = {"preset": args.preset} if args.preset else {}
    try:
        results = sweep(
            args.task,
            space,
            num_samples=args.samples,
            cpus_per_trial=args.cpus_per_trial,
            storage=args.storage,
            name=args.name,
            address=args.address,
            flags=flags,
        )
    except ValueError as e:
        print(f"knotfly.tune: error: {e}", file=sys.stderr)
        return 2
    trials = []
    for result in results:
        if result.error is not None:
            print(f"knotfly.tune: error: a trial failed: {result.error}", file=sys.stderr)
            return 1
        scores = result.metrics_dataframe[METRIC]
        trials.append({"config": result.config, "best_score": float(scores.max()),
                       "evaluations": int(scores.size), "path": result.path})
    best = results.get_best_result(METRIC, "max", scope="all")
    best_checkpoint = best.get_best_checkpoint(METRIC, "max")
    print(json.dumps({
        "best": {
            "config": best.config,
            "score": float(best.metrics_dataframe[METRIC].max()),
            "checkpoint": best_checkpoint.path if best_checkpoint else None,
            "path": best.path,
        },
        "trials": trials,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
