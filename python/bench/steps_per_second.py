"""Env steps per second from Python: knotfly's vector env (Rust's rayon vector env underneath)
against Gymnasium's SyncVectorEnv of the same environments (both resetting an ended
environment within the step), 32 environments, uniformly random
actions from a seeded stream, the `default` presets. The Rust side is

    RAYON_NUM_THREADS=2 cargo run --release -p knotfly-experiments --bin vec_env_rate -- TASK 32 STEPS 1

Run: RAYON_NUM_THREADS=2 python python/bench/steps_per_second.py [steps]
"""

import sys
import time

import gymnasium
import numpy as np

import knotfly

ENVS = {"replanner": knotfly.ReplannerEnv, "tracker": knotfly.TrackerEnv}


def rate(envs, steps, seed=1):
    envs.reset(seed=seed)
    envs.action_space.seed(seed)
    started = time.perf_counter()
    for _ in range(steps):
        envs.step(envs.action_space.sample())
    return steps * envs.num_envs / (time.perf_counter() - started)


def main():
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    for task, make in ENVS.items():
        vector = rate(knotfly.VectorEnv(task, num_envs=32, seed=1), steps)
        # Same-step autoreset, as knotfly's: every step of either is a transition with a reward
        # (in Gymnasium's default next-step mode every other step of a one-step replanner
        # episode would be a reset).
        same_step = gymnasium.vector.AutoresetMode.SAME_STEP
        sync = rate(gymnasium.vector.SyncVectorEnv([make] * 32, autoreset_mode=same_step), steps)
        print(f"{task}: knotfly.VectorEnv {vector:.0f} env steps/s, SyncVectorEnv {sync:.0f} env steps/s")


if __name__ == "__main__":
    main()
