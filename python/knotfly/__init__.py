"""knotfly from Python: its environments as Gymnasium environments, and its checkpoints served.

The environments are the ones ``train`` trains on, stepped in Rust::

    import gymnasium, knotfly
    env = gymnasium.make("knotfly/Replanner-v0", preset="default", density=0.1)
    envs = knotfly.VectorEnv("tracker", num_envs=32, seed=1)   # the rayon vector env
    policy = knotfly.Policy.load("policies/pretrained/tracker-default")
    action = policy.act(observation)                          # what `eval act` prints
    summary = knotfly.train("pendulum", {"ppo": {"total_steps": 50_000}}, out="runs/p")

A seed gives the same episode as in Rust (``reset(seed=s)`` is Rust's ``reset(Some(s))``).
Rust errors are raised as ``ValueError`` with the Rust message.
"""

from __future__ import annotations

from functools import partial

import gymnasium
import numpy as np
from gymnasium import spaces

from ._knotfly import Policy as _Policy
from ._knotfly import RustEnv, RustVecEnv
from .training import train

__all__ = [
    "KnotflyEnv",
    "ReplannerEnv",
    "TrackerEnv",
    "PendulumEnv",
    "CartPoleEnv",
    "VectorEnv",
    "Policy",
    "train",
]


def _spaces(parts):
    """Gymnasium spaces from the Rust spec: (observation length, choices or None, low, high)."""
    observation_dim, choices, low, high = parts
    observation_space = spaces.Box(-np.inf, np.inf, shape=(observation_dim,), dtype=np.float32)
    if choices is not None:
        action_space = spaces.Discrete(choices)
    else:
        action_space = spaces.Box(
            np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32), dtype=np.float32
        )
    return observation_space, action_space


def _rust_action(action_space, action):
    """One action as the Rust env takes it: a discrete choice as its index."""
    if isinstance(action_space, spaces.Discrete):
        return [float(int(action))]
    return np.asarray(action, dtype=np.float32).reshape(-1).tolist()


class KnotflyEnv(gymnasium.Env):
    """The training environment of ``train <task>``, stepped in Rust."""

    metadata = {"render_modes": []}

    def __init__(self, task: str, preset: str | None = None, density: float | None = None):
        self._env = RustEnv(task, preset, density)
        self.task = task
        self.observation_space, self.action_space = _spaces(self._env.spaces())

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        observation = self._env.reset(seed)
        return np.asarray(observation, dtype=np.float32), {}

    def step(self, action):
        observation, reward, terminated, truncated = self._env.step(
            _rust_action(self.action_space, action)
        )
        return np.asarray(observation, dtype=np.float32), float(reward), terminated, truncated, {}


class ReplannerEnv(KnotflyEnv):
    """The knot decision's episodes (``train replanner --decision knot``): one decision each, in
    the repair manner of training."""

    def __init__(self, preset: str = "default", density: float | None = None):
        super().__init__("replanner", preset, density)


class TrackerEnv(KnotflyEnv):
    """``train tracker``'s episodes: the residual on the preset's base controller."""

    def __init__(self, preset: str = "default"):
        super().__init__("tracker", preset)


class PendulumEnv(KnotflyEnv):
    """Gymnasium's Pendulum-v1, in Rust."""

    def __init__(self):
        super().__init__("pendulum")


class CartPoleEnv(KnotflyEnv):
    """Gymnasium's CartPole-v1, in Rust."""

    def __init__(self):
        super().__init__("cartpole")


def _same_step_autoreset():
    """Gymnasium's marker for a vector env that resets an ended env within the same step."""
    try:
        from gymnasium.vector import AutoresetMode

        return {"autoreset_mode": AutoresetMode.SAME_STEP}
    except ImportError:  # Gymnasium before 1.1 has no marker
        return {}


class VectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` environments of ``task`` stepped by Rust's rayon vector env, the GIL
    released while they step. An environment that ends is reset in the same step (its seed
    derived from ``seed`` and its index, as in training); its last observation is in
    ``infos["final_obs"]`` where ``infos["_final_obs"]`` is true."""

    metadata = {"render_modes": [], **_same_step_autoreset()}

    def __init__(
        self,
        task: str,
        num_envs: int,
        seed: int = 0,
        preset: str | None = None,
        density: float | None = None,
    ):
        self._args = (task, num_envs, preset, density)
        self._envs = RustVecEnv(task, num_envs, seed, preset, density)
        # A fresh vector env holds its first episodes: the first reset returns them.
        self._fresh = True
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._envs.spaces())
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._dim = self.single_observation_space.shape[0]

    def _observations(self, flat):
        return np.asarray(flat, dtype=np.float32).reshape(self.num_envs, self._dim)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episodes; with ``seed``, the episodes ``VectorEnv(..., seed=seed)`` starts with."""
        task, num_envs, preset, density = self._args
        if seed is not None:
            self._envs = RustVecEnv(task, num_envs, seed, preset, density)
        elif not self._fresh:
            self._envs.reset()
        self._fresh = False
        return self._observations(self._envs.observations()), {}

    def step(self, actions):
        self._fresh = False
        if isinstance(self.single_action_space, spaces.Discrete):
            flat = np.asarray(actions).reshape(self.num_envs).astype(np.float32)
        else:
            flat = np.asarray(actions, dtype=np.float32).reshape(-1)
        observations, rewards, terminated, truncated = self._envs.step(flat.tolist())
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        infos = {}
        ended = terminated | truncated
        if ended.any():
            final = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = np.asarray(self._envs.final_observation(int(i)), dtype=np.float32)
            infos = {"final_obs": final, "_final_obs": ended}
        return (
            self._observations(observations),
            np.asarray(rewards, dtype=np.float64),
            terminated,
            truncated,
            infos,
        )


class Policy:
    """A checkpoint served on Rust's fast path: ``act`` is ``eval act``'s action."""

    def __init__(self, inner):
        self._inner = inner

    @classmethod
    def load(cls, path, task: str | None = None) -> "Policy":
        """The checkpoint in directory ``path``; with ``task``, one of another task is refused."""
        return cls(_Policy.load(str(path), task))

    @property
    def task(self) -> str:
        return self._inner.task

    @property
    def observation_dim(self) -> int:
        return self._inner.observation_dim

    def act(self, observation) -> np.ndarray:
        """The deterministic action for one raw observation (a discrete policy's: its index)."""
        observation = np.asarray(observation, dtype=np.float32).reshape(-1)
        return np.asarray(self._inner.act(observation.tolist()), dtype=np.float32)


_IDS = {
    "Replanner": ("replanner", ReplannerEnv),
    "Tracker": ("tracker", TrackerEnv),
    "Pendulum": ("pendulum", PendulumEnv),
    "CartPole": ("cartpole", CartPoleEnv),
}


def _vector(task, num_envs, **kwargs):
    return VectorEnv(task, num_envs, **kwargs)


for _name, (_task, _class) in _IDS.items():
    _id = f"knotfly/{_name}-v0"
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point=_class,
            vector_entry_point=partial(_vector, _task),
        )
