"""The Python package against Rust: Gymnasium's checker, seeded episodes identical to the ones
Rust steps (tests/fixtures/reference.json, written by training/tests/python_reference.rs),
``Policy.act`` equal to ``eval act``, the vector env, and bad arguments as exceptions."""

import json
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import knotfly

HERE = Path(__file__).parent
ROOT = HERE.parent.parent
REFERENCE = json.loads((HERE / "fixtures" / "reference.json").read_text())

ENVS = {
    "replanner": lambda: knotfly.ReplannerEnv(preset="default"),
    "tracker": lambda: knotfly.TrackerEnv(preset="default"),
    "pendulum": knotfly.PendulumEnv,
    "cartpole": knotfly.CartPoleEnv,
}


@pytest.mark.parametrize("task", sorted(ENVS))
def test_the_environment_checker_passes(task):
    env = ENVS[task]()
    assert isinstance(env, gymnasium.Env)
    with warnings.catch_warnings():
        # Unbounded observations and the tracker's and pendulum's action boxes are warned about,
        # not wrong.
        warnings.simplefilter("ignore", UserWarning)
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("name", ["Replanner", "Tracker", "Pendulum", "CartPole"])
def test_the_ids_make_the_environments(name):
    env = gymnasium.make(f"knotfly/{name}-v0")
    observation, _ = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    envs = gymnasium.make_vec(f"knotfly/{name}-v0", num_envs=3, vectorization_mode="vector_entry_point")
    observations, _ = envs.reset(seed=3)
    assert observations.shape == (3, env.observation_space.shape[0])


@pytest.mark.parametrize("episode", REFERENCE["episodes"], ids=lambda e: e["task"])
def test_a_seed_gives_the_episode_rust_steps(episode):
    env = ENVS[episode["task"]]()
    observation, _ = env.reset(seed=episode["seed"])
    np.testing.assert_array_equal(observation, np.asarray(episode["reset"], dtype=np.float32))
    for step in episode["steps"]:
        action = step["action"]
        if isinstance(env.action_space, gymnasium.spaces.Discrete):
            action = int(action[0])
        observation, reward, terminated, truncated, _ = env.step(np.asarray(action, dtype=np.float32))
        np.testing.assert_array_equal(observation, np.asarray(step["observation"], dtype=np.float32))
        assert reward == step["reward"]
        assert (terminated, truncated) == (step["terminated"], step["truncated"])


@pytest.mark.parametrize("policy", REFERENCE["policies"], ids=lambda p: p["path"])
def test_policy_act_is_eval_act(policy):
    served = knotfly.Policy.load(ROOT / policy["path"], task=policy["task"])
    assert served.task == policy["task"]
    action = served.act(policy["observation"])
    np.testing.assert_allclose(action, policy["action"], rtol=0, atol=1e-6)


def test_the_vector_env_is_seeded_and_resets_ended_episodes():
    def run(seed):
        envs = knotfly.VectorEnv("cartpole", num_envs=4, seed=seed)
        assert isinstance(envs, gymnasium.vector.VectorEnv)
        observations, _ = envs.reset()
        actions = np.random.default_rng(5)
        history, finals = [observations], 0
        for _ in range(60):
            observations, rewards, terminated, truncated, infos = envs.step(actions.integers(0, 2, size=4))
            history.append(observations)
            if "_final_obs" in infos:
                finals += int(infos["_final_obs"].sum())
                for i in np.flatnonzero(infos["_final_obs"]):
                    assert infos["final_obs"][i].shape == (4,)
        return np.stack(history), finals

    first, finals = run(1)
    again, _ = run(1)
    other, _ = run(2)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert finals > 0, "random pushes end some CartPole episodes within 60 steps"
    # reset(seed=s) starts the episodes VectorEnv(seed=s) starts with.
    envs = knotfly.VectorEnv("cartpole", num_envs=4, seed=9)
    envs.step(np.zeros(4, dtype=np.int64))
    observations, _ = envs.reset(seed=1)
    np.testing.assert_array_equal(observations, first[0])


def test_bad_arguments_raise_python_exceptions():
    with pytest.raises(ValueError, match="unknown preset `nope`"):
        knotfly.ReplannerEnv(preset="nope")
    with pytest.raises(ValueError, match="forest.density"):
        knotfly.ReplannerEnv(density=-1.0)
    with pytest.raises(ValueError, match="unknown task"):
        knotfly.KnotflyEnv("quadruped")
    with pytest.raises(ValueError, match="checkpoint is for task `tracker`, expected `replanner`"):
        knotfly.Policy.load(ROOT / "policies" / "pretrained" / "tracker-default", task="replanner")
    with pytest.raises(ValueError, match="policy.json"):
        knotfly.Policy.load(HERE)
    policy = knotfly.Policy.load(ROOT / "policies" / "pretrained" / "tracker-thesis")
    with pytest.raises(ValueError, match="observes 13"):
        policy.act([0.0, 1.0])
    env = knotfly.PendulumEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(3, dtype=np.float32))
    envs = knotfly.VectorEnv("pendulum", num_envs=2)
    with pytest.raises(ValueError, match="actions"):
        envs.step(np.zeros(5, dtype=np.float32))
    with pytest.raises(ValueError):
        knotfly.VectorEnv("pendulum", num_envs=0)



def test_the_environments_may_be_stepped_from_another_thread():
    import threading

    def run(envs, single):
        envs.reset()
        single.reset(seed=4)
        out = []
        for k in range(5):
            out.append(envs.step(np.full((3, 1), 0.5 - 0.2 * k, dtype=np.float32))[0])
            out.append(single.step(np.array([0.1 * k], dtype=np.float32))[0][None, :])
        return np.concatenate(out)

    here = run(knotfly.VectorEnv("pendulum", num_envs=3, seed=2), knotfly.PendulumEnv())
    envs, single, there = knotfly.VectorEnv("pendulum", num_envs=3, seed=2), knotfly.PendulumEnv(), []
    worker = threading.Thread(target=lambda: there.append(run(envs, single)))
    worker.start()
    worker.join()
    assert there, "stepping from the worker thread raised"
    np.testing.assert_array_equal(there[0], here)
