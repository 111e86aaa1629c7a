"""--backend ray (the optional [ray] extra): evaluation episodes as Ray tasks give the local backend's
records for the same seeds, and SB3 PPO trains on envs in Ray actors (RayVecEnv). One local Ray of 2
CPUs for the module (its start costs seconds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from train.evaluation.evaluate import EvalSpec, evaluate  # noqa: E402
from train.evaluation.records import EPISODE_KEYS  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_tasks_give_the_local_records_for_the_same_seeds(local_ray):
    spec = EvalSpec(
        controllers=("manual", "classical"),
        scenarios=("thesis-corridor",),
        users=("tremor",),
        episodes=2,
        seed=11,
        workers=1,
    )
    local_report, local = evaluate(spec, progress=False)
    ray_report, remote = evaluate(spec, progress=False, backend="ray")
    assert [{k: r[k] for k in EPISODE_KEYS} for r in remote] == [{k: r[k] for k in EPISODE_KEYS} for r in local]
    assert ray_report == local_report


def test_ppo_on_envs_in_ray_actors(local_ray, tmp_path):
    from train.ray_vec_env import RayVecEnv
    from train.train import load_conf, make_env, train

    base = load_conf()
    conf = dataclasses.replace(
        base,
        total_steps=256,
        n_envs=2,
        progress_bar=False,
        env={"env": {"time_limit_s": 3.0}},  # 30-step episodes: the actors auto-reset within a rollout
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        ppo=dataclasses.replace(base.ppo, n_steps=64, batch_size=64, n_epochs=1),
        validation=dataclasses.replace(base.validation, every_steps=0),
    )
    s = train(conf, tmp_path / "run", vec="ray")
    assert s["steps"] == 256 and (tmp_path / "run" / "final_model.zip").is_file()

    vec = RayVecEnv([make_env(conf, rank) for rank in range(2)])
    try:
        vec.seed(5)
        obs = vec.reset()
        assert obs.shape == (2, *vec.observation_space.shape)
        ends = 0
        for _ in range(35):
            obs, rew, done, infos = vec.step(np.zeros((2, *vec.action_space.shape), np.float32))
            ends += int(done.sum())
            for d, info in zip(done, infos, strict=True):
                assert not d or info["terminal_observation"].shape == vec.observation_space.shape
        assert ends >= 2 and np.all(np.isfinite(rew))
        assert vec.get_attr("render_mode") == [None, None]
    finally:
        vec.close()


@pytest.mark.parametrize("local_first", [True, False])
def test_ray_vec_env_steps_as_the_envs_in_this_process(local_ray, local_first):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.ray_vec_env import RayVecEnv
    from train.train import load_conf, make_env

    base = load_conf()
    conf = dataclasses.replace(
        base,
        n_envs=2,
        env={"env": {"time_limit_s": 2.0}},  # 20-step episodes: the resets at episode end are compared too
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
    )
    fns = [make_env(conf, rank) for rank in range(2)]
    ray_vec, here = RayVecEnv(fns, local_first=local_first), DummyVecEnv(fns)
    try:
        for vec in (ray_vec, here):
            vec.seed(3)
        assert np.array_equal(ray_vec.reset(), here.reset())
        rng = np.random.default_rng(0)
        for _ in range(45):
            action = rng.uniform(-1.0, 1.0, (2, *here.action_space.shape)).astype(np.float32)
            a, b = ray_vec.step(action), here.step(action)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[2], b[2])
            assert np.array_equal(a[1].astype(np.float32), b[1])  # DummyVecEnv keeps rewards in float32
            for ia, ib in zip(a[3], b[3], strict=True):
                assert ia.keys() == ib.keys() and ia["TimeLimit.truncated"] == ib["TimeLimit.truncated"]
                if "terminal_observation" in ib:
                    assert np.array_equal(ia["terminal_observation"], ib["terminal_observation"])
        assert ray_vec.get_attr("render_mode") == here.get_attr("render_mode")
    finally:
        ray_vec.close()
        here.close()
