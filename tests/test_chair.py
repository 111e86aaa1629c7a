"""The pybullet chair: limits, acceleration, slip, curb falls, determinism, client isolation."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from classic.config import from_mapping
from classic.errors import ConfigError
from wheelenv.chair import Chair, ChairConf
from wheelenv.world.builder import World
from wheelenv.world.conf import SidewalkConf, WorldConf
from wheelenv.world.events import detect_fall
from wheelenv.world.layout import Layout
from wheelenv.world.physics import PhysicsConf, new_client, step_control

PC = PhysicsConf()
STRAIGHT = np.array([[0.0, 0.0], [0.0, 60.0]])  # sidewalk centreline heading north; right edge at x = +w/2


def _world(conf: ChairConf | None = None, sidewalk: SidewalkConf | None = None):
    cid = new_client(PC)
    layout = Layout(STRAIGHT, WorldConf(sidewalk=sidewalk or SidewalkConf()))
    World(cid, layout, visuals=False)
    return cid, layout, Chair(cid, conf)


@pytest.fixture
def sim():
    cid, layout, chair = _world()
    yield cid, layout, chair
    p.disconnect(cid)


def _drive(cid, chair, v, w, steps):
    for _ in range(steps):
        chair.command(v, w)
        step_control(cid, PC)


def _unwrap_yaw(cid, chair, v, w, steps):
    """Drive and return (true yaw change, encoder yaw change, true distance, encoder distance)."""
    a0, th, yaw = chair.wheel_angles_rad(), chair.pose().theta_rad, 0.0
    x0 = chair.pose().as_array()[:2]
    path = 0.0
    for _ in range(steps):
        chair.command(v, w)
        step_control(cid, PC)
        pose = chair.pose()
        yaw += math.remainder(pose.theta_rad - th, 2 * math.pi)
        th = pose.theta_rad
        xy = pose.as_array()[:2]
        path += float(np.linalg.norm(xy - x0))
        x0 = xy
    a1 = chair.wheel_angles_rad()
    r, b = chair.wheel_radius_m, chair.track_m
    enc_yaw = ((a1[1] - a0[1]) - (a1[0] - a0[0])) * r / b
    enc_dist = 0.5 * ((a1[1] - a0[1]) + (a1[0] - a0[0])) * r
    return yaw, enc_yaw, path, enc_dist


def test_geometry_and_mass_match_the_urdf_and_conf():
    cid, _, chair = _world(ChairConf(mass_kg=150.0))
    try:
        assert chair.wheel_radius_m == pytest.approx(0.17)
        assert chair.track_m == pytest.approx(0.55)
        assert chair.total_mass_kg == pytest.approx(150.0)
    finally:
        p.disconnect(cid)


def test_conf_rejects_bad_values_and_unknown_keys():
    with pytest.raises(ConfigError):
        ChairConf(max_speed_m_s=-1.0)
    with pytest.raises(ConfigError, match="top_speed"):
        from_mapping(ChairConf, {"top_speed": 2.0})
    assert from_mapping(ChairConf, {"max_speed_m_s": 1}).max_speed_m_s == 1.0


def test_reset_places_the_chair_level_at_the_pose(sim):
    cid, layout, chair = sim
    chair.reset(0.1, 5.0, 1.2, layout.curb_top_z_m)
    _drive(cid, chair, 0.0, 0.0, 5)
    pose = chair.pose()
    assert (pose.x_m, pose.y_m, pose.theta_rad) == pytest.approx((0.1, 5.0, 1.2), abs=2e-3)
    z = chair.pose3d()[0][2]
    assert z == pytest.approx(layout.curb_top_z_m + chair.wheel_radius_m, abs=3e-3)
    assert chair.tilt_rad() < 2e-3
    assert chair.velocity() == pytest.approx((0.0, 0.0), abs=1e-2)


def test_speed_above_the_limit_is_clipped(sim):
    cid, layout, chair = sim
    chair.reset(0.0, 1.0, math.pi / 2, layout.curb_top_z_m)
    _drive(cid, chair, 5.0, 0.0, 30)
    assert chair.commanded[0] == pytest.approx(chair.conf.max_speed_m_s)
    v = chair.velocity()[0]
    assert v == pytest.approx(chair.conf.max_speed_m_s, rel=0.02)
    assert chair.command(1.0, 9.0)[1] <= chair.conf.max_omega_rad_s


def test_acceleration_follows_the_ramp(sim):
    cid, layout, chair = sim
    chair.reset(0.0, 1.0, math.pi / 2, layout.curb_top_z_m)
    a, dt = chair.conf.max_accel_m_s2, PC.control_dt_s
    for k in range(1, 21):
        chair.command(1.7, 0.0)
        step_control(cid, PC)
        expected = min(a * k * dt, 1.7)  # the motor controller's ramp
        assert chair.commanded[0] == pytest.approx(expected)
        assert chair.velocity()[0] <= expected + 0.02
        assert chair.velocity()[0] >= expected - 0.1


def test_low_torque_limits_acceleration_physically():
    """With 3 N m per wheel, a <= 2 tau / (r m): the ramp asks for more than the motors can give."""
    conf = ChairConf(wheel_torque_nm=3.0)
    cid, layout, chair = _world(conf)
    try:
        chair.reset(0.0, 1.0, math.pi / 2, layout.curb_top_z_m)
        _drive(cid, chair, 1.0, 0.0, 20)
        bound = 2 * conf.wheel_torque_nm / (chair.wheel_radius_m * conf.mass_kg) * 2.0
        v = chair.velocity()[0]
        assert 0.3 * bound < v <= bound
        assert chair.commanded[0] == pytest.approx(1.0)
    finally:
        p.disconnect(cid)


def test_straight_command_drives_straight_and_fast_turn_slips(sim):
    cid, layout, chair = sim
    chair.reset(0.0, 1.0, math.pi / 2, layout.curb_top_z_m)
    yaw, enc_yaw, dist, enc_dist = _unwrap_yaw(cid, chair, 1.2, 0.0, 80)
    assert dist > 8.0
    assert abs(yaw) < 0.02
    assert abs(chair.pose().x_m) < 0.1
    assert enc_dist == pytest.approx(dist, rel=0.01)
    # a fast turn at speed: the castors and tyres scrub sideways, the encoders over-read the yaw
    chair.reset(0.0, 20.0, math.pi / 2, layout.curb_top_z_m)
    _drive(cid, chair, 1.2, 0.0, 15)
    yaw, enc_yaw, _, _ = _unwrap_yaw(cid, chair, 1.2, 1.5, 30)
    assert yaw > 1.0
    assert enc_yaw > 1.05 * yaw


def test_driving_at_the_curb_falls_and_along_it_does_not(sim):
    cid, layout, chair = sim
    chair.reset(0.0, 10.0, 0.0, layout.curb_top_z_m)  # facing east, the right curb 0.75 m ahead
    events = []
    for _ in range(30):
        chair.command(0.8, 0.0)
        step_control(cid, PC)
        events = detect_fall(chair, layout)
        if events:
            break
    assert events and {e.kind for e in events} == {"curb"}
    assert all(e.link.endswith("castor") for e in events)  # the front castors go first
    assert all(0.04 < e.depth_m < layout.curb_top_z_m + 0.02 for e in events)
    assert chair.pose().x_m < 0.75  # the drive axle is still on the sidewalk
    # along the curb, right wheel 0.25 m from the edge: no fall over 12 m
    chair.reset(0.75 - 0.275 - 0.25, 20.0, math.pi / 2, layout.curb_top_z_m)
    for _ in range(100):
        chair.command(1.2, 0.0)
        step_control(cid, PC)
        assert detect_fall(chair, layout) == []
    assert chair.pose().y_m > 30.5  # 12 m less the 0.6 m lost to the 1.2 s ramp


def test_laser_pose_matches_the_body_transform(sim):
    cid, layout, chair = sim
    chair.reset(0.0, 5.0, 0.7, layout.curb_top_z_m)
    _drive(cid, chair, 0.0, 0.0, 3)
    pose = chair.pose()
    mount = chair.laser_pose(0.9, 0.4)
    want = [
        pose.x_m + 0.4 * math.cos(pose.theta_rad),
        pose.y_m + 0.4 * math.sin(pose.theta_rad),
        layout.curb_top_z_m + 0.9,
    ]
    assert mount.xyz_m == pytest.approx(want, abs=3e-3)
    assert mount.yaw_rad == pytest.approx(pose.theta_rad)
    assert abs(mount.pitch_rad) < 2e-3 and abs(mount.roll_rad) < 2e-3


def _trajectory(cid, chair, layout, seed):
    rng = np.random.default_rng(seed)
    chair.reset(0.0, 2.0, math.pi / 2, layout.curb_top_z_m)
    out = []
    for _ in range(40):
        chair.command(float(rng.uniform(0, 1.5)), float(rng.uniform(-1, 1)))
        step_control(cid, PC)
        out.append([*chair.pose().as_array(), *chair.wheel_angles_rad()])
    return np.array(out)


def test_same_inputs_same_trajectory_bit_for_bit_in_two_clients():
    a = _world()
    b = _world()
    try:
        ta = _trajectory(a[0], a[2], a[1], 7)
        tb = _trajectory(b[0], b[2], b[1], 7)
        assert np.array_equal(ta, tb)
        assert not np.array_equal(ta, _trajectory(b[0], b[2], b[1], 8))
    finally:
        p.disconnect(a[0])
        p.disconnect(b[0])


def test_two_clients_do_not_interfere():
    alone = _world()
    ref = _trajectory(alone[0], alone[2], alone[1], 3)
    p.disconnect(alone[0])
    a, b = _world(), _world()
    try:
        rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(99)
        for chair, layout in ((a[2], a[1]), (b[2], b[1])):
            chair.reset(0.0, 2.0, math.pi / 2, layout.curb_top_z_m)
        rows = []
        for _ in range(40):  # interleave: b drives something else between a's steps
            a[2].command(float(rng_a.uniform(0, 1.5)), float(rng_a.uniform(-1, 1)))
            b[2].command(float(rng_b.uniform(0, 1.5)), float(rng_b.uniform(-1, 1)))
            step_control(b[0], PC)
            step_control(a[0], PC)
            rows.append([*a[2].pose().as_array(), *a[2].wheel_angles_rad()])
        assert np.array_equal(np.array(rows), ref)
    finally:
        p.disconnect(a[0])
        p.disconnect(b[0])
