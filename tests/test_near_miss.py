"""The near-miss reward term: true chair-obstacle clearance (SidewalkEnv.obstacle_clearance_m) and its use.

Oracle: with the chair facing a box's flat face, moving the chair back by δ along its heading must add
exactly δ to the clearance (the nearest points stay on the same two faces); beyond ``within_m`` the
clearance is capped; overlapping gives 0.
"""

import pytest
from privileged import assert_one_for_one, assert_term_follows, opened, place, straight_scenario

from classic.errors import ConfigError
from train.callbacks import selection_score
from wheelenv.env import SidewalkEnv
from wheelenv.shared_control import SharedRewardConf
from wheelenv.world.conf import ObstacleConf, WorldConf

BOX_S_M = 10.0
SCENARIO = straight_scenario("box-ahead", WorldConf(obstacles=(ObstacleConf("box", BOX_S_M, 0.0),)))


@pytest.fixture(scope="module")
def env():
    yield from opened(SCENARIO)


def test_clearance_grows_one_for_one_as_the_chair_backs_away(env):
    assert_one_for_one(env, SidewalkEnv.obstacle_clearance_m, 8.6)  # the box within a metre of the front


def test_clearance_is_capped_far_away_and_zero_in_contact(env):
    place(env, 3.0)
    assert env.obstacle_clearance_m(0.15) == 0.15
    place(env, 8.6)
    near = env.obstacle_clearance_m(1.0)
    place(env, 8.6 + near + 0.05)  # 5 cm into the box
    assert env.obstacle_clearance_m(1.0) == 0.0


def test_near_miss_term_follows_the_clearance():
    assert_term_follows(SCENARIO, "near_miss", "w_near_miss", "near_miss_m", SidewalkEnv.obstacle_clearance_m)


def test_near_miss_is_off_by_default_and_validated():
    assert SharedRewardConf().w_near_miss == 0.0
    with pytest.raises(ConfigError, match="near_miss_m"):
        SharedRewardConf(near_miss_m=0.0)


def test_validation_selection_by_safety_puts_falls_first():
    safe = {"fall_or_collision": 0.0, "success": 0.5, "return": 10.0}
    risky = {"fall_or_collision": 0.25, "success": 1.0, "return": 50.0}
    assert selection_score(safe, "safety") > selection_score(risky, "safety")
    assert selection_score(risky, "return") > selection_score(safe, "return")
