"""wheelenv/SharedControl-v0: checkers, bit-for-bit seeding, the adapters reproduce the policies run in
Sidewalk-v0 exactly, reward-term bookkeeping, pickling."""

from __future__ import annotations

import pickle

import gymnasium
import numpy as np
import pytest
from same import same

import wheelenv  # noqa: F401  (registers the envs)
from policies.contract import OBS_SIZE
from wheelenv.env import SidewalkEnv
from wheelenv.reward import TERMS
from wheelenv.shared_control import SHARED_TERMS, SharedControlEnv, SharedRewardConf, make_policy


def _rollout(env, seed, steps, action_seed=5):
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        step = env.step(rng.uniform(-1.0, 1.0, 3).astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            break
    return out


@pytest.fixture(scope="module")
def city():
    env = SharedControlEnv("city", "train")
    yield env
    env.close()


def test_gymnasium_and_sb3_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gymnasium.make("wheelenv/SharedControl-v0", scenario="thesis-corridor")
    assert env.observation_space.shape == (OBS_SIZE,) and env.action_space.shape == (3,)
    check_env(env.unwrapped)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_same_seed_same_episode_bit_for_bit(city):
    ref = _rollout(city, seed=7, steps=40)
    _rollout(city, seed=8, steps=15)
    again = _rollout(city, seed=7, steps=40)
    assert same(ref, again) and len(ref) > 10
    other = _rollout(city, seed=9, steps=5)
    assert not same(ref[:6], other[:6])
    for obs, *_ in ref:
        assert city.observation_space.contains(obs)


@pytest.mark.parametrize("name", ["classical", "blend"])
def test_adapter_in_shared_control_reproduces_the_policy_in_sidewalk(name):
    """The classical adapter (α = 0 with the stick deflected, else 1, shield on) is the classical
    arbitration itself; the blend adapter is BlendPolicy: same trajectory, bit for bit."""
    steps, seed = 120, 1
    base = SidewalkEnv("thesis-square", "dropout")
    shared = SharedControlEnv("thesis-square", "dropout")
    try:
        policy = make_policy(name, base)
        base.reset(seed=seed)
        policy.reset(base.route, base.start_pose, base.t_s)
        ref = []
        for _ in range(steps):
            info = base.step_command(policy.step(base.frame))[-1]
            ref.append((info["x_m"], info["y_m"], info["command_v_m_s"], info["command_omega_rad_s"]))
        adapter = make_policy(name, shared.base)
        obs, _ = shared.reset(seed=seed)
        got, alphas = [], set()
        for _ in range(steps):
            obs, _r, _te, _tr, info = shared.step(adapter.act(obs))
            got.append((info["x_m"], info["y_m"], info["command_v_m_s"], info["command_omega_rad_s"]))
            alphas.add(info["alpha"])
        assert got == ref
        assert alphas == ({0.0, 1.0} if name == "classical" else {0.5})
    finally:
        base.close()
        shared.close()


def test_reward_is_the_sum_of_named_terms_and_shared_terms_follow_their_formulas():
    conf = {"reward": {"w_stick": 0.1, "w_override": 0.2, "w_residual": 0.3, "w_intervention": 0.4}}
    env = SharedControlEnv("thesis-line", "cooperative", conf=conf)
    try:
        assert env.conf.reward == SharedRewardConf(0.1, 0.2, 0.3, 0.4)
        env.reset(seed=1)
        rng = np.random.default_rng(3)
        for _ in range(30):
            stick = env.core.frame.joystick
            a = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
            _obs, r, _te, _tr, info = env.step(a)
            terms = info["reward_terms"]
            assert set(terms) == set(TERMS) | set(SHARED_TERMS)
            assert r == pytest.approx(sum(terms.values()))
            alpha, dv, dw = (a[0] + 1) / 2, a[1] * 0.3, a[2] * 0.5
            assert info["alpha"] == pytest.approx(alpha) and info["residual"] == pytest.approx((dv, dw))
            on = not stick.is_neutral(0.05)
            assert terms["override"] == pytest.approx(-0.2 * alpha if on else 0.0)
            assert terms["residual"] == pytest.approx(-0.3 * ((dv / 0.3) ** 2 + (dw / 0.5) ** 2))
            assert terms["intervention"] == (-0.4 if info["shield_active"] else 0.0)
            ev, ew = info["command_v_m_s"], info["command_omega_rad_s"]
            uv, uw = info["user_v_m_s"], info["user_omega_rad_s"]
            assert terms["stick"] == pytest.approx(-0.1 * ((ev - uv) ** 2 + (ew - uw) ** 2))
            assert info["cost"] >= 0.0
    finally:
        env.close()


def test_pickle_and_shield_flag():
    env = SharedControlEnv("thesis-corridor", shield=False)
    try:
        clone = pickle.loads(pickle.dumps(env))
        assert clone.conf == env.conf and clone.conf.shared.shield is False
        a, b = _rollout(env, 3, 10), _rollout(clone, 3, 10)
        assert same(a, b)
        assert not any(step[-1]["shield_active"] for step in a)
        clone.close()
    finally:
        env.close()


def _hole_scan(t, y):
    """The tilted laser of a chair at (0, y) heading +y over flat ground with a hole at world y 6.0-6.6 m,
    x -0.3-0.3 m, 0.10 m deep (as tests/test_controller.py's hole_scan)."""
    from classic.perception.scanner import ScannerGeometry
    from classic.types import LaserScan

    geom = ScannerGeometry()
    ang = geom.angles_rad
    flat = geom.expected_range_flat(ang)
    pts = geom.points_body(ang, flat)
    wy, wx = y + pts[:, 0], -pts[:, 1]
    inside = (wy >= 6.0) & (wy <= 6.6) & (np.abs(wx) <= 0.3)
    r = np.where(inside, geom.expected_range_flat(ang, 0.10), flat)
    return LaserScan(t, ang, np.minimum(r, geom.max_range_m), geom.max_range_m)


def test_shield_holds_the_user_at_a_remembered_hole_for_30_s(monkeypatch):
    """Issue 5 through the contract: a user at α = 0 holding full stick toward a 0.6 m hole that has
    passed under the scan line; the shield (the perception stage's drop_hazards, once per tick: the
    controller's, which the contract reuses) stops the
    chair's front short of the edge and still holds it 30 s later."""
    import math

    from classic.controller_conf import ControllerConf
    from classic.navigation.route import Route
    from classic.perception.stage import Perception
    from classic.types import Frame, Joystick, Odometry, Pose2D
    from policies.contract import SharedAutonomy, SharedConf

    calls = []
    public = Perception.drop_hazards
    monkeypatch.setattr(Perception, "drop_hazards", lambda self, *a, **kw: calls.append(1) or public(self, *a, **kw))
    line = Route.from_local(np.array([[0.0, 0.0], [0.0, 30.0]]), 45.5, -73.6, "line")
    core = SharedAutonomy(SharedConf(controller=ControllerConf(mode="semi_autonomous", path="route")))
    y, v = 1.0, 0.0
    core.reset(line, Pose2D(0.0, y, math.pi / 2), 0.0)
    rows = []
    for k in range(1, 451):  # 45 s
        t = round(0.1 * k, 9)
        core.observe(Frame(t, Odometry(t, v, 0.0, 0.1), Joystick(t, 1.0, 0.0), None, _hole_scan(t, y)))
        cmd = core.command([-1.0, 0.0, 0.0])  # α = 0: the user drives
        v = cmd.v_m_s
        y += v * 0.1
        rows.append((t, y, v, cmd.source))
    assert len(calls) == len(rows)  # the controller's own step() alone: the contract reuses its drops
    assert max(r[1] for r in rows) + 0.85 <= 6.0  # the chair's front never reaches the hole
    late = [r for r in rows if r[0] >= 15.0]
    assert late[0][1] > 4.9 and all(r[2] < 1e-3 and r[3] == "obstacle" for r in late)
