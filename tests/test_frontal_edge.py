"""classic.perception.frontal_edge: the line of a frontal drop's edge, fitted to the remembered edge points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.perception.frontal_edge import EdgeLineConf, edge_hazards, fit_edge_line
from classic.types import Pose2D

LOOK = 2.19  # the look-ahead (m): where the scan line meets the ground on the axis


def edge_points(angle_deg, lateral, x0=LOOK, noise=0.0, seed=0):
    """Body-frame points on a line through (x0, 0) at ``angle_deg`` from the chair's y axis (0: square)."""
    a = math.radians(angle_deg)
    lateral = np.asarray(lateral, float)
    pts = np.column_stack([x0 + lateral * math.sin(a), lateral * math.cos(a)])
    return pts + np.random.default_rng(seed).normal(0.0, noise, pts.shape)


def in_world(pose, body):
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    bx, by = body[:, 0], body[:, 1]
    return np.column_stack([pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by])


def test_an_edge_met_at_an_angle_is_nearer_on_one_side_and_its_lower_level_lies_there():
    """Held-out impaired seed 106: the chair turned in place toward the street beside a hole; the scan line
    had crossed the curb about 60 deg from square over the last scans, right end first. The fitted line
    is that curb: 0.78 m nearer at the corridor's right edge than on the axis, its lower level right."""
    pose = Pose2D(3.0, -1.0, math.radians(-114.0))
    crossings = in_world(pose, edge_points(60.0, np.linspace(-1.0, 0.6, 12), noise=0.02))
    line = fit_edge_line(pose, LOOK, crossings)
    assert line.fitted
    x, y, side = line.body(pose)
    right = x[np.argmin(np.abs(y + 0.45))]
    assert right == pytest.approx(LOOK - 0.45 * math.tan(math.radians(60.0)), abs=0.05)
    assert line.nearest_ahead(pose, 0.45) == pytest.approx(right, abs=0.03)  # (right: the sample nearest)
    assert line.nearest_ahead(Pose2D(3.0, -1.0, pose.theta_rad + math.pi), 0.45) < 0.0  # behind
    assert line.nearest_ahead(Pose2D(3.0, -1.0, pose.theta_rad + math.pi / 2), 0.45) == math.inf
    assert set(side) == {-1}  # the normal: 60 deg right of ahead, lateral part 0.87
    assert line.normal @ [math.cos(pose.theta_rad), math.sin(pose.theta_rad)] == pytest.approx(0.5, abs=0.05)
    # points far from the detection (the far curb across the street) are not fitted
    far = in_world(pose, np.array([[2.5, -7.1], [3.1, -6.9], [3.7, -6.6], [4.2, -6.2]]))
    assert fit_edge_line(pose, LOOK, np.vstack([crossings, far])).fitted


def test_without_edge_points_the_line_is_square_to_the_heading_and_stays_put_while_the_chair_turns():
    pose = Pose2D(0.0, 0.0, 0.3)
    line = fit_edge_line(pose, LOOK, np.empty((0, 2)))
    assert not line.fitted
    x, _y, side = line.body(pose)
    assert np.allclose(x, LOOK) and set(side) == {0}
    assert np.allclose(line.normal, [math.cos(0.3), math.sin(0.3)])
    # turning in place 20 deg right: the square edge is nearer on the left, LOOK/cos - h tan at the
    # corridor's edge; the lower level still lies mostly ahead (side 0)
    turned = Pose2D(0.0, 0.0, 0.3 - math.radians(20.0))
    a = math.radians(20.0)
    expected = LOOK / math.cos(a) - 0.45 * math.tan(a)
    assert line.nearest_ahead(turned, 0.45) == pytest.approx(expected, abs=0.03)
    assert set(line.body(turned)[2]) == {0}
    # translated: the line stays where it was in the odometry frame
    ahead = Pose2D(math.cos(0.3), math.sin(0.3), 0.3)
    assert np.allclose(line.body(ahead)[0], LOOK - 1.0)


def test_points_that_are_not_one_line_or_run_along_the_path_leave_the_line_square():
    pose = Pose2D(0.0, 0.0, 0.0)
    # a square corner: the side curb's points beside the path up to the corner, 0.9 m right
    side_curb = np.column_stack([np.linspace(1.2, 2.1, 10), np.full(10, -0.9)])
    corner = np.vstack([side_curb, edge_points(0.0, np.linspace(-0.9, 0.9, 5))])
    assert not fit_edge_line(pose, LOOK, corner).fitted
    # three points are too few
    assert not fit_edge_line(pose, LOOK, edge_points(60.0, [-0.4, -0.2, 0.1])).fitted
    # an edge within 15 deg of the heading does not span the scan
    along = np.column_stack([np.linspace(1.3, 3.0, 10), np.linspace(-0.1, 0.2, 10)])
    assert not fit_edge_line(pose, LOOK, along).fitted


def test_bad_settings_and_inputs_are_refused():
    with pytest.raises(ConfigError):
        EdgeLineConf(spacing_m=0.0)
    with pytest.raises(ConfigError):
        EdgeLineConf(fit_min_points=1)
    with pytest.raises(ConfigError):
        EdgeLineConf(min_angle_deg=math.nan)
    with pytest.raises(ValueError):
        fit_edge_line(Pose2D(0.0, 0.0, 0.0), math.inf, np.empty((0, 2)))


def test_the_controller_holds_the_chair_at_the_line_and_guards_a_turn_against_it():
    """The wiring in ClassicalController: at the detection the line is fitted to the drop memory's edge
    points (the crossings the scan line saw before, seed 106's geometry: 60 deg from square, the lower
    level to the right); the reflex's hazard across the corridor is the line's nearest point in the
    corridor with that side, and the line's points go to the swept guard. The hold's end forgets it."""
    from classic.controller import ClassicalController
    from classic.navigation.gpx import load_gpx
    from classic.perception.curb_margins import FrontalDrop
    from classic.types import LaserScan

    ctl = ClassicalController()
    start = Pose2D(0.0, 0.0, 0.0)
    ctl.reset(load_gpx("wheelnav/data/thesis_square.gpx"), start)
    crossings = edge_points(60.0, np.linspace(-1.0, 0.6, 12))
    ctl.perception.drops.update(crossings, np.ones(12, bool), start, 0.0, drop_side=np.full(12, -1))
    ctl.perception.frontal = FrontalDrop(True, 0.12, LOOK)  # what FrontalDropDetector.update returned for this scan
    ctl.perception.track_frontal_edge(start)
    assert ctl.perception.frontal_edge is not None and ctl.perception.frontal_edge.fitted
    geom = ctl.conf.scanner
    flat = np.minimum(geom.expected_range_flat(geom.angles_rad), geom.max_range_m)
    ctl.perception.curb = ctl.perception.detector.detect(LaserScan(0.0, geom.angles_rad, flat, geom.max_range_m))
    frontal = ctl.drop_hazards()[0]
    assert frontal.lateral_min_m < -0.4 and frontal.lateral_max_m > 0.4  # across the corridor
    assert frontal.x_m == pytest.approx(LOOK - 0.45 * math.tan(math.radians(60.0)), abs=0.02)
    assert frontal.drop_side == -1
    guard = edge_hazards(ctl.perception.frontal_edge, start)
    assert len(guard) == 61 and all(h.kind == "negative" and h.edge for h in guard)
    ctl.perception.frontal = FrontalDrop(False, 0.0, math.inf)
    ctl.perception.track_frontal_edge(start)
    assert ctl.perception.frontal_edge is None
