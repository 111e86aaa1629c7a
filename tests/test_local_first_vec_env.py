"""LocalFirstVecEnv (env 0 in the training process, the others in workers) against SB3's SubprocVecEnv:
the same observations, rewards, dones and infos step for step through episode ends, the same VecEnv
calls, and a training run that ends on the same weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import SubprocVecEnv
from test_train_seeds import tiny_config

import train.train as tt
from train.local_first_vec_env import LocalFirstVecEnv, LocalPipe


def _run(vec, steps: int) -> list:
    vec.seed(11)
    out = [vec.reset()]
    rng = np.random.default_rng(3)
    for _ in range(steps):
        obs, rew, done, infos = vec.step(rng.uniform(-0.2, 0.2, (vec.num_envs, 3)).astype(np.float32))
        out.append((obs, rew, done, [{k: v for k, v in i.items() if k != "episode"} for i in infos]))
    out.append(vec.env_method("set_lambda", 2.0))
    out.append(vec.get_attr("lam"))
    return out


def _equal(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_steps_resets_and_calls_equal_subproc_vec_envs(tmp_path):
    conf = tt.load_conf(tiny_config(tmp_path, n_envs=2, time_limit_s=2.0))
    fns = [tt.make_env(conf, rank) for rank in range(2)]
    ref = SubprocVecEnv(fns, start_method="spawn")
    try:
        expected = _run(ref, 45)  # 20-step episodes: two ends in each env
    finally:
        ref.close()
    local = LocalFirstVecEnv(fns, start_method="spawn")
    try:
        got = _run(local, 45)
        assert len(local.processes) == 1 and isinstance(local.remotes[0], LocalPipe)
        assert local.env_is_wrapped(tt.LagrangeWrapper) == [True, True]
    finally:
        local.close()
    here = local.remotes[0].env.unwrapped  # env 0's RandomisedEnv: its pybullet clients closed too
    assert here._envs and all(e.unwrapped.base._closed for e in here._envs.values())
    assert sum(bool(d[2].any()) for d in expected[1:-2]) >= 2  # episodes ended on the way
    assert _equal(got, expected)
    assert got[-1] == [2.0, 2.0]


def test_one_env_is_refused():
    with pytest.raises(ValueError, match="2 envs"):
        LocalFirstVecEnv([lambda: None])


def test_training_ends_on_the_weights_of_subproc_workers(tmp_path, monkeypatch):
    conf = tt.load_conf(tiny_config(tmp_path, n_envs=2), total_steps=128)
    tt.train(conf, tmp_path / "local")
    import train.local_first_vec_env as lf

    monkeypatch.setattr(lf, "LocalFirstVecEnv", SubprocVecEnv)  # what train() ran before
    tt.train(conf, tmp_path / "subproc")
    a, b = (
        PPO.load(str(tmp_path / d / "final_model.zip"), device="cpu").policy.state_dict() for d in ("local", "subproc")
    )
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
