"""The controller's stages, each alone: Localization, Perception, Navigation (classic/*/stage.py).

The whole pipeline is in tests/test_controller.py; here each stage is driven by hand-made inputs, with no
other stage behind it.
"""

from __future__ import annotations

import math

import numpy as np

from classic.controller_conf import ControllerConf
from classic.localization import LocalizerConf
from classic.localization.stage import Localization, compose
from classic.navigation.route import Route
from classic.navigation.stage import Navigation
from classic.perception.scanner import ScannerGeometry
from classic.perception.stage import Perception
from classic.types import Frame, GpsFix, Joystick, LaserScan, Odometry, Pose2D

LINE = Route.from_local(np.array([[0.0, 0.0], [0.0, 30.0]]), 45.5, -73.6, "line")
START = Pose2D(0.0, 0.0, math.pi / 2)
GEOM = ScannerGeometry()
FLAT = np.minimum(GEOM.expected_range_flat(GEOM.angles_rad), GEOM.max_range_m)


def _scan(t: float, ranges=FLAT) -> LaserScan:
    return LaserScan(t, GEOM.angles_rad, np.array(ranges, float), GEOM.max_range_m)


def test_localization_predicts_once_per_new_odometry_and_fuses_each_fix_once():
    loc = Localization(LocalizerConf(kind="odometry"))
    loc.reset(LINE.frame, START, 0.0)
    odo = Odometry(0.1, 1.0, 0.0, 0.1)
    assert loc.update(Frame(0.1, odo, None, None, None)) is odo
    assert loc.update(Frame(0.2, odo, None, None, None)) is None  # the same sample again: no second step
    np.testing.assert_allclose((loc.odometry_pose.x_m, loc.odometry_pose.y_m), (0.0, 0.1), atol=1e-12)
    assert loc.estimate.pose.y_m == loc.odometry_pose.y_m  # odometry alone: the two agree

    improved = Localization(LocalizerConf())
    improved.reset(LINE.frame, START, 0.0)
    lat, lon = LINE.frame.to_geodetic(0.0, 0.0)
    fix = GpsFix(0.3, utc_s=0.3, lat_deg=float(lat), lon_deg=float(lon), quality=2, hdop=0.9, hpe_m=1.0)
    for t in (0.3, 0.4, 0.5):  # a fix is fused on the tick it is new, never again
        improved.update(Frame(t, None, None, fix, None))
    assert improved.fixes == 1


def test_compose_moves_the_odometry_pose_by_the_body_frame_step():
    odo = compose((1.0, 2.0, math.pi / 2), Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.1))
    np.testing.assert_allclose(odo, (1.0, 3.0, math.pi / 2 + 0.1), atol=1e-12)


def test_perception_without_a_fresh_scan_has_no_observation():
    per = Perception(ControllerConf())
    pose = Pose2D(0.0, 0.0, 0.0)
    assert not per.update(Frame(0.1, None, None, None, None), None, pose)
    assert per.curb is None and per.margins == (None, None)
    assert per.update(Frame(0.1, None, None, None, _scan(0.1)), None, pose)
    assert per.curb is not None and not per.curb.negative and not per.curb.positive
    stale = ControllerConf().laser_max_age_s + 0.2  # the same scan, now too old: no observation again
    assert not per.update(Frame(0.1 + stale, None, None, None, _scan(0.1)), None, pose)
    assert per.curb is None


def test_perception_remembers_a_hole_after_the_scan_line_passed_it():
    """A hole under the scan line enters the drop memory; a flat scan later keeps it, and it is given to the
    reflexes ahead of the chair (body frame) until the chair passes it."""
    per = Perception(ControllerConf())
    ang = GEOM.angles_rad
    pts = GEOM.points_body(ang, FLAT)
    hole = (np.abs(pts[:, 1]) <= 0.3) & np.isfinite(FLAT)
    ranges = np.where(hole, GEOM.expected_range_flat(ang, 0.10), FLAT)
    pose = Pose2D(0.0, 0.0, 0.0)
    per.update(Frame(0.1, None, None, None, _scan(0.1, np.minimum(ranges, GEOM.max_range_m))), None, pose)
    assert per.curb.negative and len(per.drops) > 0
    per.update(Frame(0.2, None, None, None, _scan(0.2)), None, pose)
    assert not per.curb.negative and len(per.drops) > 0
    ahead = per.drop_hazards(pose)
    assert ahead and all(h.kind == "negative" and h.x_m > 0.0 for h in ahead)
    moved = Pose2D(5.0, 0.0, 0.0)  # the chair is now past the hole: nothing ahead of the axle
    assert not per.drop_hazards(moved)


def test_navigation_waits_for_a_fix_then_drives_and_a_touch_advances_three_points():
    conf = ControllerConf(mode="autonomous", path="route")
    nav = Navigation(conf)
    nav.reset(LINE, 0.0)
    per = Perception(conf)
    frame = Frame(0.1, None, Joystick(0.1, 0.0, 0.0), None, None)
    assert nav.update(frame, None, START, per, fixes=0).source == "wait_fix"
    cmd = nav.update(frame, None, START, per, fixes=1)
    assert cmd.v_m_s >= 0.0 and cmd.source != "wait_fix"
    before = nav.index
    nav.update(Frame(0.2, None, Joystick(0.2, 1.0, 0.0), None, None), None, START, per, fixes=1)
    assert nav.index == min(before + conf.nav.advance_points, len(nav.nav.points) - 1)
