"""Stable-Baselines3's PPO on knotfly's replanner, exported as a knotfly checkpoint: the two
frameworks side by side on the same environment (docs/recorded/replanner-sb3.md).

SB3 trains on ``knotfly/Replanner-v0`` (the ``default`` preset, ρ 0.1: ``train replanner``'s
repair episodes), stepped by knotfly's rayon vector env behind SB3's ``VecEnv`` interface, for
``train replanner``'s default 1,228,800 steps, with knotfly's replanner hyper-parameters where
SB3 has them (32 envs × 64 steps, 4 minibatches, 10 epochs, lr 3e-4 annealed linearly, γ 0.99,
λ 0.95, clip 0.2, [64, 64] tanh actor and critic, log σ₀ −2, observations and rewards
normalised and clipped at 10 by ``VecNormalize``). The last policy is exported with its
observation statistics by ``knotfly.export.export_sb3`` as a repair policy, so that ``eval
replanner --checkpoint OUT/policy`` flies it as it flies knotfly's own:

    python python/bench/sb3_replanner.py OUT [steps] [seed]
    cargo run --release --bin eval -- replanner --checkpoint OUT/policy --episodes 500 --seed 1

Needs ``pip install stable-baselines3`` (which brings torch) beside knotfly's wheel; not a CI
test. Prints the training's wall time and steps per second, and writes them to OUT/sb3.json.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import knotfly
from knotfly.export import export_sb3

STEPS = 1_228_800  # `train replanner`'s default on `default`
ENVS = 32


class KnotflyVecEnv(VecEnv):
    """knotfly's rayon vector env (``knotfly.VectorEnv``) as SB3's ``VecEnv``: an ended env is
    reset within the step, its last observation in ``infos[i]["terminal_observation"]``."""

    def __init__(self, task, num_envs, seed, **options):
        self.envs = knotfly.VectorEnv(task, num_envs=num_envs, seed=seed, **options)
        super().__init__(
            num_envs, self.envs.single_observation_space, self.envs.single_action_space
        )
        self._seed = seed
        self._actions = None

    def reset(self):
        observations, _ = self.envs.reset(seed=self._seed)
        return observations

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        observations, rewards, terminated, truncated, info = self.envs.step(self._actions)
        dones = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return observations, rewards.astype(np.float32), dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.envs, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        raise NotImplementedError("knotfly's vector env has no per-env attributes")

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError("knotfly's vector env has no per-env methods")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices


def main():
    out = Path(sys.argv[1])
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else STEPS
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    torch.set_num_threads(2)
    env = VecNormalize(
        KnotflyVecEnv("replanner", ENVS, seed, preset="default", density=0.1),
        norm_obs=True,
        norm_reward=True,
        clip_obs=10.0,
        clip_reward=10.0,
        gamma=0.99,
        epsilon=1e-8,
    )
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=64,
        batch_size=ENVS * 64 // 4,
        n_epochs=10,
        learning_rate=lambda remaining: 3e-4 * remaining,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "log_std_init": -2.0},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - started
    space = env.action_space
    policy = export_sb3(
        {k: v.cpu().numpy() for k, v in model.policy.state_dict().items()},
        out / "policy",
        task="replanner",
        preset="default",
        action_low=space.low,
        action_high=space.high,
        observation_mean=env.obs_rms.mean,
        observation_var=env.obs_rms.var,
        clip=env.clip_obs,
        epsilon=env.epsilon,
        repair=True,
        steps=model.num_timesteps,
        seed=seed,
        training={"exported_from": "stable-baselines3", "script": "python/bench/sb3_replanner.py"},
    )
    record = {
        "steps": model.num_timesteps,
        "seconds": seconds,
        "steps_per_second": model.num_timesteps / seconds,
        "torch": torch.__version__,
        "stable_baselines3": __import__("stable_baselines3").__version__,
        "policy": str(policy),
    }
    (out / "sb3.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record))


if __name__ == "__main__":
    main()
