"""classic.arbitration.driven_ground and the arbiter's reverse rule: the chair backs up only over ground
it has stood on (the laser does not look behind), slowing to stop where that ground ends."""

from __future__ import annotations

import math

import pytest

from classic.arbitration.arbiter import arbitrate, reverse_speed_m_s
from classic.arbitration.conf import ArbiterConf
from classic.arbitration.driven_ground import DrivenGround, DrivenGroundConf
from classic.arbitration.footprint import footprint_boxes
from classic.controller import ClassicalController
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.perception.conf import CurbConf
from classic.perception.scanner import ScannerGeometry
from classic.types import Joystick, Pose2D

CONF = ArbiterConf()
BOX = footprint_boxes(CONF)[1][0]  # the wheels' and castors' box: x -0.25..0.68, |y| <= 0.35


def driven(path):
    g = DrivenGround(BOX)
    for x, y, th in path:
        g.update(Pose2D(x, y, th))
    return g


def straight(length_m, step_m=0.01):
    return [(k * step_m, 0.0, 0.0) for k in range(round(length_m / step_m) + 1)]


def test_the_room_behind_is_the_ground_driven_over():
    assert driven([(0.0, 0.0, 0.0)]).reverse_room_m(Pose2D(0, 0, 0), -0.3, 0.0) == 0.0  # nothing known behind
    for length in (0.3, 0.5, 0.8):
        g = driven(straight(length))
        room = g.reverse_room_m(Pose2D(length, 0.0, 0.0), -0.3, 0.0)
        assert room == pytest.approx(length, abs=0.051)  # back to where it started, no farther
    g = driven(straight(3.0))
    assert g.reverse_room_m(Pose2D(3.0, 0.0, 0.0), -0.3, 0.0) == pytest.approx(1.0)  # the horizon
    # a turn the chair never drove: backing on a tight arc leaves the straight strip at once
    assert g.reverse_room_m(Pose2D(3.0, 0.0, 0.0), -0.3, 0.6) < 0.5


def test_after_a_quarter_turn_on_the_spot_the_ground_behind_is_unknown():
    path = straight(2.0) + [(2.0, 0.0, k * math.pi / 40) for k in range(21)]  # then 90 deg left on the spot
    g = driven(path)
    room = g.reverse_room_m(Pose2D(2.0, 0.0, math.pi / 2), -0.3, 0.0)
    assert room <= 0.15  # backing now goes toward -y, where the chair has never been
    g.reset()
    assert len(g) == 0 and g.reverse_room_m(Pose2D(2.0, 0.0, 0.0), -0.3, 0.0) == 0.0


def test_poses_are_kept_by_spacing_and_dropped_beyond_the_length():
    g = DrivenGround(BOX, DrivenGroundConf(spacing_m=0.1, length_m=1.0))
    for x, y, th in straight(3.0):
        g.update(Pose2D(x, y, th))
    assert 10 <= len(g) <= 12  # one every 0.1 m over the last 1 m
    assert g.reverse_room_m(Pose2D(3.0, 0.0, 0.0), -0.3, 0.0) == pytest.approx(1.0, abs=0.06)
    with pytest.raises(ConfigError):
        DrivenGroundConf(step_m=0.0)
    with pytest.raises(ConfigError):
        DrivenGround((0.5, -0.25, 0.35))


def test_a_reverse_command_slows_to_stop_within_the_known_ground():
    geom, curb = ScannerGeometry(), CurbConf()
    back = Joystick(0.0, -1.0, 0.0)  # full reverse stick: -0.3 m/s after the cap
    d = arbitrate("manual", back, None, None, CONF, curb, geom, reverse_room=lambda v, w: 0.0)
    assert d.command.v_m_s == 0.0 and d.active == "obstacle"
    assert any("ground not driven over" in r for r in d.reasons)
    d = arbitrate("manual", back, None, None, CONF, curb, geom, reverse_room=lambda v, w: 0.1)
    assert d.command.v_m_s == pytest.approx(-reverse_speed_m_s(0.1, CONF)) and -0.3 < d.command.v_m_s < 0.0
    d = arbitrate("manual", back, None, None, CONF, curb, geom, reverse_room=lambda v, w: 1.0)
    assert d.command.v_m_s == pytest.approx(-CONF.v_reverse_max_m_s) and d.active == "joystick"
    thesis = arbitrate("manual", back, None, None, CONF, curb, geom)  # no room given: the 0.3 m/s cap alone
    assert thesis.command.v_m_s == pytest.approx(-CONF.v_reverse_max_m_s)
    # stopping from v within room: v t_l + v^2 / 2b = room - clearance
    v = reverse_speed_m_s(0.5, CONF)
    assert v * CONF.latency_s + v * v / (2 * CONF.decel_m_s2) == pytest.approx(0.5 - CONF.sweep_clearance_m)
    assert reverse_speed_m_s(0.03, CONF) == 0.0


def test_the_controller_keeps_its_trace_and_gives_the_room_to_the_arbiter():
    ctl = ClassicalController(ControllerConf())
    assert ctl.reverse_room is not None
    off = ClassicalController(ControllerConf(arbiter=ArbiterConf(reverse_on_driven_ground=False)))
    assert off.reverse_room is None
