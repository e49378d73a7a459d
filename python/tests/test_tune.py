"""``python -m knotfly.tune``: a 2-trial Ray Tune sweep of a short ``train pendulum`` on a
local Ray cluster (docs/training.md, "Sweeps"). CI installs ``ray[tune]`` and sets
``KNOTFLY_REQUIRE_RAY=1``, so that there the test cannot be skipped."""

import csv
import json
import os
import subprocess
import sys

import pytest

if not os.environ.get("KNOTFLY_REQUIRE_RAY"):
    pytest.importorskip("ray.tune")


def tune(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "knotfly.tune", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_a_two_trial_sweep_reports_held_out_scores_and_picks_the_best(tmp_path):
    run = tune(
        "pendulum",
        "--grid", "ppo.seed=1,2",
        "--steps", "4096",
        "--set", "evaluation.every_steps=2048",
        "--set", "evaluation.episodes=5",
        "--storage", str(tmp_path / "tune"),
        "--name", "seeds",
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    trials = result["trials"]
    assert sorted(t["config"]["ppo.seed"] for t in trials) == [1, 2]
    for trial in trials:
        # Two held-out evaluations (at 2,048 and 4,096 steps), each reported as it came.
        assert trial["evaluations"] == 2
        with open(os.path.join(trial["path"], "run", "evaluations.csv")) as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 2
        assert trial["best_score"] == pytest.approx(max(float(r["score"]) for r in rows))
    best = max(trials, key=lambda t: t["best_score"])
    assert result["best"]["config"] == best["config"]
    assert result["best"]["score"] == best["best_score"]
    # Tune's checkpoint of the best trial is a knotfly checkpoint that resumes.
    assert os.path.isfile(os.path.join(result["best"]["checkpoint"], "policy.json"))
    assert os.path.isfile(os.path.join(result["best"]["checkpoint"], "trainer.json"))


def test_a_malformed_search_space_exits_with_2(tmp_path):
    run = tune("pendulum", "--grid", "ppo.seed", cwd=tmp_path)
    assert run.returncode == 2
    assert "KEY=VALUES" in run.stderr
    run = tune("pendulum", "--loguniform", "ppo.learning_rate=1e-2:1e-4", cwd=tmp_path)
    assert run.returncode == 2
    assert "LOW < HIGH" in run.stderr
