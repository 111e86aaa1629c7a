"""Regression (issue 5): the ClassicalController in the pybullet thesis square, cooperative user on the stick.

Before the fix the chair fell off the street curb just past the first outer corner (seed 0: t = 37 s,
31.5 m): the scan line crossed the curb ahead, one scan read the whole street as chair pitch, the ground
fit latched onto the street level and the sidewalk then looked like an obstacle the reflex turned away
from, toward the street. Each episode here must go round the square (122 m, four 90° corners) without a
fall, the frontal-drop detector must have engaged at the outer corners, the chair's sides must stay on
the 1.8 m sidewalk (|lateral| <= 0.9 - 0.35 m, its centre within 0.55 m of the centreline) and the user's
goal (the end of the closed route) must be reached.
"""

from __future__ import annotations

import pytest

from wheelenv.env import SidewalkEnv
from wheelenv.shared_control import sim_classical


@pytest.fixture(scope="module")
def env():
    e = SidewalkEnv("thesis-square")
    yield e
    e.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_classical_drives_the_thesis_square_without_a_fall(env, seed):
    controller = sim_classical(env)  # what ``wheelnav sim --controller classical`` drives with
    _obs, info = env.reset(seed=seed)
    events, frontal_onsets, was_active, lateral = set(), 0, False, []
    terminated = truncated = False
    while not (terminated or truncated):
        _obs, _r, terminated, truncated, info = env.step_command(controller.command(env.frame))
        events.update(info["events"])
        lateral.append(abs(env.layout.lateral_position(info["x_m"], info["y_m"])))
        assert not info["fall"], (seed, info["t_s"], info["events"])
        active = controller.policy.ctl.perception.frontal.active
        frontal_onsets += int(active and not was_active)
        was_active = active
    assert not any(e.startswith("fall") for e in events), events
    assert info["reached_goal"] and terminated
    half_free = 0.5 * 1.8 - env.conf.reward.chair_half_width_m
    assert max(lateral) <= half_free, max(lateral)
    assert frontal_onsets >= 3  # the street beyond (at least three of) the four outer corners was seen


def test_classical_comes_back_to_the_start_of_the_thesis_line():
    """Test 4 (§3.8.4): out 45.14 m and back; the thesis' chair stopped 0.5 m from its final point.

    The line's world is open ground past both ends (the campus parking lot, ``end_apron_m``): before it
    existed the sidewalk ended in a 10 cm drop at the start and the frontal-drop reflex stopped the chair
    0.95 m short of the route's final point."""
    from train.evaluation.evaluate import Job, run_episode

    out = run_episode(Job(0, "classical", "thesis-line", "cooperative", 0))
    assert out["error"] is None and out["success"], out
    assert out["falls"] == 0 and out["collisions"] == 0
    assert out["rest_to_route_end_m"] <= 0.6, out["rest_to_route_end_m"]
