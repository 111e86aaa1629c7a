"""PlanAlgo (§B.3, §C.4.3): the sidewalk point list and the four far-obstacle detour points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.navigation.navigator import NavConf, NavPointToPoint
from classic.navigation.planner import Blocked, Detour, PlanConf, PlanError, avoid_far_obstacle, plan_route
from classic.navigation.route import thesis_square_route
from classic.types import Pose2D

W = 0.35  # chair half-width (URDF seat box 0.70 m)


def line_points(length=40.0, spacing=2.0):
    return np.column_stack([np.arange(0.0, length + 1e-9, spacing), np.zeros(int(length / spacing) + 1)])


def test_plan_route_keeps_corners_and_spacing():
    route = thesis_square_route()
    conf = PlanConf(spacing_m=2.0)
    pts = plan_route(route, "right", 4.0, conf)
    side = route.offset("right", 4.0)
    for corner in side.xy_m:  # every vertex of the sidewalk path is one of the points
        assert np.min(np.hypot(*(pts - corner).T)) < 1e-9
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    assert gaps.max() <= conf.spacing_m + 1e-9 and gaps.min() > 1.0
    # on the sidewalk path, 4 m from the centreline, inside the square (right turns: right = inside)
    path, centre = LineString(side.xy_m), LineString(route.xy_m)
    assert max(path.distance(Point(p)) for p in pts) < 1e-6
    assert min(centre.distance(Point(p)) for p in pts) == pytest.approx(4.0, abs=1e-6)
    assert np.allclose(pts[0], pts[-1])  # closed loop: back to the start
    assert len(plan_route(route, conf=PlanConf(spacing_m=3.0))) < len(pts)
    np.testing.assert_allclose(plan_route(route, offset_m=0.0, conf=conf), route.densify(2.0))


def planned_clearance(points: np.ndarray, obstacle, radius: float) -> float:
    """Clearance (m) between the chair's side and the obstacle along the planned polyline."""
    return LineString(points).distance(Point(obstacle)) - radius - W


def test_detour_four_points_clear_the_obstacle_on_the_roomier_side():
    pts = line_points()
    conf = PlanConf()
    obstacle, r = (20.0, 0.2), 0.3
    # left room 1.8 - 0.5 = 1.3 m, right room 1.0 - 0.1 = 0.9 m, need 0.7 + 0.3 + 0.1 = 1.1 m
    out = avoid_far_obstacle(
        pts, 3, obstacle, r, margin_right_m=1.0, margin_left_m=1.8, chair_half_width_m=W, conf=conf
    )
    assert isinstance(out, Detour) and out.side == "left" and out
    assert out.room_left_m == pytest.approx(1.3) and out.room_right_m == pytest.approx(0.9)
    assert out.lateral_m == pytest.approx(0.2 + 0.3 + 0.3 + W)
    moved = out.points[np.abs(out.points[:, 1]) > 1e-9]
    assert len(moved) == 4
    assert np.sum(moved[:, 0] < obstacle[0]) == 2 and np.sum(moved[:, 0] > obstacle[0]) == 2
    assert planned_clearance(out.points, obstacle, r) >= conf.clearance_m - 1e-9
    # inside the sidewalk: chair side stays edge_margin from the left edge
    assert moved[:, 1].max() + W <= 1.8 - conf.edge_margin_m + 1e-9
    # the list up to the current point is untouched, and it ends where it ended
    np.testing.assert_array_equal(out.points[: out.first_index + 1], pts[:4])
    np.testing.assert_array_equal(out.points[-1], pts[-1])
    assert np.all(np.diff(out.points[:, 0]) > 0)  # still going forward


def test_detour_mirrors_to_the_right():
    pts = line_points()
    out = avoid_far_obstacle(pts, 0, (20.0, -0.2), 0.3, margin_right_m=1.8, margin_left_m=1.0, chair_half_width_m=W)
    assert out.side == "right" and out.lateral_m == pytest.approx(-(0.2 + 0.3 + 0.3 + W))
    assert planned_clearance(out.points, (20.0, -0.2), 0.3) >= PlanConf().clearance_m - 1e-9
    assert out.points[:, 1].min() - W >= -1.8 + PlanConf().edge_margin_m - 1e-9


def test_only_fitting_side_and_blocked():
    pts = line_points()
    # 2.4 m sidewalk, obstacle left of centre: left room 1.2 - 0.8 = 0.4 (< 1.1), right 1.2 + 0.0
    out = avoid_far_obstacle(pts, 0, (20.0, 0.4), 0.4, 1.2, 1.2, W)
    assert out.side == "right" and out.room_right_m == pytest.approx(1.2) and out.room_left_m < 1.1
    blocked = avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.4, 1.2, 1.2, W)
    assert isinstance(blocked, Blocked) and not blocked
    assert blocked.room_left_m == blocked.room_right_m == pytest.approx(0.8)
    assert blocked.needed_m == pytest.approx(2 * W + 0.3 + 0.1)
    # exactly the needed room fits
    assert avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.4, 1.5, 1.2, W).side == "right"


def test_obstacle_beside_the_path_needs_no_detour():
    pts = line_points()
    out = avoid_far_obstacle(pts, 2, (20.0, 1.2), 0.2, 1.0, 2.0, W)
    assert out.side == "none" and out.lateral_m == 0.0
    np.testing.assert_array_equal(out.points, pts)


def test_too_close_for_a_plan_is_blocked():
    pts = line_points()
    out = avoid_far_obstacle(pts, 5, (11.0, 0.0), 0.3, 2.0, 2.0, W)  # chair near x = 8-10 m
    assert isinstance(out, Blocked) and "too close" in out.reason


def drive(nav, pose, steps=2000, dt=0.1):
    xy = []
    for k in range(steps):
        c = nav.step(pose, k * dt)
        xy.append((pose.x_m, pose.y_m))
        if nav.done:
            break
        th = pose.theta_rad
        pose = Pose2D(
            pose.x_m + c.v_m_s * dt * math.cos(th + 0.5 * c.omega_rad_s * dt),
            pose.y_m + c.v_m_s * dt * math.sin(th + 0.5 * c.omega_rad_s * dt),
            th + c.omega_rad_s * dt,
        )
    return np.array(xy)


def test_navigator_drives_the_detour_on_the_square():
    """End to end on a rotated side of the thesis square: the chair itself clears the obstacle."""
    route = thesis_square_route()
    pts = plan_route(route, "right", 4.0)
    side = route.offset("right", 4.0).xy_m
    u = (side[1] - side[0]) / np.hypot(*(side[1] - side[0]))
    n_left = np.array([-u[1], u[0]])
    obstacle = side[0] + 12.0 * u + 0.1 * n_left
    r, m_right, m_left = 0.3, 0.9, 1.6  # a 2.5 m sidewalk, the path 0.9 m from its right edge
    out = avoid_far_obstacle(pts, 1, obstacle, r, m_right, m_left, W)
    assert out.side == "left"
    nav = NavPointToPoint(NavConf())
    nav.set_points(out.points[: len(out.points) // 3])  # the first side and a bit
    xy = drive(nav, Pose2D(*pts[0], math.atan2(u[1], u[0])))
    assert nav.done
    gap = np.hypot(*(xy - obstacle).T) - r - W
    assert gap.min() >= PlanConf().clearance_m - 0.05  # measured 0.304 m for the planned 0.3 m
    lateral = (xy - side[0]) @ n_left
    along = (xy - side[0]) @ u
    on_side = along < np.hypot(*(side[1] - side[0])) - 2.0
    assert lateral[on_side].max() + W <= m_left and lateral[on_side].min() - W >= -m_right


def test_absent_edge_is_no_known_limit_bounded_by_the_conf():
    """Issue 5: an absent Den edge (margin math.inf) used to raise PlanError mid-episode. No known limit
    on that side: the nominal (smallest clearing) offset is allowed up to unknown_edge_lateral_m."""
    pts, inf, conf = line_points(), math.inf, PlanConf()
    nominal = 0.3 + conf.clearance_m + W  # obstacle radius + clearance + half-width
    # both edges unknown, obstacle 0.2 m left: left would need 1.15 m (> 1.0 m bound), right 0.75 m
    out = avoid_far_obstacle(pts, 0, (20.0, 0.2), 0.3, inf, inf, W, conf)
    assert out.side == "right" and out.lateral_m == pytest.approx(0.2 - nominal)
    assert out.room_left_m == out.room_right_m == inf
    assert planned_clearance(out.points, (20.0, 0.2), 0.3) >= conf.clearance_m - 1e-9
    # the bound is the conf's: raised to 1.2 m, both fit and the side away from the obstacle is kept
    assert (
        avoid_far_obstacle(pts, 0, (20.0, 0.2), 0.3, inf, inf, W, PlanConf(unknown_edge_lateral_m=1.2)).side == "right"
    )
    # centred, both unknown: the same offset both ways, left (the tie rule of equal rooms)
    centred = avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.3, inf, inf, W, conf)
    assert centred.side == "left" and centred.lateral_m == pytest.approx(nominal)
    # right measured but too narrow (1.0 - 0.3 = 0.7 < 1.1 m), left unknown: left at the nominal offset
    out = avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.3, 1.0, inf, W, conf)
    assert out.side == "left" and out.lateral_m == pytest.approx(nominal)
    # right measured and roomy enough (2.0 - 0.3 = 1.7 >= 1.1 m): preferred to the unknown left
    out = avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.3, 2.0, inf, W, conf)
    assert out.side == "right" and out.room_right_m == pytest.approx(1.7) and out.room_left_m == inf
    # a big obstacle: the nominal offset (0.6 + 0.65 = 1.25 m) exceeds the bound on both unknown sides
    blocked = avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.6, inf, inf, W, conf)
    assert isinstance(blocked, Blocked) and "unknown edge" in blocked.reason
    # measured right too narrow, unknown left beyond the bound: blocked as well
    assert isinstance(avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.6, 1.0, inf, W, conf), Blocked)
    for bad in (math.nan, -0.1, -inf):
        with pytest.raises(PlanError):
            avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.3, bad, 1.0, W)
        with pytest.raises(PlanError):
            avoid_far_obstacle(pts, 0, (20.0, 0.0), 0.3, 1.0, bad, W)
    with pytest.raises(ConfigError):
        PlanConf(unknown_edge_lateral_m=-1.0)


def test_bad_input():
    pts = line_points()
    with pytest.raises(PlanError):
        avoid_far_obstacle(pts, 0, (np.nan, 0.0), 0.3, 1.0, 1.0, W)
    with pytest.raises(PlanError):
        avoid_far_obstacle(pts, 99, (20.0, 0.0), 0.3, 1.0, 1.0, W)
    with pytest.raises(PlanError):
        avoid_far_obstacle(pts[:1], 0, (20.0, 0.0), 0.3, 1.0, 1.0, W)
    with pytest.raises(ConfigError):
        from_mapping(PlanConf, {"spacing": 2.0})
    with pytest.raises(ConfigError):
        PlanConf(side="middle")
    assert from_mapping(PlanConf, {"spacing_m": 3}).spacing_m == 3.0


def test_detour_from_the_chair_plans_an_obstacle_seen_on_the_scan_line():
    """§C.4.3 with the chair's position: an obstacle first seen on the tilted scan's ground line (2.19 m
    ahead of the axle) is still planned around, from where the chair is; nearer than min_lead it is not."""
    pts = line_points()
    conf = PlanConf()
    chair = (10.3, 0.0)  # between points 5 (x = 10) and 6, heading for point 6
    obstacle, r = (10.3 + 2.19 + 0.15, 0.2), 0.15
    assert isinstance(avoid_far_obstacle(pts, 6, obstacle, r, 1.0, 1.8, W, conf), Blocked)  # without it
    out = avoid_far_obstacle(pts, 6, obstacle, r, 1.0, 1.8, W, conf, chair_xy=chair)
    assert isinstance(out, Detour) and out.side == "left"
    assert planned_clearance(out.points, obstacle, r) >= conf.clearance_m - 1e-9
    ahead = out.points[out.first_index :]
    assert np.all(ahead[:, 0] > chair[0]) and np.all(np.diff(ahead[:, 0]) > 0)  # ahead, still forward
    s_near = obstacle[0] - r - conf.clearance_m - conf.chair_length_front_m
    too_close = (s_near - conf.min_lead_m + 0.05, 0.0)
    blocked = avoid_far_obstacle(pts, 6, obstacle, r, 1.0, 1.8, W, conf, chair_xy=too_close)
    assert isinstance(blocked, Blocked) and "too close" in blocked.reason
    with pytest.raises(PlanError):
        avoid_far_obstacle(pts, 6, obstacle, r, 1.0, 1.8, W, conf, chair_xy=(math.nan, 0.0))
