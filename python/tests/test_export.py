"""The Stable-Baselines3 exporter: a network built with numpy in SB3's parameter layout, written
as a knotfly checkpoint, acts as the numpy forward of the same weights (to 1e-6) when knotfly
serves it, from Python and through ``eval act``."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import knotfly
from knotfly.export import export_sb3

ROOT = Path(__file__).parent.parent.parent
EVAL = ROOT / "target" / "release" / "eval"


def sb3_parameters(rng, observation_dim, hidden, outputs, gaussian, sde=False):
    """Random weights named and shaped as SB3's ActorCriticPolicy holds them ([out, in])."""
    parameters = {}
    for net in ("policy_net", "value_net"):
        inputs = observation_dim
        for i, width in enumerate(hidden):
            parameters[f"mlp_extractor.{net}.{2 * i}.weight"] = rng.normal(0, 0.5, (width, inputs))
            parameters[f"mlp_extractor.{net}.{2 * i}.bias"] = rng.normal(0, 0.1, width)
            inputs = width
    parameters["action_net.weight"] = rng.normal(0, 0.5, (outputs, hidden[-1]))
    parameters["action_net.bias"] = rng.normal(0, 0.1, outputs)
    parameters["value_net.weight"] = rng.normal(0, 0.5, (1, hidden[-1]))
    parameters["value_net.bias"] = rng.normal(0, 0.1, 1)
    if gaussian:
        # gSDE's (`use_sde`) is the σ of its exploration matrices: [latent, actions].
        parameters["log_std"] = np.full((hidden[-1], outputs) if sde else outputs, -0.5)
    return parameters


def numpy_forward(parameters, hidden, x, mean, var, clip, epsilon):
    """SB3's deterministic actor output on VecNormalize's normalised observation."""
    z = np.clip((x - mean) / np.sqrt(var + epsilon), -clip, clip)
    for i in range(len(hidden)):
        z = np.tanh(parameters[f"mlp_extractor.policy_net.{2 * i}.weight"] @ z + parameters[f"mlp_extractor.policy_net.{2 * i}.bias"])
    return parameters["action_net.weight"] @ z + parameters["action_net.bias"]


@pytest.mark.parametrize(
    "gaussian, sde", [(True, False), (True, True), (False, False)], ids=["gaussian", "gsde", "categorical"]
)
def test_an_exported_policy_acts_as_its_numpy_forward(tmp_path, gaussian, sde):
    rng = np.random.default_rng(3)
    observation_dim, hidden = 5, [16, 16]
    outputs = 2 if gaussian else 3
    parameters = sb3_parameters(rng, observation_dim, hidden, outputs, gaussian, sde)
    mean, var = rng.normal(0, 1, observation_dim), rng.uniform(0.5, 2.0, observation_dim)
    low, high = -np.ones(outputs), np.ones(outputs)
    task = "pendulum" if gaussian else "cartpole"
    directory = export_sb3(
        parameters,
        tmp_path / "exported",
        task=task,
        action_low=low if gaussian else None,
        action_high=high if gaussian else None,
        observation_mean=mean,
        observation_var=var,
    )
    meta = json.loads((directory / "policy.json").read_text())
    assert meta["network"].get("distribution") == ("gsde" if sde else None if gaussian else "categorical")
    policy = knotfly.Policy.load(directory, task=task)
    for _ in range(50):
        x = rng.normal(0, 2, observation_dim).astype(np.float32)
        expected = numpy_forward(parameters, hidden, x.astype(np.float64), mean, var, 10.0, 1e-8)
        action = policy.act(x)
        if gaussian:
            np.testing.assert_allclose(action, np.clip(expected, low, high), rtol=0, atol=1e-6)
        else:
            assert action.tolist() == [float(np.argmax(expected))]
        if EVAL.exists():  # what `eval act` prints for the same checkpoint and observation
            printed = subprocess.run(
                [str(EVAL), "act", "--checkpoint", str(directory), "--obs", ",".join(repr(float(v)) for v in x)],
                check=True, capture_output=True, text=True,
            ).stdout
            np.testing.assert_allclose([float(v) for v in printed.strip().split(",")], action, rtol=0, atol=1e-6)


def test_an_exported_file_records_its_checksums(tmp_path):
    parameters = sb3_parameters(np.random.default_rng(1), 3, [8], 1, True)
    directory = export_sb3(parameters, tmp_path / "p", task="pendulum", action_low=[-2.0], action_high=[2.0])
    meta = json.loads((directory / "policy.json").read_text())
    assert meta["checksums"]["weights"].startswith("fnv1a64:")
    # One changed byte of the weights is refused by name when knotfly loads it.
    data = bytearray((directory / "policy.safetensors").read_bytes())
    data[-1] ^= 0x01
    (directory / "policy.safetensors").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="policy.safetensors: damaged"):
        knotfly.Policy.load(directory)


def test_a_layout_that_is_not_sb3s_is_refused(tmp_path):
    with pytest.raises(ValueError, match="action_net"):
        export_sb3({"pi.weight": np.zeros((2, 2))}, tmp_path / "x", task="pendulum")
    parameters = sb3_parameters(np.random.default_rng(1), 3, [8], 1, True)
    with pytest.raises(ValueError, match="action box"):
        export_sb3(parameters, tmp_path / "y", task="pendulum")
