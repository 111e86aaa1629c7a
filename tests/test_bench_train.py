"""wheelnav bench train: the split of a training run's time (parts that fit in the loop, every worker's
steps counted), the product code left untouched; a seeded training run is deterministic."""

from __future__ import annotations

import json

import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import SubprocVecEnv
from test_train_seeds import tiny_config

import train.train as tt
from wheelnav.cli import main


def test_short_run_splits_the_loop_and_restores_what_it_wrapped(tmp_path, capsys):
    before = (ActorCriticPolicy.forward, SubprocVecEnv.step_wait, SubprocVecEnv.step_async, PPO.train, tt.make_env)
    assert (
        main(
            [
                "bench",
                "train",
                "--config",
                str(tiny_config(tmp_path, n_envs=2, time_limit_s=2.0)),
                "--steps",
                "64",
                "--json",
            ]
        )
        == 0
    )
    r = json.loads(capsys.readouterr().out)  # the SB3 logger's tables do not reach stdout
    assert r["steps"] == 64 and r["n_envs"] == 2 and r["steps_per_s"] > 0.0
    assert len(r["workers"]) == 2 and all(w["step_ms"] > 0.0 and w["resets"] >= 2 for w in r["workers"])
    # 32 steps per worker on thesis-line, one episode ended every 20 steps (2 s episodes)
    assert r["scenarios"]["thesis-line"]["steps"] == 64 and r["scenarios"]["thesis-line"]["episodes"] == 2 * (32 // 20)
    split = r["split"]
    assert set(split) == {"env_step", "env_reset", "ipc_and_imbalance", "forward", "send", "rest", "ppo_update"}
    # the timed parts fit in the loop (nothing counted twice) and the main process waits at least as
    # long as the mean worker steps and resets
    assert split["rest"] > -0.01 and split["ipc_and_imbalance"] > -0.01
    assert sum(split.values()) == pytest.approx(1.0, abs=0.01)
    assert r["main_ms_per_vec_step"]["forward"] > 0.0 and r["ppo_update_s"] > 0.0
    assert (ActorCriticPolicy.forward, SubprocVecEnv.step_wait, SubprocVecEnv.step_async, PPO.train) == before[:4]
    assert tt.make_env is before[4]


def test_bad_steps_or_a_single_env_is_a_one_line_error(tmp_path, capsys):
    assert main(["bench", "train", "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err
    assert main(["bench", "train", "--config", str(tiny_config(tmp_path, n_envs=1))]) == 2
    assert "n_envs >= 2" in capsys.readouterr().err


def _final_weights(out) -> dict:
    return PPO.load(str(out / "final_model.zip"), device="cpu").policy.state_dict()


def test_training_with_a_seed_is_deterministic(tmp_path):
    """Same seed, same final weights bit for bit with the shipped 2 SubprocVecEnv workers (the actor
    learns from the first rollout: no critic warm-up): throughput runs compare equal work."""
    conf = tt.load_conf(tiny_config(tmp_path, n_envs=2), total_steps=128)
    tt.train(conf, tmp_path / "a")
    tt.train(conf, tmp_path / "b")
    a, b = (_final_weights(tmp_path / d) for d in ("a", "b"))
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert a["action_net.weight"].abs().sum() > 0.0  # the actor moved from its zero start
