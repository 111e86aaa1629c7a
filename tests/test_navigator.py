"""NavPointToPoint (§C.4) on a kinematic unicycle integrated exactly, on the densified thesis square."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.navigation.navigator import (
    JerkLimiter,
    NavConf,
    NavError,
    NavPointToPoint,
    path_arclength,
    shifted_points,
)
from classic.navigation.route import thesis_square_route
from classic.types import Pose2D

DT = 0.1


def unicycle(pose: Pose2D, v: float, w: float, dt: float) -> Pose2D:
    """Exact integration of x' = v cos θ, y' = v sin θ, θ' = ω over dt at constant (v, ω)."""
    x, y, th = pose.x_m, pose.y_m, pose.theta_rad
    if abs(w) < 1e-12:
        return Pose2D(x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    return Pose2D(
        x + v / w * (math.sin(th + w * dt) - math.sin(th)),
        y - v / w * (math.cos(th + w * dt) - math.cos(th)),
        th + w * dt,
    )


def drive(nav: NavPointToPoint, pose: Pose2D, max_steps: int = 4000):
    """Run the navigator on the unicycle until done; positions (K, 2) and commands (K, 2)."""
    xy, cmd = [], []
    for k in range(max_steps):
        c = nav.step(pose, k * DT)
        assert c.source == "navigator"
        xy.append((pose.x_m, pose.y_m))
        cmd.append((c.v_m_s, c.omega_rad_s))
        if nav.done:
            break
        pose = unicycle(pose, c.v_m_s, c.omega_rad_s, DT)
    return np.array(xy), np.array(cmd)


def seg_distance(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (m) of each point of p (K, 2) to the polyline poly (M, 2)."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    l2 = np.einsum("ij,ij->i", d, d)
    f = np.clip(np.einsum("kij,ij->ki", p[:, None, :] - a[None], d) / l2, 0.0, 1.0)
    q = a[None] + f[..., None] * d[None]
    return np.min(np.hypot(*(q - p[:, None, :]).transpose(2, 0, 1)), axis=1)


@pytest.fixture(scope="module")
def square():
    route = thesis_square_route().offset("right", 4.0)
    return route, route.densify(2.0)


def start_pose(points: np.ndarray, lateral_m: float = 0.0, dtheta: float = 0.0) -> Pose2D:
    u = (points[1] - points[0]) / np.hypot(*(points[1] - points[0]))
    p = points[0] + lateral_m * np.array([-u[1], u[0]])
    return Pose2D(p[0], p[1], math.atan2(u[1], u[0]) + dtheta)


def assert_limits(cmd: np.ndarray, conf: NavConf) -> None:
    """Speed, acceleration and jerk of the command sequence (finite differences) within the limits."""
    eps = 1e-9
    for col, vmax, amax, jmax in (
        (0, conf.cruise_m_s, conf.max_accel_m_s2, conf.max_jerk_m_s3),
        (1, conf.max_omega_rad_s, conf.max_alpha_rad_s2, conf.max_yaw_jerk_rad_s3),
    ):
        x = np.concatenate([[0.0], cmd[:, col]])  # the chair is at rest before the first command
        a = np.diff(x) / DT
        j = np.diff(np.concatenate([[0.0], a])) / DT
        assert np.abs(x).max() <= vmax + eps
        assert np.abs(a).max() <= amax + eps
        assert np.abs(j).max() <= jmax + eps
    assert cmd[:, 0].min() >= -eps  # never reverses


@pytest.mark.parametrize("radius", [1.0, 1.5])  # §3.8 test 3 and test 4
def test_square_follows_points_within_limits(square, radius):
    _route, pts = square
    conf = NavConf(point_radius_m=radius)
    nav = NavPointToPoint(conf)
    nav.set_points(pts)
    xy, cmd = drive(nav, start_pose(pts))
    assert nav.done and nav.current_index == len(pts) - 1
    # passes within R of every listed point
    closest = np.min(np.hypot(*(xy[:, None, :] - pts[None]).transpose(2, 0, 1)), axis=0)
    assert closest.max() <= radius
    # cross-track RMS against the sidewalk path, and return to the start (closed square)
    ct = seg_distance(xy, pts)
    assert np.sqrt(np.mean(ct**2)) < 0.3
    assert np.hypot(*(xy[-1] - pts[-1])) <= 0.3
    assert_limits(cmd, conf)
    # it really drove the loop (90.3 m on the inner sidewalk); cutting the four 90° corners inside
    # their R circles saves a few metres, never more than (2 - √2)·2R per corner
    travelled = np.sum(np.hypot(*np.diff(xy, axis=0).T))
    length = path_arclength(pts)[-1]
    assert length - 4 * (2 - math.sqrt(2)) * 2 * radius <= travelled <= length


@pytest.mark.parametrize("radius", [1.0, 1.5])
def test_sharp_corners_pivot_on_the_path(square, radius):
    """90° corners: stop on the corner point, turn in place, cross-track <= 0.2 m (perfect localisation).

    On a 1.8 m sidewalk the chair's side reaches the edge 0.55 m off the centreline; without pivots
    (pivot_turn_deg = 180: the thesis' A′ cut across the corner) the same run leaves the path by more
    than 0.4 m at the corners (0.53 m measured with R = 1 m).
    """
    route, pts = square
    corners = np.asarray(route.xy_m)[1:-1]
    results = {}
    for pivot_deg in (45.0, 180.0):
        conf = NavConf(point_radius_m=radius, pivot_turn_deg=pivot_deg)
        nav = NavPointToPoint(conf)
        nav.set_points(pts)
        xy, cmd = drive(nav, start_pose(pts))
        assert nav.done
        assert_limits(cmd, conf)
        d_corner = np.min(np.hypot(*(xy[:, None, :] - corners[None]).transpose(2, 0, 1)), axis=1)
        results[pivot_deg] = (seg_distance(xy, pts)[d_corner < 4.0].max(), xy, cmd, d_corner)
    ct, xy, cmd, d_corner = results[45.0]
    assert ct <= 0.2
    assert results[180.0][0] > 0.4
    # at each corner the chair stops within the pivot radius and turns in place (v = 0, |ω| > 0.1)
    for c in corners:
        near = np.hypot(*(xy - c).T) <= NavConf().pivot_radius_m
        in_place = near & (cmd[:, 0] == 0.0) & (np.abs(cmd[:, 1]) > 0.1)
        assert in_place.sum() >= 10  # > 1 s of turning on the spot


def test_take_corner_short_of_a_pivot_point():
    """Held short of a pivot corner (a drop ahead): within R of it the corner counts as reached there."""
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, -2.0], [4.0, -4.0]])
    nav = NavPointToPoint(NavConf())
    nav.set_points(pts, start_index=2)
    assert not nav.take_corner(Pose2D(2.9, 0.0, 0.0))  # 1.1 m short: farther than R
    assert nav.current_index == 2
    assert nav.take_corner(Pose2D(3.5, 0.0, 0.0)) and nav.current_index == 3
    c = nav.step(Pose2D(3.5, 0.0, 0.0), 0.0)  # now turning in place toward the outgoing side
    assert c.v_m_s == 0.0 and c.omega_rad_s < 0.0
    assert not nav.take_corner(Pose2D(3.5, 0.0, 0.0))  # point 3 is not a pivot


def test_no_omega_on_straights_and_slow_corners(square):
    """After settling, a straight side gives |ω| ≈ 0 (the thesis' plugin did not, §3.8.3)."""
    route, pts = square
    conf = NavConf()
    nav = NavPointToPoint(conf)
    nav.set_points(pts)
    xy, cmd = drive(nav, start_pose(pts, lateral_m=0.4, dtheta=0.3))  # starts off the path
    corners = np.asarray(route.xy_m)
    d_corner = np.min(np.hypot(*(xy[:, None, :] - corners[None]).transpose(2, 0, 1)), axis=1)
    straight = (d_corner > 6.0) & (np.arange(len(xy)) > 200)  # 20 s: settled from the start error
    assert straight.sum() > 400
    assert np.abs(cmd[straight, 1]).max() < 0.01
    assert seg_distance(xy[straight], pts).max() < 0.02
    # ConstSpeedProfile: cruise on the straights, slowed to the turn speed at the 90° corners
    assert np.all(np.abs(cmd[straight, 0] - conf.cruise_m_s) < 0.01)
    for c in corners[1:-1]:
        near = np.hypot(*(xy - c).T) < 0.8
        assert near.any() and cmd[near, 0].max() <= conf.turn_speed_m_s + 0.05


def test_start_facing_backwards_turns_in_place(square):
    _, pts = square
    conf = NavConf()
    nav = NavPointToPoint(conf)
    nav.set_points(pts)
    _xy, cmd = drive(nav, start_pose(pts, dtheta=math.pi))
    assert nav.done
    first = np.argmax(np.abs(cmd[:, 1]) > 0.1)
    assert np.all(cmd[first : first + 5, 0] == 0.0)  # heading error > stop_heading: no forward motion
    assert_limits(cmd, conf)


def test_shifted_points_follow_the_path():
    """A′ = A moved shift_m along the path; at a corner A′ lies on the outgoing side; last not moved."""
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, 2.0], [4.0, 4.0]])
    a = shifted_points(pts, 1.0)
    np.testing.assert_allclose(a, [[1.0, 0.0], [3.0, 0.0], [4.0, 1.0], [4.0, 3.0], [4.0, 4.0]])
    np.testing.assert_allclose(shifted_points(pts, 2.5)[1], [4.0, 0.5])
    np.testing.assert_allclose(shifted_points(pts, 3.0)[3], [4.0, 4.0])  # clamped to the end
    # a pivot at the corner (index 2): no A′ lies past it, the pivot's own A′ is the corner
    pivots = np.array([False, False, True, False, False])
    np.testing.assert_allclose(
        shifted_points(pts, 2.5, pivots), [[2.5, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 4.0], [4.0, 4.0]]
    )


def test_point_switch_happens_abreast_of_the_centre():
    """With shift = R, on a straight a point is given up only when the chair is level with it."""
    pts = np.column_stack([np.arange(0.0, 21.0, 2.0), np.zeros(11)])
    nav = NavPointToPoint(NavConf())
    nav.set_points(pts)
    pose, switches = Pose2D(0.0, 0.0, 0.0), []
    for k in range(400):
        before = nav.current_index
        c = nav.step(pose, k * DT)
        if nav.current_index != before:
            switches.append((before, pose.x_m))
        pose = unicycle(pose, c.v_m_s, c.omega_rad_s, DT)
    for idx, x in switches:
        if 0 < idx < len(pts) - 1:
            assert pts[idx, 0] <= x <= pts[idx, 0] + 0.1  # at the centre, within one step (0.08 m)


def test_advance_skips_three_points(square):
    _, pts = square
    nav = NavPointToPoint(NavConf())
    nav.set_points(pts, start_index=5)
    assert nav.advance() == 8 and nav.current_index == 8
    np.testing.assert_array_equal(nav.remaining_points, pts[8:])
    assert nav.advance(2) == 10
    nav.advance(10_000)
    assert nav.current_index == len(pts) - 1
    with pytest.raises(NavError):
        nav.advance(-1)


def test_rejoin_picks_nearest_point_ahead():
    pts = np.column_stack([np.arange(0.0, 41.0, 2.0), np.zeros(21)])  # points every 2 m along x
    nav = NavPointToPoint(NavConf())
    nav.set_points(pts, start_index=2)
    # manual excursion: the chair is now at x = 13.1 m, 1.5 m to the side. Nearest point overall is
    # x = 14 (0.9 m ahead) — ahead, so it is chosen; at x = 12.9 the nearest (x = 12) is behind.
    assert nav.rejoin(Pose2D(13.1, 1.5, 0.0)) == 7
    nav.set_points(pts, start_index=2)
    assert nav.rejoin(Pose2D(12.9, -1.5, 0.0)) == 7  # x = 14, not x = 12 (behind, nearer)
    assert np.hypot(12.9 - 12.0, 1.5) < np.hypot(12.9 - 14.0, 1.5)
    # never moves back before the current point when the chair went backwards
    nav.set_points(pts, start_index=10)
    assert nav.rejoin(Pose2D(3.0, 0.0, math.pi)) == 10


def test_rejoin_on_closed_loop_does_not_jump_to_the_end(square):
    _, pts = square
    nav = NavPointToPoint(NavConf())
    nav.set_points(pts, start_index=1)
    p = 0.5 * (pts[2] + pts[3])  # on the first side; the loop's end (= start) is only a few m away
    assert nav.rejoin(Pose2D(p[0], p[1], 0.0)) == 3


def test_rejoin_then_drive_to_the_end(square):
    _, pts = square
    conf = NavConf()
    nav = NavPointToPoint(conf)
    nav.set_points(pts)
    p = 0.5 * (pts[20] + pts[21]) + np.array([0.3, -0.3])
    u = pts[21] - pts[20]
    pose = Pose2D(p[0], p[1], math.atan2(u[1], u[0]))
    assert nav.rejoin(pose) < 21  # 40 m along: beyond the default 30 m window, not found
    nav.set_points(pts)
    assert nav.rejoin(pose, travelled_m=41.0) == 21  # the odometry's distance widens the window
    xy, _cmd = drive(nav, pose)
    assert nav.done and np.hypot(*(xy[-1] - pts[-1])) <= 0.3


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=5, max_size=80), st.sampled_from([0.05, 0.1, 0.2]))
def test_jerk_limiter_bounds_any_target_sequence(targets, dt):
    lim = JerkLimiter(1.0, 0.5, 2.0)
    xs = [0.0]
    for t in targets:
        for _ in range(3):
            xs.append(lim.step(t, dt))
    x = np.array(xs)
    a = np.diff(x) / dt
    j = np.diff(np.concatenate([[0.0], a])) / dt
    assert np.abs(x).max() <= 1.0 + 1e-9
    assert np.abs(a).max() <= 0.5 + 1e-9
    assert np.abs(j).max() <= 2.0 + 1e-9


def test_jerk_limiter_settles_exactly_without_overshoot():
    lim = JerkLimiter(2.0, 0.5, 1.0)
    xs = [lim.step(1.0, 0.1) for _ in range(200)]
    assert max(xs) <= 1.0 and xs[-1] == 1.0
    # minimum time with |rate| <= 0.5, |jerk| <= 1: 0.5 s ramps up and down (0.125 each) and
    # 0.75 at 0.5 in 1.5 s: 2.5 s in all; the discrete limiter needs at most one step more
    assert 2.5 - 1e-9 <= (np.argmax(np.array(xs) >= 1.0) + 1) * 0.1 <= 2.6 + 1e-9


def test_errors():
    nav = NavPointToPoint(NavConf())
    with pytest.raises(NavError):
        nav.step(Pose2D(0.0, 0.0, 0.0), 0.0)
    with pytest.raises(NavError):
        nav.set_points(np.array([[0.0, np.nan], [1.0, 1.0]]))
    with pytest.raises(NavError):
        nav.set_points(np.zeros((0, 2)))
    nav.set_points(np.array([[0.0, 0.0], [5.0, 0.0]]))
    nav.step(Pose2D(0.0, 0.0, 0.0), 1.0)
    with pytest.raises(NavError):
        nav.step(Pose2D(0.0, 0.0, 0.0), 0.5)
    with pytest.raises(NavError):
        nav.step(Pose2D(math.inf, 0.0, 0.0), 2.0)


@pytest.mark.parametrize("length", [0.6, 5.0, 20.0])
def test_stops_at_the_final_point(length):
    """Short and long lines: v comes down smoothly to 0 at the end, within the arrival tolerance."""
    conf = NavConf()
    nav = NavPointToPoint(conf)
    nav.set_points(np.array([[0.0, 0.0], [length, 0.0]]))
    xy, cmd = drive(nav, Pose2D(0.0, 0.0, 0.0))
    assert nav.done and abs(xy[-1, 0] - length) <= conf.arrival_tol_m
    assert cmd[-1, 0] <= conf.stop_speed_m_s
    assert_limits(cmd, conf)
    assert nav.step(Pose2D(xy[-1, 0], 0.0, 0.0), len(xy) * DT).v_m_s <= cmd[-1, 0]  # stays stopped


def test_conf_from_mapping_and_validation():
    conf = from_mapping(NavConf, {"point_radius_m": 1.5, "shift_m": 2})
    assert conf.point_radius_m == 1.5 and conf.shift_m == 2.0
    with pytest.raises(ConfigError):
        from_mapping(NavConf, {"radius": 1.0})
    with pytest.raises(ConfigError):
        NavConf(shift_m=2.5)  # beyond 2R: the switch would leave the circle
    with pytest.raises(ConfigError):
        NavConf(cruise_m_s=0.0)


def test_out_and_back_line_returns_to_the_start():
    """§3.8.4 test 4: 45.14 m out and back (a 180° pivot at the far end); the chair comes back to the
    start within the arrival tolerance (thesis: 0.5 m) and the speeds keep their limits."""
    conf = NavConf(point_radius_m=1.5)
    out = np.column_stack([np.linspace(0.0, 45.14, 24), np.zeros(24)])
    nav = NavPointToPoint(conf)
    nav.set_points(np.vstack([out, out[-2::-1]]))
    xy, cmd = drive(nav, Pose2D(0.0, 0.0, 0.0))
    assert nav.done
    assert np.hypot(*xy[-1]) <= conf.arrival_tol_m
    assert xy[:, 0].max() >= 45.14 - conf.pivot_radius_m  # it went to the far end before turning
    assert np.abs(xy[:, 1]).max() <= 0.05  # the pivot is in place: no loop round the far point
    assert_limits(cmd, conf)


@pytest.mark.parametrize("ahead_m, side_m", [(0.3, 0.6), (0.1, -0.5), (-0.2, 0.4)])
def test_final_point_off_to_the_side_is_reapproached(ahead_m, side_m):
    """The chair reaches the last segment's end with the final point (almost) abeam, farther than the
    tolerance: it turns in place to face it and drives straight to it (once), no orbit round it."""
    conf = NavConf()
    nav = NavPointToPoint(conf)
    nav.set_points(np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), start_index=2)
    start = Pose2D(10.0 - ahead_m, -side_m, 0.0)
    xy, cmd = drive(nav, start, max_steps=600)
    assert nav.done
    assert np.hypot(xy[-1, 0] - 10.0, xy[-1, 1]) <= conf.arrival_tol_m
    turned = np.abs(cmd[:, 1]).sum() * DT
    assert turned <= math.pi  # one turn to face the point (< 180°), and back at most: no orbit
    assert_limits(cmd, conf)


def test_final_retries_zero_stops_where_the_point_is_passed():
    """With no re-approach allowed the chair stops once the point is passed, whatever the side error."""
    conf = NavConf(final_retries=0)
    nav = NavPointToPoint(conf)
    nav.set_points(np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), start_index=2)
    xy, _cmd = drive(nav, Pose2D(9.9, -0.6, 0.0), max_steps=600)
    assert nav.done and np.hypot(xy[-1, 0] - 10.0, xy[-1, 1]) > conf.arrival_tol_m
    assert xy[-1, 0] - 10.0 <= 0.2  # stopped right after passing it
    with pytest.raises(ConfigError):
        NavConf(final_retries=-1)
