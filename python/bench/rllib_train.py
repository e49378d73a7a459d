"""RLlib's PPO on knotfly's environments: they are Gymnasium environments, so RLlib trains them
as it trains any (docs/training.md, "Sweeps on a cluster"). Not a CI test: RLlib brings torch.

    pip install "ray[rllib]" torch      # beside knotfly's wheel
    python python/bench/rllib_train.py [pendulum|cartpole|replanner|tracker] [iterations]

Each env runner makes its environments from the registered creator (``env_config`` holds the
class's keywords: ``{"preset": "default", "density": 0.1}`` for the replanner) and steps them
with RLlib's own vector env, one environment per call from Python; RLlib scales rollouts across
a cluster with ``num_env_runners``. Prints each iteration's mean episode return and the steps
sampled so far as JSON lines.
"""

import json
import sys
import time

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.tune.registry import register_env

import knotfly

CLASSES = {
    "pendulum": knotfly.PendulumEnv,
    "cartpole": knotfly.CartPoleEnv,
    "replanner": knotfly.ReplannerEnv,
    "tracker": knotfly.TrackerEnv,
}


def main():
    task = sys.argv[1] if len(sys.argv) > 1 else "pendulum"
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    env_class = CLASSES[task]
    register_env(f"knotfly-{task}", lambda env_config: env_class(**env_config))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    config = (
        PPOConfig()
        .environment(f"knotfly-{task}", env_config={})
        .env_runners(num_env_runners=1, num_envs_per_env_runner=8)
        .training(train_batch_size_per_learner=2048, minibatch_size=256, num_epochs=10, lr=1e-3)
    )
    algo = config.build_algo()
    started = time.perf_counter()
    for iteration in range(iterations):
        result = algo.train()
        runners = result["env_runners"]
        print(json.dumps({
            "iteration": iteration,
            "episode_return_mean": runners.get("episode_return_mean"),
            "env_steps_sampled": runners.get("num_env_steps_sampled_lifetime"),
            "seconds": time.perf_counter() - started,
        }))
    algo.stop()
    ray.shutdown()


if __name__ == "__main__":
    main()
