"""train.callbacks: the PID Lagrangian (Stooke et al. 2020) against values computed by hand, and the critic
warm-up acting as rsa's (deterministic base actions, actor frozen, λ held) on a small real PPO run."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from classic.errors import ConfigError
from train.callbacks import CriticWarmupCallback, PIDLagrangian, actor_parameters, lagrange_update
from train.train import LagrangeConf, zero_init_action_net


def test_pid_with_integral_only_is_the_plain_update():
    conf = LagrangeConf(method="pid", kp=0.0, ki=2.0, kd=0.0, cost_limit=0.1, init=1.0, max=10.0)
    pid, lam = PIDLagrangian(conf), 1.0
    for cost in (0.6, 0.0, 0.0, 0.0, 0.0, 3.0, 10.0, 0.0, 0.0):  # saturates at max, then comes down alike
        lam = lagrange_update(lam, cost, _plain(conf))
        assert pid.update(cost) == pytest.approx(lam)


def _plain(conf):
    import dataclasses

    return dataclasses.replace(conf, method="plain", lr=conf.ki)


def test_pid_terms_by_hand():
    conf = LagrangeConf(method="pid", kp=1.0, ki=0.5, kd=2.0, ema=0.5, cost_limit=0.1, init=1.0, max=50.0)
    pid = PIDLagrangian(conf)
    assert pid.lam == 1.0 and pid.integral == pytest.approx(2.0)  # init / ki
    # first rollout, cost 0.5: smoothed 0.5, I = 2 + 0.4, P = 0.4, D = 0 (nothing before)
    assert pid.update(0.5) == pytest.approx(1.0 * 0.4 + 0.5 * 2.4)
    # cost 1.5: smoothed 0.5*0.5 + 0.5*1.5 = 1.0, I = 2.4 + 1.4 = 3.8, P = 0.9, D = 0.5
    assert pid.update(1.5) == pytest.approx(0.9 + 0.5 * 3.8 + 2.0 * 0.5)
    # cost 0: smoothed 0.5, I = 3.7, P = 0.4, D = 0 (a fall in cost does not pull λ down through D)
    assert pid.update(0.0) == pytest.approx(0.4 + 0.5 * 3.7)
    state = pid.state()
    again = PIDLagrangian(conf)
    again.load(state, pid.lam)
    assert again.update(0.2) == pytest.approx(pid.update(0.2))  # --resume continues the same controller
    big = PIDLagrangian(LagrangeConf(method="pid", ki=100.0, max=10.0))
    assert big.update(5.0) == 10.0  # clipped to max
    for bad in ({"method": "pd"}, {"kd": -1.0}, {"ema": 1.0}):
        with pytest.raises(ConfigError):
            LagrangeConf(**bad)


def _ppo(steps_warmup: int, total: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = DummyVecEnv([lambda: gym.make("Pendulum-v1")])
    kwargs = {"log_std_init": -0.5, "net_arch": {"pi": [16], "vf": [16]}}
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu", policy_kwargs=kwargs)
    zero_init_action_net(model)
    before = [p.detach().clone() for p in actor_parameters(model.policy)]
    value = [p.detach().clone() for p in model.policy.mlp_extractor.value_net.parameters()]
    warm = CriticWarmupCallback(steps_warmup)
    model.learn(total, callback=warm)
    return model, before, value, warm


def test_the_warmup_rolls_out_the_base_and_trains_only_the_critic():
    torch.manual_seed(0)
    model, before, value, warm = _ppo(steps_warmup=10_000, total=128)
    assert np.all(model.rollout_buffer.actions == 0.0)  # the mean of the zero residual: the base itself
    for p0, p1 in zip(before, actor_parameters(model.policy), strict=True):
        torch.testing.assert_close(p0, p1, rtol=0, atol=0)
    moved = [p for p in model.policy.mlp_extractor.value_net.parameters()]
    assert any(not torch.equal(a, b) for a, b in zip(value, moved, strict=True))
    assert "forward" not in model.policy.__dict__ and not warm.frozen  # restored at the end


def test_after_the_warmup_the_rollouts_sample_and_the_actor_learns():
    model, before, _, warm = _ppo(steps_warmup=64, total=192)
    # rollout 1 (steps 0-64): base; rollout 2 ends past the warm-up: sampled, the first actor update
    assert np.any(model.rollout_buffer.actions != 0.0)
    assert any(not torch.equal(a, b) for a, b in zip(before, actor_parameters(model.policy), strict=True))
    assert not warm.frozen


def test_lambda_is_held_while_the_critic_warms_up_when_asked(tmp_path):
    import dataclasses
    import json

    from train.train import load_conf, train

    base = load_conf()
    conf = dataclasses.replace(
        base,
        total_steps=128,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=128,
        env={"env": {"time_limit_s": 3.0}},  # 30-step episodes: several end in each rollout
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        ppo=dataclasses.replace(base.ppo, n_steps=64, batch_size=32, n_epochs=1, critic_warmup_steps=64),
        lagrange=dataclasses.replace(base.lagrange, method="pid", ki=5.0, hold_during_warmup=True),
        validation=dataclasses.replace(base.validation, every_steps=0),
    )
    train(conf, tmp_path / "run", vec="dummy")
    saved = json.loads((tmp_path / "run" / "lagrange.json").read_text())
    # rollout 1 in the warm-up: held at init; rollout 2 (past it): one PID step on cost-free episodes
    assert saved["lambda"] == pytest.approx(conf.lagrange.init - conf.lagrange.ki * conf.lagrange.cost_limit)
    assert saved["pid"]["integral"] == pytest.approx(conf.lagrange.init / conf.lagrange.ki - conf.lagrange.cost_limit)
