"""wheelenv.reward: the curb-margin penalty (linear inside the safe margin, optional cap) and its cost."""

import pytest

from classic.errors import ConfigError
from wheelenv.reward import RewardConf, margin_penalty, reward_terms


def test_margin_penalty_is_linear_inside_the_safe_margin_and_zero_outside():
    c = RewardConf(safe_margin_m=0.3)
    assert margin_penalty(c, 0.5) == 0.0
    assert margin_penalty(c, 0.3) == 0.0
    assert margin_penalty(c, 0.15) == pytest.approx(0.5)
    assert margin_penalty(c, 0.0) == pytest.approx(1.0)
    assert margin_penalty(c, -3.0) == pytest.approx(11.0)  # uncapped: grows past the edge


def test_margin_penalty_cap_bounds_a_chair_that_left_the_sidewalk():
    c = RewardConf(safe_margin_m=0.3, margin_penalty_max=1.5)
    assert margin_penalty(c, 0.15) == pytest.approx(0.5)  # unchanged below the cap
    assert margin_penalty(c, -3.0) == 1.5
    with pytest.raises(ConfigError, match="margin_penalty_max"):
        RewardConf(margin_penalty_max=0.0)


def test_overhang_cost_and_margin_term_per_step():
    c = RewardConf(w_margin=0.2, cost_margin=0.1, margin_penalty_max=2.0)
    kw = dict(
        progress_m=0.0,
        command=(0.0, 0.0),
        previous_command=(0.0, 0.0),
        wanted=(0.0, 0.0),
        full_scale=(1.0, 1.0),
        accel_limits=(1.0, 1.0),
        dt_s=0.1,
        fell=False,
        collided=False,
        reached_goal=False,
    )
    terms, cost = reward_terms(c, side_margins_m=(-10.0, None), **kw)
    assert terms["curb_margin"] == pytest.approx(-0.4) and cost == pytest.approx(0.1)
    terms, cost = reward_terms(c, side_margins_m=(0.2, 0.4), **kw)
    assert terms["curb_margin"] == pytest.approx(-0.2 / 3) and cost == 0.0
