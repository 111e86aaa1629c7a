"""policies.residual / policies.learned: the residual arithmetic against the baselines it must reproduce,
the zero-initialised network = the classical stack bit for bit in pybullet, a policy that ignores the
user scoring badly, the Lagrangian reward, and the learned factory's deploy contract."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from policies.blend import BlendPolicy
from policies.classical import ClassicalPolicy
from policies.contract import OBS_SIZE, SharedConf
from policies.residual import (
    DELTA_HIGH,
    DELTA_LOW,
    ResidualActionWrapper,
    ResidualConf,
    ResidualPolicy,
    base_action,
    compose,
)


def _random_obs(rng, n):
    obs = rng.uniform(-1.0, 1.0, (n, OBS_SIZE)).astype(np.float32)
    obs[: n // 3, 0:2] *= 0.04  # a third with the stick inside the deadband (released)
    return obs


def test_zero_residual_on_the_classical_base_is_the_classical_arbitration():
    rng = np.random.default_rng(0)
    classical = ClassicalPolicy(ControllerConf())
    conf = ResidualConf()
    for obs in _random_obs(rng, 300):
        assert np.array_equal(compose(obs, np.zeros(3), conf), classical.act(obs))


def test_zero_residual_on_the_blend_base_is_the_fixed_blend():
    rng = np.random.default_rng(1)
    for alpha in (0.0, 0.3, 0.5, 1.0):
        blend = BlendPolicy(alpha)
        conf = ResidualConf(base="blend", blend_alpha=alpha)
        for obs in _random_obs(rng, 50):
            assert np.allclose(compose(obs, np.zeros(3), conf), blend.act(obs), atol=1e-7)


def test_compose_is_the_clipped_sum_and_reaches_every_action_from_either_base():
    rng = np.random.default_rng(2)
    conf = ResidualConf()
    for obs, d in zip(_random_obs(rng, 300), rng.uniform(-3, 3, (300, 3)), strict=True):
        want = np.clip(base_action(obs, conf) + np.clip(d, DELTA_LOW, DELTA_HIGH), -1, 1)
        assert np.allclose(compose(obs, d, conf), want, atol=1e-7)
    # any target action in [-1, 1]^3 is reachable from both base values of α (-1 and +1)
    for target in rng.uniform(-1, 1, (100, 3)):
        for stick in (0.0, 0.9):
            obs = np.zeros(OBS_SIZE, np.float32)
            obs[0] = stick
            d = target - base_action(obs, conf)
            assert np.all(d >= DELTA_LOW - 1e-6) and np.all(d <= DELTA_HIGH + 1e-6)
            assert np.allclose(compose(obs, d, conf), target, atol=1e-6)
    with pytest.raises(ConfigError):
        compose(np.zeros(OBS_SIZE), [0.0, np.nan, 0.0], conf)
    with pytest.raises(ConfigError):
        ResidualConf(base="other")


def _zero_init_model():
    """A freshly built PPO of the training config, on a tiny dummy env (never stepped)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from policies.residual import DELTA_SPACE
    from train.train import TrainConf, build_model

    class Box(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (OBS_SIZE,), np.float32)
        action_space = DELTA_SPACE

        def reset(self, *, seed=None, options=None):
            return np.zeros(OBS_SIZE, np.float32), {}

        def step(self, a):
            return np.zeros(OBS_SIZE, np.float32), 0.0, True, False, {}

    return build_model(TrainConf(), DummyVecEnv([Box]), None)


def test_untrained_network_drives_exactly_like_the_classical_stack_in_pybullet():
    """Silver et al. 2018 initialisation: zero last layer -> mean delta 0 -> the classical controller."""
    from policies.residual import TorchModel
    from wheelenv.env import SidewalkEnv
    from wheelenv.shared_control import make_policy, shared_conf_for

    model = TorchModel.__new__(TorchModel)
    model.model = _zero_init_model()
    import torch

    model._torch = torch
    model.path, model.backend = None, "torch"
    rng = np.random.default_rng(3)
    assert np.array_equal(model.deltas(rng.uniform(-1, 1, (64, OBS_SIZE))), np.zeros((64, 3), np.float32))
    env = SidewalkEnv("thesis-corridor", "tremor")
    try:
        classical = make_policy("classical", env)
        learned = ResidualPolicy(model, shared_conf_for(env))
        runs = []
        for policy in (classical, learned):
            env.reset(seed=5)
            policy.reset(env.route, env.start_pose, env.t_s)
            cmds = []
            for _ in range(60):
                cmd = policy.step(env.frame)
                cmds.append((cmd.v_m_s, cmd.omega_rad_s))
                *_, term, trunc, _info = env.step_command(cmd)
                if term or trunc:
                    break
            runs.append(np.array(cmds))
        assert len(runs[0]) == len(runs[1]) and np.abs(runs[0]).max() > 0.1
        assert np.array_equal(runs[0], runs[1])
    finally:
        env.close()


def _episode(env, choose, steps):
    obs, _ = env.reset(seed=11)
    total, terms, agree = 0.0, {}, 0
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(choose(obs))
        total += r
        for k, v in info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        agree += (
            np.hypot(
                info["executed_v_m_s"] - info["user_v_m_s"], info["executed_omega_rad_s"] - info["user_omega_rad_s"]
            )
            <= 0.1
        )
        if term or trunc:
            break
    return total, terms, agree


def test_a_policy_that_ignores_the_user_scores_badly():
    """α = 1 always (the autonomy alone, the stick ignored) against the classical base, same episode."""
    from wheelenv.shared_control import SharedControlEnv

    env = ResidualActionWrapper(SharedControlEnv("thesis-square", "cooperative"))
    try:
        steps = 120
        base_ret, base_terms, base_agree = _episode(env, lambda o: np.zeros(3, np.float32), steps)
        ignore = lambda o: np.array([1.0, 0.0, 0.0], np.float32) - base_action(o, env.conf)  # noqa: E731
        ign_ret, ign_terms, ign_agree = _episode(env, ignore, steps)
        w = env.unwrapped.conf.reward.w_override
        # the cooperative user holds the stick all along: α = 1 is charged w_override on every step
        assert ign_terms["override"] == pytest.approx(-w * steps, rel=0.05)
        assert base_terms["override"] == 0.0
        assert ign_ret < base_ret - 0.5 * w * steps
        assert ign_agree < base_agree
    finally:
        env.close()


def test_the_trust_region_charges_the_squared_correction_and_nothing_else():
    """w_delta x |delta|² per step (delta clipped to its box), the same episode otherwise."""
    from wheelenv.shared_control import SharedControlEnv

    inner = SharedControlEnv("thesis-square", "cooperative")
    try:
        deltas = np.random.default_rng(3).uniform(-0.3, 0.3, (30, 3)).astype(np.float32)
        deltas[::5] = 0.0
        deltas[7] = [5.0, -3.0, 0.0]  # beyond the box: charged as clipped, [2, -1, 0]
        runs = {}
        for w in (0.0, 2.0):
            env = ResidualActionWrapper(inner, w_delta=w)
            env.reset(seed=11)
            runs[w] = [(*env.step(d)[1:], d) for d in deltas]
        for (r0, *_, i0, d), (r2, *_, i2, _) in zip(runs[0.0], runs[2.0], strict=True):
            dc = np.clip(d, DELTA_LOW, DELTA_HIGH)
            charge = -2.0 * float(np.dot(dc, dc))
            assert "delta" not in i0["reward_terms"]
            assert i2["reward_terms"].get("delta", 0.0) == pytest.approx(charge, abs=1e-6)
            assert r2 == pytest.approx(r0 + charge, abs=1e-6)
            assert np.array_equal(i0["action"], i2["action"])
        assert runs[2.0][7][-2]["reward_terms"]["delta"] == pytest.approx(-2.0 * 5.0)
        with pytest.raises(ConfigError):
            ResidualActionWrapper(inner, w_delta=-1.0)
    finally:
        inner.close()


def test_lagrange_wrapper_subtracts_lambda_times_cost():
    import gymnasium as gym

    from train.train import LagrangeWrapper

    class CostEnv(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed=None, options=None):
            self.k = 0
            return np.zeros(1, np.float32), {}

        def step(self, a):
            self.k += 1
            return np.zeros(1, np.float32), 2.0, False, False, {"cost": 0.1 * self.k}

    env = LagrangeWrapper(CostEnv(), 3.0)
    env.reset()
    for k in range(1, 4):
        _, r, *_, info = env.step(np.zeros(1))
        assert r == pytest.approx(2.0 - 3.0 * 0.1 * k) and info["reward_raw"] == 2.0
    env.set_lambda(0.0)
    assert env.step(np.zeros(1))[1] == 2.0


def test_learned_factory_reads_a_deploy_choice(tmp_path):
    from policies.learned import make_policy

    @dataclasses.dataclass(frozen=True)
    class Choice:  # the fields of deploy.config.ControllerChoice the factory reads
        name: str = "learned"
        policy: str | None = None
        classical: ControllerConf = dataclasses.field(default_factory=ControllerConf)
        params: dict = dataclasses.field(default_factory=dict)

    model = _zero_init_model()
    path = tmp_path / "m.zip"
    model.save(str(path))
    p = make_policy(Choice(policy=str(path), classical=ControllerConf(mode="manual")))
    assert p.core.conf.shield and p.core.ctl.conf.mode == "semi_autonomous" and p.name == "learned"
    assert make_policy(Choice(policy=str(path), params={"shield": False})).core.conf.shield is False
    assert make_policy(str(path), conf=SharedConf(), shield=False).name == "learned-noshield"
    with pytest.raises(ConfigError):
        make_policy(Choice(policy=str(path), params={"sheild": True}))
    with pytest.raises(ConfigError):
        make_policy(Choice(policy=str(tmp_path / "missing.zip")))
    with pytest.raises(ConfigError):
        make_policy(42)


def test_a_deploy_choice_without_a_model_runs_the_shipped_onnx_export(monkeypatch):
    from policies.learned import DEFAULT_ONNX, ENV_VAR, make_policy

    assert DEFAULT_ONNX.is_file(), f"the shipped ONNX export {DEFAULT_ONNX} is missing"
    monkeypatch.delenv(ENV_VAR, raising=False)

    @dataclasses.dataclass(frozen=True)
    class Choice:
        name: str = "learned"
        policy: str | None = None
        classical: ControllerConf = dataclasses.field(default_factory=ControllerConf)
        params: dict = dataclasses.field(default_factory=dict)

    p = make_policy(Choice())
    assert p.model.backend == "onnx" and p.model.path == DEFAULT_ONNX.resolve()


def test_only_residual_ppo_model_files_load(tmp_path):
    """Nothing on the chair's path loads another kind of model (a research safety filter was an .npz)."""

    from policies.residual import load_model

    other = tmp_path / "safety_filter.npz"
    np.savez(other, w=np.zeros(3))
    with pytest.raises(ConfigError, match=r"expected a stable-baselines3 \.zip or an \.onnx"):
        load_model(other)
