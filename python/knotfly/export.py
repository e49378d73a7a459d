"""Stable-Baselines3 PPO MLP policies as knotfly checkpoints (docs/checkpoint-format.md), so that
``eval``, the embedding API and ``knotfly.Policy`` serve them as they serve knotfly's own.

SB3's ``ActorCriticPolicy`` with its default ``MlpExtractor`` (tanh between layers, as knotfly's
network) names its parameters ``mlp_extractor.policy_net.{0,2,…}``, ``action_net``,
``mlp_extractor.value_net.{0,2,…}``, ``value_net`` and ``log_std`` (a Gaussian policy, or a
``[latent, actions]`` matrix for one trained with gSDE, ``use_sde``; a categorical one has none), with PyTorch's ``[out, in]`` weights. Pass them as numpy arrays —
``{k: v.cpu().numpy() for k, v in model.policy.state_dict().items()}`` — with the observation
normalisation of SB3's ``VecNormalize`` (``obs_rms.mean``, ``obs_rms.var``, ``clip_obs``,
``epsilon``), or the identity when there was none. No torch is needed here.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
_ZEROS = "0" * 16


def _fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) % 2**64
    return h


def _layers(parameters: dict, prefix: str) -> list:
    """The (weight, bias) pairs of an SB3 ``nn.Sequential`` of Linear and Tanh, in order."""
    indices = sorted(
        int(name[len(prefix) :].split(".")[0])
        for name in parameters
        if name.startswith(prefix) and name.endswith(".weight")
    )
    return [(parameters[f"{prefix}{i}.weight"], parameters[f"{prefix}{i}.bias"]) for i in indices]


def _safetensors(tensors: dict) -> bytes:
    """The safetensors file of f32 ``tensors``: an 8-byte header length, the JSON header (padded
    with spaces to 8 bytes), then the little-endian data in the header's order."""
    header, chunks, offset = {}, [], 0
    for name in sorted(tensors):
        array = np.ascontiguousarray(tensors[name], dtype="<f4")
        data = array.tobytes()
        header[name] = {"dtype": "F32", "shape": list(array.shape), "data_offsets": [offset, offset + len(data)]}
        chunks.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + b"".join(chunks)


def export_sb3(
    parameters: dict,
    directory,
    *,
    task: str,
    action_low=None,
    action_high=None,
    preset: str | None = None,
    observation_mean=None,
    observation_var=None,
    clip: float = 10.0,
    epsilon: float = 1e-8,
    repair: bool = False,
    residual: dict | None = None,
    steps: int = 0,
    seed: int = 0,
    training: dict | None = None,
) -> Path:
    """Writes ``parameters`` (SB3's layout, numpy arrays) as a knotfly checkpoint in
    ``directory`` (created) and returns its path. ``task`` and ``preset`` name the environment it
    was trained on; a Gaussian policy needs its action box (``action_low``, ``action_high``). A
    replanner trained on ``knotfly/Replanner-v0`` observes the repair block: ``repair=True``. A
    tracker trained on ``knotfly/Tracker-v0`` is a residual: ``residual={"controller": "mpc",
    "bound": 0.1}`` on ``default``."""
    parameters = {name: np.asarray(value, dtype=np.float64) for name, value in parameters.items()}
    actor = _layers(parameters, "mlp_extractor.policy_net.")
    critic = _layers(parameters, "mlp_extractor.value_net.")
    if "action_net.weight" not in parameters or "value_net.weight" not in parameters:
        raise ValueError("parameters: expected SB3's action_net.* and value_net.* tensors")
    actor.append((parameters["action_net.weight"], parameters["action_net.bias"]))
    critic.append((parameters["value_net.weight"], parameters["value_net.bias"]))
    hidden = [w.shape[0] for w, _ in actor[:-1]]
    if [w.shape[0] for w, _ in critic[:-1]] != hidden:
        raise ValueError(f"the critic's hidden layers {[w.shape[0] for w, _ in critic[:-1]]} differ from the actor's {hidden}")
    observation_dim = actor[0][0].shape[1]
    outputs = actor[-1][0].shape[0]
    tensors = {}
    for role, layers in (("actor", actor), ("critic", critic)):
        for i, (weight, bias) in enumerate(layers):
            tensors[f"{role}.{i}.weight"] = weight.T  # knotfly stores [in, out]
            tensors[f"{role}.{i}.bias"] = bias
    network = {
        "observation_dim": observation_dim,
        "action_dim": outputs,
        "hidden": hidden,
        "log_std_init": 0.0,
        "log_std_min": -5.0,
        "log_std_max": 2.0,
    }
    if "log_std" in parameters:
        tensors["log_std"] = parameters["log_std"]
        if parameters["log_std"].ndim == 2:
            # SB3's gSDE (`use_sde`): log σ of the exploration matrices, [latent_dim, actions].
            network["distribution"] = "gsde"
        if action_low is None or action_high is None:
            raise ValueError("a Gaussian policy needs its action box: action_low and action_high")
        low = np.broadcast_to(np.asarray(action_low, dtype=np.float32), (outputs,))
        high = np.broadcast_to(np.asarray(action_high, dtype=np.float32), (outputs,))
        env = {
            "observation_dim": observation_dim,
            "action_dim": outputs,
            "action_low": [float(x) for x in low],
            "action_high": [float(x) for x in high],
        }
    else:
        env = {"observation_dim": observation_dim, "action_dim": 1, "action_space": {"type": "discrete", "n": outputs}}
        network["distribution"] = "categorical"
    mean = np.zeros(observation_dim) if observation_mean is None else np.asarray(observation_mean, dtype=np.float64)
    var = np.ones(observation_dim) if observation_var is None else np.asarray(observation_var, dtype=np.float64)
    if mean.shape != (observation_dim,) or var.shape != (observation_dim,):
        raise ValueError(f"the observation statistics must have the network's {observation_dim} inputs")
    meta = {
        "format_version": FORMAT_VERSION,
        "task": task,
        "preset": preset,
        "env": env,
        "network": network,
        "observation_normalization": {
            "mean": [float(x) for x in mean],
            "var": [float(x) for x in var],
            "count": 1.0,
            "clip": float(clip),
            "epsilon": float(epsilon),
        },
        "training": training if training is not None else {"exported_from": "stable-baselines3"},
        "steps": int(steps),
        "seed": int(seed),
        "crate_version": "0.1.0",
        "git_commit": None,
    }
    if residual is not None:
        meta["residual"] = residual
    if repair:
        meta["repair"] = True
    weights = _safetensors(tensors)
    meta["checksums"] = {"weights": f"fnv1a64:{_fnv1a64(weights):016x}", "meta": f"fnv1a64:{_ZEROS}"}
    text = json.dumps(meta, indent=2) + "\n"
    meta_sum = f"{_fnv1a64(text.encode()):016x}"
    text = text.replace(f"fnv1a64:{_ZEROS}", f"fnv1a64:{meta_sum}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "policy.safetensors").write_bytes(weights)
    (directory / "policy.json").write_text(text)
    return directory
