"""A turn on the spot beside a curb, in pybullet with the classical stack (semi-autonomous).

The near-obstacle reflex leaves a turn on the spot toward a drop's lower side to the swept guard once
the scan line has passed over the ground the turn sweeps (``arbitrate(..., beside_seen)``, cooperative
city seed 4047); before that the drop memory does not know the edge beside the chair, and a turn on
the spot toward a street of unknown side is refused. Oracle: the simulator's true fall events. The
chair drives along the right curb (its side about 0.1 m from the edge), then the stick asks a full
turn on the spot: away from the curb it turns; toward it the castors stay on the sidewalk.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from privileged import straight_scenario

from classic.types import Joystick
from wheelenv.env import SidewalkEnv
from wheelenv.last_line import controller_estimate
from wheelenv.shared_control import make_policy
from wheelenv.world.conf import SidewalkConf, WorldConf

WIDTH_M, GAP_M, HALF_WIDTH_M = 1.6, 0.1, 0.36


@pytest.fixture(scope="module")
def env():
    world = WorldConf(sidewalk=SidewalkConf(width_m=WIDTH_M, curb_drop_m=0.12, right_edge="drop", left_edge="drop"))
    e = SidewalkEnv(straight_scenario("right-curb", world), "cooperative")
    yield e
    e.close()


def run(env, turn: float, drive_ticks: int) -> tuple[float, set]:
    """(heading change rad, events) of ``drive_ticks`` along
    the curb at half stick, then 8 s of a turn on the spot at ``turn`` (stick units, + left)."""
    env.reset(seed=0)
    lateral = -(0.5 * WIDTH_M - HALF_WIDTH_M - GAP_M)
    x, y, heading = env.layout.point_at(2.0, lateral)
    env.chair.reset(float(x), float(y), heading, float(env.layout.surface_z(x, y)))
    pose = env._read_state()
    policy = make_policy("classical", env)
    policy.reset(env.route, pose, env.t_s)
    events, start_heading = set(), pose.theta_rad
    for k in range(drive_ticks + 80):
        stick = (0.5, 0.0) if k < drive_ticks else (0.0, turn)
        frame = dataclasses.replace(env.frame, joystick=Joystick(env.frame.t_s, *stick))
        _obs, _r, terminated, truncated, info = env.step_command(policy.step(frame), controller_estimate(policy))
        events.update(info["events"])
        if k == drive_ticks - 1:
            start_heading = env._read_state().theta_rad
        if terminated or truncated:
            break
    turned = math.remainder(env._read_state().theta_rad - start_heading, math.tau)
    return turned, events


SHORT, LONG = 30, 90
"""3 s at half stick (1.3 m: the ground beside the chair not yet under the scan line) and 9 s (4 m)."""


def test_a_turn_on_the_spot_away_from_the_curb_is_not_undone(env):
    turned, events = run(env, +1.0, LONG)
    assert not any(e.startswith("fall") for e in events), events
    assert turned > math.radians(60.0)


def test_a_turn_on_the_spot_toward_the_curb_keeps_the_castors_on_the_sidewalk(env):
    # after 4 m along the curb the margins and the swept guard keep the castors on the sidewalk
    _turned, events = run(env, -1.0, LONG)
    assert not any(e.startswith(("fall", "collision")) for e in events), events


def test_just_after_a_start_beside_the_curb_a_turn_toward_it_keeps_the_castors_on_the_sidewalk(env):
    # the ground beside the chair has never been under the scan line (2.2 m ahead): the drop memory does
    # not know the edge there. Turning on the spot to face the street (a frontal drop of unknown side,
    # margins not violated) swung the castors over it, until such a turn was refused before the scan
    # line has passed over the ground it sweeps (arbitrate's beside_seen)
    _turned, events = run(env, -1.0, SHORT)
    assert not any(e.startswith(("fall", "collision")) for e in events), events
