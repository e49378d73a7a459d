"""Stable-Baselines3's PPO on Gymnasium's Pendulum-v1 with RL-Zoo's hyper-parameters (gSDE
included): seconds of training to the first snapshot whose 50 deterministic episodes average
>= -200 (snapshot time excluded), the side of docs/recorded/pendulum-time-to-threshold.md that
is not knotfly's. Needs ``pip install torch stable-baselines3 gymnasium``; not a CI test.

    python python/bench/sb3_pendulum.py SEED [STEPS]
"""
import copy, sys, time, json
import torch
torch.set_num_threads(2)
import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 1
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 100_000

class Snapshots(BaseCallback):
    def __init__(self):
        super().__init__()
        self.snaps, self.excluded, self.t0 = [], 0.0, None
    def _snap(self):
        s = time.perf_counter()
        self.snaps.append((self.num_timesteps, s - self.t0 - self.excluded,
                           copy.deepcopy(self.model.policy.state_dict())))
        self.excluded += time.perf_counter() - s
    def _on_training_start(self):
        self.t0 = time.perf_counter()
    def _on_rollout_start(self):
        if self.num_timesteps > 0:
            self._snap()
    def _on_training_end(self):
        self._snap()
    def _on_step(self):
        return True

env = make_vec_env("Pendulum-v1", n_envs=4, seed=seed)
model = PPO("MlpPolicy", env, n_steps=1024, gae_lambda=0.95, gamma=0.9, n_epochs=10,
            ent_coef=0.0, learning_rate=1e-3, clip_range=0.2, use_sde=True, sde_sample_freq=4,
            seed=seed, verbose=0)
cb = Snapshots()
t = time.perf_counter()
model.learn(total_timesteps=steps, callback=cb)
wall = time.perf_counter() - t
eval_env = gym.make("Pendulum-v1")
first = None
rows = []
for n, secs, state in cb.snaps:
    model.policy.load_state_dict(state)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=50, deterministic=True)
    rows.append((n, round(secs, 3), round(float(mean), 1)))
    if first is None and mean >= -200:
        first = (n, secs, mean)
final_mean, final_std = evaluate_policy(model, eval_env, n_eval_episodes=100, deterministic=True)
print(json.dumps({"seed": seed, "steps": steps, "wall_s": round(wall, 2),
                  "sps": round(steps / wall, 1),
                  "first_at_or_above_-200": first and {"steps": first[0], "train_s": round(first[1], 2), "mean50": round(float(first[2]), 1)},
                  "final_100": [round(float(final_mean), 1), round(float(final_std), 1)],
                  "curve": rows}))
