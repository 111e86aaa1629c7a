"""Kidnapping (§3.7.2): the watch that declares the chair carried off, and the simulator's transport."""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.localization.kidnap import KidnapWatch, KidnapWatchConf
from classic.types import Command, Odometry
from wheelenv.kidnap import KidnapConf, set_down_pose


def _still(t):
    return Odometry(t, 0.0, 0.0, 0.1)


def test_watch_declares_lost_only_after_persistent_far_rejections():
    w = KidnapWatch(KidnapWatchConf(jump_m=5.0, after_s=2.0, min_fixes=2))
    for t in np.arange(0.0, 1.9, 0.2):  # far, but not yet for 2 s
        assert w.fix(float(t), 12.0)  # held back from the localizer
    assert not w.lost
    assert not w.fix(1.9, None)  # a fix with no offset (or a near one) ends the streak
    for t in np.arange(2.0, 4.5, 0.2):
        assert not w.fix(float(t), 4.0)  # near: a GPS glitch, for the localizer's gate and recovery
    assert not w.lost
    for t in np.arange(5.0, 7.1, 0.2):
        w.fix(float(t), 15.0)
    assert w.lost and w.suspected and w.jump_m == 15.0
    assert w.fix(7.2, 15.0)  # suspected: far fixes are still held back from the localizer


def _suspect(w: KidnapWatch, offset_m: float = 20.0) -> None:
    w.odometry(_still(0.0))
    for t in (1.0, 2.0, 3.1):
        w.fix(t, offset_m)
    assert w.lost and w.suspected


def _fixes_at_rest(w: KidnapWatch, t0: float, t1: float, offset_m=20.0, v_m_s: float = 0.0) -> None:
    for t in np.arange(t0, t1, 0.2):
        w.odometry(Odometry(float(t), v_m_s, 0.0, 0.2))
        w.fix(float(t), offset_m(t) if callable(offset_m) else offset_m)


def test_restart_waits_for_the_chair_at_rest_and_the_displacement_to_persist():
    w = KidnapWatch(KidnapWatchConf(still_s=1.0, confirm_s=3.0))
    assert not w.restart_due(5.0)  # not lost: nothing to restart
    _suspect(w)
    w.odometry(Odometry(3.2, 0.5, 0.0, 0.1))  # still rolling (braking)
    w.fix(3.2, 20.0)
    assert not w.restart_due(3.5)
    _fixes_at_rest(w, 3.4, 7.0)  # still from 3.4 s: the confirmation starts at 4.4 s
    assert w.lost and not w.restart_due(7.0)
    _fixes_at_rest(w, 7.0, 7.8)
    assert w.restart_due(7.8)
    w.reset()
    assert not w.lost and not w.restart_due(10.0)


def test_a_gps_error_step_that_ends_while_confirming_is_no_transport():
    w = KidnapWatch(KidnapWatchConf(still_s=1.0, confirm_s=3.0))
    _suspect(w)
    _fixes_at_rest(w, 3.2, 5.0)
    assert not w.fix(5.0, 1.0)  # back near the estimate: the caller gives this fix to the localizer
    assert not w.lost and w.false_alarms == 1 and not w.restart_due(9.0)


def test_inconsistent_or_moving_fixes_never_confirm():
    w = KidnapWatch(KidnapWatchConf(still_s=1.0, confirm_s=3.0, consistent_m=2.0))
    _suspect(w)
    _fixes_at_rest(w, 3.2, 12.0, offset_m=lambda t: 8.0 if round(t * 5) % 2 else 20.0)  # no one place
    assert w.lost and not w.restart_due(12.0)
    w = KidnapWatch(KidnapWatchConf(still_s=1.0, confirm_s=3.0))
    _suspect(w)
    _fixes_at_rest(w, 3.2, 5.0)
    _fixes_at_rest(w, 5.0, 12.0, v_m_s=0.3)  # the odometry says it moves: not carried, never confirmed
    assert w.lost and not w.restart_due(12.0)


def test_watch_conf_rejects_bad_values():
    with pytest.raises(ConfigError, match="jump_m"):
        KidnapWatchConf(jump_m=0.0)
    with pytest.raises(ConfigError, match="confirm_s"):
        KidnapWatchConf(confirm_s=0.0)
    with pytest.raises(ConfigError, match="min_fixes"):
        KidnapWatchConf(min_fixes=0)
    with pytest.raises(ConfigError, match="at_s"):
        KidnapConf(at_s=-1.0, move_m=10.0)


def test_set_down_pose_moves_along_the_path_and_turns():
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    p = set_down_pose(path, 4.0, 0.3, KidnapConf(at_s=1.0, move_m=8.0, turn_deg=10.0))
    assert (p.x_m, p.y_m) == pytest.approx((10.0, 2.0))
    assert p.theta_rad == pytest.approx(math.radians(100.0))
    end = set_down_pose(path, 4.0, 0.0, KidnapConf(at_s=1.0, move_m=100.0))  # clamped to the end
    assert (end.x_m, end.y_m) == pytest.approx((10.0, 10.0))


def test_env_transport_is_unseen_by_the_wheels():
    from classic.types import Command
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv("thesis-line")
    try:
        with pytest.raises(ConfigError, match="kidnap"):
            env.reset(seed=1, options={"kidnap": {"at_s": 1.0, "move": 3.0}})
        env.reset(seed=1, options={"kidnap": {"at_s": 1.0, "move_m": 6.0, "turn_deg": 0.0}})
        for _ in range(10):
            _o, _r, _te, _tr, info = env.step_command(Command(0.5, 0.0, "test"))
        before = (info["x_m"], info["y_m"])
        _o, _r, _te, _tr, info = env.step_command(Command(0.0, 0.0, "test"))  # from t = 1.0 s: carried off
        assert env.kidnapped_at is not None
        assert math.hypot(info["x_m"] - before[0], info["y_m"] - before[1]) > 5.0
        assert abs(env.frame.odometry.v_m_s) * env.frame.odometry.dt_s < 0.05  # the wheels saw nothing
        assert not info["fall"] and not info["collision"]
        env.reset(seed=1)  # the scenario has no kidnapping: none
        assert env.kidnap is None
    finally:
        env.close()


def test_unknown_start_is_placed_from_the_first_fix_and_the_route_bearing():
    """§B.3 step 2: no start pose given: stopped until the first fix at rest places the chair, heading
    along the route there; then it drives the route (no fall) with an estimate within the GPS bias."""
    from classic.controller import ClassicalController
    from classic.controller_conf import ControllerConf
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv("thesis-square")
    try:
        env.reset(seed=3)
        ctl = ClassicalController(ControllerConf(mode="autonomous"))
        ctl.reset(env.route, None, env.t_s)
        assert not ctl.localization.start_known
        first = ctl.step(env.frame)
        assert first.v_m_s == 0.0 and ctl.autonomy_command.source == "locating"
        moved, last = 0.0, (env.start_pose.x_m, env.start_pose.y_m)
        for _ in range(300):  # 30 s
            _o, _r, _te, _tr, info = env.step_command(ctl.step(env.frame))
            assert not info["fall"] and not info["collision"]
            moved += math.hypot(info["x_m"] - last[0], info["y_m"] - last[1])
            last = (info["x_m"], info["y_m"])
        assert ctl.localization.start_known and not ctl.localization.restarts  # placed, not a kidnapping
        est = ctl.estimate.pose
        assert math.hypot(est.x_m - info["x_m"], est.y_m - info["y_m"]) < 3.0
        assert moved > 10.0
    finally:
        env.close()


def test_the_lift_earns_no_progress_reward():
    """On the step of the transport the env's progress term is what the chair drove, not the distance it was
    carried."""
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv("kidnap-square", "cooperative")
    try:
        env.reset(seed=3)
        at = env.kidnap.at_s
        info = {}
        while env.t_s < at - 1e-9:
            *_, info = env.step_command(Command(0.5, 0.0, "test"))
        *_, info = env.step_command(Command(0.5, 0.0, "test"))
        assert env.kidnapped_at is not None
        assert abs(info["progress_m"]) < 0.2  # at most a tick's driving, not the ~15 m lift
    finally:
        env.close()


def test_fixes_the_supervisor_withheld_are_evidence_for_the_watch_never_fused():
    """Frame.gps_withheld (the chair's supervisor holds a jumped fix back from the filter for 10 s): the
    watch still sees a transport after its 2 s of far fixes; a near withheld fix moves nothing."""
    from test_localize import FRAME, fix_at

    from classic.localization.conf import LocalizerConf
    from classic.localization.stage import Localization
    from classic.types import Frame, Joystick, Pose2D

    loc = Localization(LocalizerConf())
    loc.reset(FRAME, Pose2D(0.0, 0.0, 0.0))

    def tick(t, withheld=None, fix=None):
        odo = Odometry(t, 0.0, 0.0, 0.1)
        loc.update(Frame(t, odo, Joystick(t, 0.0, 0.0), gps=fix, gps_withheld=withheld))

    for k in range(10):  # anchored at the start
        tick(0.1 * k, fix=fix_at(0.1 * k, 0.0, 0.0))
    before, fused = loc.estimate.pose, loc.fixes
    for k in range(10, 40):  # near fixes withheld (e.g. a high HDOP): nothing fused, not lost
        tick(0.1 * k, withheld=fix_at(0.1 * k, 0.5, 0.3))
    assert loc.estimate.pose == before and loc.fixes == fused and not loc.lost
    for k in range(40, 70):  # 15 m away, withheld: lost after the watch's 2 s, still nothing fused
        tick(0.1 * k, withheld=fix_at(0.1 * k, 15.0, 0.0))
        if loc.lost:
            break
    assert loc.lost and 0.1 * k - 4.0 == pytest.approx(2.0, abs=0.15)
    assert loc.estimate.pose == before and loc.fixes == fused


def test_the_restart_takes_the_median_of_the_fixes_at_rest_not_an_error_step_at_its_end():
    """A GPS error step (3 m, the receiver model's 2-30 s) begins a few seconds before the confirmation
    ends (city-dense kidnap seed 8316 had one 3.5 s before): the restart is placed by the median of the
    confirmation's fixes at rest, within centimetres of the transport's end, not 3 m off with the step."""
    from test_localize import FRAME, fix_at

    from classic.localization.conf import LocalizerConf
    from classic.localization.stage import Localization
    from classic.types import Frame, Joystick, Pose2D

    loc = Localization(LocalizerConf())
    loc.reset(FRAME, Pose2D(0.0, 0.0, 0.0))
    rng = np.random.default_rng(0)
    carried_to = np.array([15.0, 4.0])

    def tick(t, xy):
        odo = Odometry(t, 0.0, 0.0, 0.1)
        fix = fix_at(t, *(xy + rng.normal(0.0, 0.05, 2)))
        loc.update(Frame(t, odo, Joystick(t, 0.0, 0.0), gps=fix))
        return fix

    for k in range(20):  # anchored at the start
        tick(0.1 * k, np.zeros(2))
    k = 20
    while not loc.restart_due(0.1 * k):  # carried off, then at rest; a 3 m step in its last 4 s
        t = 0.1 * k
        at_rest = loc.watch.confirmation
        step = np.array([1.6, -2.8]) if at_rest and t - at_rest[0].t_s > 26.0 else 0.0
        latest = tick(t, carried_to + step)
        k += 1
        assert k < 800
    assert loc.restart(0.1 * k, lambda x, y: 0.0)
    est = loc.estimate.pose
    assert math.hypot(est.x_m - carried_to[0], est.y_m - carried_to[1]) < 0.3
    first = loc.localizer
    first.restart_from_gps(latest, 0.0)  # the latest fix alone: the step's 3 m
    alone = first.estimate().pose
    assert math.hypot(alone.x_m - carried_to[0], alone.y_m - carried_to[1]) > 2.5
