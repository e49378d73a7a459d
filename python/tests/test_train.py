"""``knotfly.train``: the ``train`` binary's trainer from Python (docs/training.md, "From Python")."""

import json
import os
import signal

import pytest

import knotfly

# Four updates of 8 envs × 256 steps, a held-out evaluation (5 episodes) after each.
SHORT = {
    "ppo": {"total_steps": 8192},
    "evaluation": {"every_steps": 2048, "episodes": 5},
}


def trained_step(checkpoint):
    with open(os.path.join(checkpoint, "trainer.json")) as f:
        return json.load(f)["global_step"]


def test_a_callback_that_stops_the_run_leaves_a_resumable_checkpoint(tmp_path):
    out = tmp_path / "run"
    seen = []

    def stop_at_the_second(evaluation):
        seen.append(evaluation)
        return len(seen) < 2

    summary = knotfly.train("pendulum", SHORT, out=out, seed=3, callback=stop_at_the_second)
    assert summary["stopped"] and not summary["interrupted"]
    assert [e["step"] for e in seen] == [2048, 4096]
    assert summary["steps"] == 4096
    assert summary["best_score"] == max(e["score"] for e in seen)
    last = out / "checkpoints" / "last"
    assert trained_step(last) == 4096

    resumed = knotfly.train("pendulum", resume=last)
    assert resumed["steps"] == 8192 and resumed["steps_this_run"] == 4096
    assert not resumed["stopped"]

    # The stopped and resumed run ends where one uninterrupted run ends.
    whole = knotfly.train("pendulum", SHORT, out=tmp_path / "whole", seed=3)
    assert resumed["last_score"] == whole["last_score"]
    assert resumed["best_score"] == whole["best_score"]


def test_keyboard_interrupt_writes_the_last_checkpoint_and_raises(tmp_path):
    out = tmp_path / "run"

    def press_ctrl_c(evaluation):
        # Handled by the waiting (main) thread, as a Ctrl-C at the terminal is; pressed once
        # (the update that finishes after it is evaluated too).
        if evaluation["step"] == 2048:
            os.kill(os.getpid(), signal.SIGINT)

    # Python's own Ctrl-C handler, whatever the test runner inherited: a process started in the
    # background of a non-interactive shell ignores SIGINT, and Python then installs none.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            knotfly.train("pendulum", SHORT, out=out, seed=3, callback=press_ctrl_c)
    finally:
        signal.signal(signal.SIGINT, previous)
    step = trained_step(out / "checkpoints" / "last")
    assert 2048 <= step < 8192
    resumed = knotfly.train("pendulum", resume=out / "checkpoints" / "last")
    assert resumed["steps"] == 8192


def test_an_exception_in_the_callback_stops_the_run_and_is_raised(tmp_path):
    def broken(evaluation):
        raise ZeroDivisionError("in the callback")

    with pytest.raises(ZeroDivisionError, match="in the callback"):
        knotfly.train("pendulum", SHORT, out=tmp_path / "run", seed=3, callback=broken)
    assert trained_step(tmp_path / "run" / "checkpoints" / "last") == 2048


def test_a_config_file_is_read_as_train_reads_it(tmp_path):
    config = tmp_path / "short.toml"
    config.write_text("[ppo]\ntotal_steps = 2048\n[evaluation]\nepisodes = 2\n")
    summary = knotfly.train("cartpole", config, out=tmp_path / "run", seed=1)
    assert summary["steps"] == 2048 and summary["steps_per_second"] > 0
    assert os.path.isdir(os.path.join(summary["checkpoints"], "best"))


@pytest.mark.parametrize(
    "task, config, flags, message",
    [
        ("no-such-task", None, {}, "no-such-task"),
        ("pendulum", {"ppo": {"learnin_rate": 1e-3}}, {}, "unknown field `learnin_rate`"),
        ("pendulum", {"ppo": {"learning_rate": None}}, {}, "None"),
        ("pendulum", {"ppo": {"num_envs": 0}}, {}, "num_envs"),
        ("pendulum", None, {"no_such_flag": 1}, "--no-such-flag"),
        ("pendulum", None, {"seed": -1}, "--seed"),
    ],
)
def test_bad_arguments_raise_value_error_and_write_nothing(tmp_path, task, config, flags, message):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=message.replace("-", r"\-")):
        knotfly.train(task, config, out=out, **flags)
    assert not out.exists()


def test_a_config_of_the_wrong_kind_raises_type_error(tmp_path):
    with pytest.raises(TypeError, match="config"):
        knotfly.train("pendulum", ["ppo"], out=tmp_path / "run")
