"""The near-hole reward term: true wheel-to-hole distance (SidewalkEnv.hole_clearance_m) and its use.

Oracle: a hole wider than the chair lies across the straight path. With the chair facing it, its front
castors are the links nearest the hole's near rim, so moving the chair back by δ along its heading must
add exactly δ to the distance; far away the distance is capped at ``within_m``; over the hole it is 0.
"""

import pytest
from privileged import assert_one_for_one, assert_term_follows, opened, place, straight_scenario

from classic.errors import ConfigError
from wheelenv.env import SidewalkEnv
from wheelenv.shared_control import SharedRewardConf
from wheelenv.world.conf import HoleConf, WorldConf

HOLE_S_M, HOLE_LENGTH_M = 10.0, 0.6
HOLE = HoleConf(HOLE_S_M, length_m=HOLE_LENGTH_M, width_m=1.0)  # wider than the chair
SCENARIO = straight_scenario("hole-ahead", WorldConf(holes=(HOLE,)))


@pytest.fixture(scope="module")
def env():
    yield from opened(SCENARIO)


def test_distance_grows_one_for_one_as_the_chair_backs_away(env):
    near = assert_one_for_one(env, SidewalkEnv.hole_clearance_m, 9.0)  # the front castors face the rim
    reach = max(ox for (ox, _, _), _ in env._link_offsets)  # the front links' offset ahead of the axle
    assert near == pytest.approx(HOLE_S_M - HOLE_LENGTH_M / 2 - 9.0 - reach, abs=0.02)


def test_distance_is_capped_far_away_and_zero_over_the_hole(env):
    place(env, 3.0)
    assert env.hole_clearance_m(0.3) == 0.3
    place(env, HOLE_S_M)  # the axle over the hole's middle: the drive wheels are over it
    assert env.hole_clearance_m(1.0) == 0.0


def test_a_world_without_holes_is_always_clear():
    e = SidewalkEnv(straight_scenario("flat"), "cooperative")
    e.reset(seed=0)
    assert e.hole_clearance_m(0.3) == 0.3
    e.close()


def test_near_hole_term_follows_the_distance():
    assert_term_follows(SCENARIO, "near_hole", "w_near_hole", "near_hole_m", SidewalkEnv.hole_clearance_m)


def test_near_hole_is_off_by_default_and_validated():
    assert SharedRewardConf().w_near_hole == 0.0
    with pytest.raises(ConfigError, match="near_hole_m"):
        SharedRewardConf(near_hole_m=0.0)
