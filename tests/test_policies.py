"""policies: the blend/residual contract (formula, bounds, clip), the shield at a drop, the observation
vector against independent oracles, and each baseline on a short pybullet episode."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from classic.config import from_mapping
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.navigation.route import Route
from classic.perception.scanner import ScannerGeometry
from classic.types import Command, Frame, Joystick, LaserScan, Odometry, Pose2D
from policies.blend import BlendPolicy
from policies.classical import ClassicalPolicy
from policies.contract import (
    OBS_NAMES,
    OBS_SIZE,
    Blend,
    ContractConf,
    SharedAutonomy,
    SharedConf,
    blend_command,
    decode_action,
    encode_action,
    user_command,
)
from policies.manual import ManualPolicy

CONF = ContractConf()
GEOM = ScannerGeometry()


def test_action_decoding_and_its_inverse():
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1.0, 1.0, (200, 3)):
        b = decode_action(a, CONF)
        assert b.alpha == pytest.approx((a[0] + 1) / 2) and 0.0 <= b.alpha <= 1.0
        assert b.dv_m_s == pytest.approx(a[1] * 0.3) and b.domega_rad_s == pytest.approx(a[2] * 0.5)
        assert np.allclose(encode_action(*b, CONF), a, atol=1e-6)
    assert decode_action([5.0, -9.0, 2.0], CONF) == Blend(1.0, -0.3, 0.5)  # outside: clipped
    for bad in ([0.0, 0.0], [np.nan, 0.0, 0.0]):
        with pytest.raises(ConfigError):
            decode_action(bad, CONF)
    with pytest.raises(ConfigError):
        encode_action(1.2, 0.0, 0.0, CONF)


def test_alpha_zero_is_the_user_alpha_one_the_autonomy_residual_bounded_and_clipped():
    rng = np.random.default_rng(1)
    for _ in range(300):
        u = Command(*rng.uniform((-0.3, -1.0), (1.0, 1.0)))  # inside the chair's limits less the residual
        a = Command(*rng.uniform((-0.3, -1.0), (1.0, 1.0)))
        at0 = blend_command(decode_action([-1.0, 0.0, 0.0], CONF), u, a, CONF)
        at1 = blend_command(decode_action([1.0, 0.0, 0.0], CONF), u, a, CONF)
        assert (at0.v_m_s, at0.omega_rad_s) == (u.v_m_s, u.omega_rad_s)  # exactly
        assert (at1.v_m_s, at1.omega_rad_s) == (a.v_m_s, a.omega_rad_s)
        act = rng.uniform(-1.0, 1.0, 3)
        b = decode_action(act, CONF)
        out = blend_command(b, u, a, CONF)
        mix = ((1 - b.alpha) * u.v_m_s + b.alpha * a.v_m_s, (1 - b.alpha) * u.omega_rad_s + b.alpha * a.omega_rad_s)
        # inputs inside the limits less the residual bound: no clip, the residual alone moves the command
        assert abs(out.v_m_s - mix[0]) <= CONF.dv_max_m_s + 1e-12
        assert abs(out.omega_rad_s - mix[1]) <= CONF.domega_max_rad_s + 1e-12
        assert out.v_m_s == pytest.approx(mix[0] + b.dv_m_s)
        assert out.omega_rad_s == pytest.approx(mix[1] + b.domega_rad_s)
    big = Command(1.6, 1.4)
    out = blend_command(Blend(0.0, 0.3, 0.5), big, big, CONF)
    assert (out.v_m_s, out.omega_rad_s) == (CONF.v_max_m_s, CONF.omega_max_rad_s)
    back = blend_command(Blend(1.0, -0.3, -0.5), Command(0, 0), Command(-0.5, -1.4), CONF)
    assert (back.v_m_s, back.omega_rad_s) == (-CONF.v_reverse_max_m_s, -CONF.omega_max_rad_s)


def test_user_command_scales_the_stick_with_a_deadband():
    assert user_command(Joystick(0.0, 1.0, -0.5), CONF) == Command(1.0, -0.5, "user")
    assert user_command(Joystick(0.0, 0.03, 0.02), CONF) == Command(0.0, 0.0, "user")
    assert user_command(Joystick(0.0, math.nan, 0.2), CONF) == Command(0.0, 0.0, "user")
    assert user_command(Joystick(0.0, 3.0, 0.0), ContractConf(v_full_m_s=0.8)).v_m_s == pytest.approx(0.8)


# -------------------------------------------------------------------------- a kinematic drop test
LINE = Route.from_local(np.array([[0.0, 0.0], [0.0, 30.0]]), 45.5, -73.6, "line")
HOLE = (6.0, 9.0, 0.1, 0.5, 0.10)  # world y from .. to, x from .. to (m), depth (m): right of the path


def _scan(t, x, y):
    """Ranges of the tilted laser for a chair at (x, y) heading +y over flat ground with HOLE ahead."""
    ang = GEOM.angles_rad
    flat = GEOM.expected_range_flat(ang)
    pts = GEOM.points_body(ang, flat)  # body: x forward (= world +y), y left (= world -x)
    wy, wx = y + pts[:, 0], x - pts[:, 1]
    y0, y1, x0, x1, depth = HOLE
    inside = (wy >= y0) & (wy <= y1) & (wx >= x0) & (wx <= x1)
    r = np.where(inside, GEOM.expected_range_flat(ang, depth), flat)
    return LaserScan(t, ang, np.minimum(r, GEOM.max_range_m), GEOM.max_range_m)


def _drive_at_the_hole(shield: bool) -> tuple[float, list[str]]:
    core = SharedAutonomy(SharedConf(controller=ControllerConf(mode="semi_autonomous", path="route"), shield=shield))
    x, y, v = 0.0, 1.0, 0.0
    core.reset(LINE, Pose2D(x, y, math.pi / 2), 0.0)
    sources = []
    for k in range(1, 300):  # 30 s of full stick
        t = round(0.1 * k, 9)
        frame = Frame(t, Odometry(t, v, 0.0, 0.1), Joystick(t, 1.0, 0.0), None, _scan(t, x, y))
        core.observe(frame)
        cmd = core.command([-1.0, 0.0, 0.0])  # α = 0: the user drives, full stick ahead
        sources.append(cmd.source)
        v = cmd.v_m_s
        y += v * 0.1
        if y + 0.85 > HOLE[0] + 0.5:  # the chair's front is well over the edge
            break
    return y, sources


def test_shield_stops_the_user_before_a_drop_and_is_off_when_disabled():
    """A user holding full stick at a hole for 30 s: the shield stops the chair 1.0 m (axle) short of its
    edge and keeps it there (a remembered hole expires by travel, never by time while standing)."""
    y_on, src_on = _drive_at_the_hole(True)
    y_off, src_off = _drive_at_the_hole(False)
    assert y_on + 0.85 <= HOLE[0]  # stopped with the chair's front (0.85 m ahead of the axle) short of it
    assert src_on[-1] == "obstacle" and src_on[0] == "blend"
    assert y_off + 0.85 > HOLE[0] and set(src_off) == {"blend"}


def test_observation_matches_independent_oracles():
    ctl_conf = ControllerConf(mode="semi_autonomous", path="route")
    core = SharedAutonomy(SharedConf(controller=ctl_conf))
    core.reset(LINE, Pose2D(0.3, 1.0, math.pi / 2 - 0.2), 0.0)
    frame = Frame(0.1, Odometry(0.1, 0.4, 0.1, 0.1), Joystick(0.1, 0.6, -0.25), None, _scan(0.1, 0.3, 1.0))
    obs = core.observe(frame)
    assert obs.shape == (OBS_SIZE,) and obs.dtype == np.float32 and len(set(OBS_NAMES)) == OBS_SIZE
    o = dict(zip(OBS_NAMES, obs.tolist(), strict=True))
    pose = core.ctl.pose
    line = LineString(core.ctl.navigation.nav.points)
    assert abs(o["cross_track"]) * 2.0 == pytest.approx(line.distance(Point(pose.x_m, pose.y_m)), abs=1e-5)
    assert o["cross_track"] < 0  # right of a path heading north (+ left)
    assert o["heading_error"] * math.pi == pytest.approx(pose.theta_rad - math.pi / 2, abs=1e-5)
    assert (o["stick_forward"], o["stick_turn"]) == pytest.approx((0.6, -0.25))
    auto = core.ctl.autonomy_command
    assert (o["autonomy_v"], o["autonomy_omega"]) == pytest.approx((auto.v_m_s, auto.omega_rad_s), abs=1e-6)
    assert o["odom_v"] == pytest.approx(0.4 / 1.7, abs=1e-6)
    assert o["gps_age"] == 1.0 and o["prev_alpha"] == 0.0
    sig = np.sqrt(np.diag(core.ctl.estimate.cov))  # path along +y: across = x, along = y
    assert (o["sigma_cross"], o["sigma_along"]) == pytest.approx((sig[0] / 2, sig[1] / 2), abs=1e-6)
    assert obs.min() >= -1.0 and obs.max() <= 1.0
    core.command([0.5, -0.2, 0.4])
    obs2 = core.observe(frame)
    assert obs2[OBS_NAMES.index("prev_alpha") :][:3] == pytest.approx([0.5, -0.2, 0.4])


# -------------------------------------------------------------------------- baselines in pybullet
@pytest.fixture(scope="module")
def line_env():
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv("thesis-line", "tremor")
    yield env
    env.close()


def _run(env, policy, steps, seed=3):
    env.reset(seed=seed)
    policy.reset(env.route, env.start_pose, env.t_s)
    rows = []
    ctl = getattr(policy, "ctl", None) or getattr(getattr(policy, "core", None), "ctl", None)
    for _ in range(steps):
        frame = env.frame
        cmd = policy.step(frame)
        rows.append((frame, cmd, policy.step_info(), ctl.autonomy_command if ctl else None))
        env.step_command(cmd)
    return rows


def test_manual_passes_the_stick_through(line_env):
    for frame, cmd, info, _ in _run(line_env, ManualPolicy(1.0, 1.0), 40):
        assert (cmd.v_m_s, cmd.omega_rad_s) == (frame.joystick.forward, frame.joystick.turn)
        assert info == {"alpha": 0.0, "shield": False, "active": "joystick"}


def test_classical_stick_overrides_the_navigator_otherwise(line_env):
    from wheelenv.shared_control import controller_conf_for

    policy = ClassicalPolicy(controller_conf_for(line_env))
    rows = _run(line_env, policy, 60)
    seen = set()
    for frame, cmd, info, auto in rows:
        if info["shield"]:
            continue
        j = frame.joystick
        if not j.is_neutral(0.05):
            assert (cmd.v_m_s, cmd.omega_rad_s) == pytest.approx((min(j.forward, 1.0), j.turn))
            assert info["active"] == "joystick" and info["alpha"] == 0.0
        else:
            assert info["active"] == "navigator" and info["alpha"] == 1.0
            assert (cmd.v_m_s, cmd.omega_rad_s) == pytest.approx((auto.v_m_s, auto.omega_rad_s))
        seen.add(info["active"])
    assert "joystick" in seen


def test_blend_is_half_user_half_autonomy_until_the_shield_acts(line_env):
    from wheelenv.shared_control import make_policy

    policy = make_policy("blend", line_env)
    rows = _run(line_env, policy, 60)
    free = 0
    for frame, cmd, info, a in rows:
        assert info["alpha"] == 0.5
        if info["shield"]:
            continue
        free += 1
        u = user_command(frame.joystick, CONF)
        # the shield's hard limits (classic.arbitration.arbiter: 1.0 m/s, 1.0 rad/s) clip the blend
        assert cmd.v_m_s == pytest.approx(min(0.5 * u.v_m_s + 0.5 * a.v_m_s, 1.0))
        assert cmd.omega_rad_s == pytest.approx(np.clip(0.5 * u.omega_rad_s + 0.5 * a.omega_rad_s, -1, 1))
    assert free > 40


def test_blend_confidence_weight():
    policy = BlendPolicy(0.8, "confidence", c_low=0.3, c_high=0.9)
    obs = np.zeros(OBS_SIZE, np.float32)
    obs[:4] = [0.8, 0.0, 0.8, 0.0]  # agree: full weight
    assert policy.weight(obs) == pytest.approx(0.8)
    obs[:4] = [0.8, 0.0, -0.8, 0.0]  # opposed: none
    assert policy.weight(obs) == 0.0
    obs[:4] = [0.0, 0.0, 0.8, 0.0]  # released stick: none
    assert policy.weight(obs) == 0.0
    obs[:4] = [0.6, 0.0, 1.0, 0.0]  # c = 1 - 0.4 / 1.6 = 0.75 -> ramp 0.75
    assert policy.weight(obs) == pytest.approx(0.8 * (0.75 - 0.3) / 0.6)
    assert BlendPolicy(0.5).act(obs).tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ConfigError):
        BlendPolicy(1.5)
    with pytest.raises(ConfigError):
        from_mapping(ContractConf, {"dv_max": 0.1})


def test_imitation_baselines_run_shield_off_with_their_bounds(line_env):
    from wheelenv.shared_control import make_policy

    bounds = {"imitate-noshield": (0.3, 0.5)}
    for name, (dv, dw) in bounds.items():
        policy = make_policy(name, line_env)
        c = policy.core.conf
        assert policy.name == name and not c.shield
        assert (c.contract.dv_max_m_s, c.contract.domega_max_rad_s) == (dv, dw)
        for _frame, cmd, info, _auto in _run(line_env, policy, 30):
            assert not info["shield"] and abs(cmd.v_m_s) <= c.contract.v_max_m_s
