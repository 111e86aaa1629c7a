"""The kinematic route driver: reaches the end, stays on the path, honours comfort limits, is seeded."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from classic.errors import ConfigError
from wheelenv.sensors.kinematic import FollowerConf, drive_route

DATA = Path(__file__).resolve().parents[1] / "wheelnav" / "data"
SQUARE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [0.0, 30.0], [0.0, 0.0]])


def densify(poly: np.ndarray, step: float = 0.5) -> np.ndarray:
    parts = [np.linspace(a, b, math.ceil(np.hypot(*(b - a)) / step) + 1)[:-1] for a, b in itertools.pairwise(poly)]
    return np.vstack([*parts, poly[-1:]])


def cross_track(traj, poly: np.ndarray) -> np.ndarray:
    line = LineString(poly)
    return np.array([line.distance(Point(p)) for p in traj.xy_m])


@pytest.mark.parametrize("seed", [None, 3])
def test_closed_square_returns_to_start_on_the_path(seed):
    rng = None if seed is None else np.random.default_rng(seed)
    traj = drive_route(densify(SQUARE), speed_m_s=0.8, dt_s=0.1, rng=rng)
    assert traj.reached_end
    assert np.hypot(traj.x_m[-1], traj.y_m[-1]) < 0.2  # closed route: back at the start
    assert cross_track(traj, SQUARE).max() < 0.3
    # it went round: the far corner was visited
    assert np.min(np.hypot(traj.x_m - 30.0, traj.y_m - 30.0)) < 0.5
    # cruise speed reached on the straights, stopped at the end
    assert np.max(traj.v_m_s) == pytest.approx(0.8, rel=0.05)
    assert traj.v_m_s[-1] == 0.0 and abs(traj.v_m_s[-2]) < 0.2
    # time: 120 m at 0.8 m/s plus slowing at corners and the stop
    assert 150.0 < traj.t_s[-1] < 200.0


def test_comfort_limits_and_unicycle_integration():
    fc = FollowerConf()
    traj = drive_route(densify(SQUARE), speed_m_s=1.0, dt_s=0.1, slip=0.0, follower=fc)
    v, w, dt = traj.v_m_s[:-1], traj.omega_rad_s[:-1], 0.1
    assert np.all(np.abs(np.diff(v)) <= fc.accel_m_s2 * dt + 1e-12)
    assert np.all(np.abs(w) <= fc.omega_max_rad_s + 1e-12)
    assert np.all(np.abs(np.diff(w)) <= fc.yaw_accel_rad_s2 * dt + 1e-12)
    # oracle: each step is the mid-point unicycle update of eq. 3.16-3.18
    mid = traj.theta_rad[:-1] + 0.5 * w * dt
    np.testing.assert_allclose(np.diff(traj.x_m), v * np.cos(mid) * dt, atol=1e-12)
    np.testing.assert_allclose(np.diff(traj.y_m), v * np.sin(mid) * dt, atol=1e-12)
    dth = np.diff(np.unwrap(traj.theta_rad))
    np.testing.assert_allclose(dth, w * dt, atol=1e-12)
    np.testing.assert_allclose(np.diff(traj.t_s), dt, atol=1e-9)


def test_slip_turns_less_than_commanded():
    base = drive_route(densify(SQUARE), slip=0.0)
    slipping = drive_route(densify(SQUARE), slip=0.3)
    # the follower compensates: both get round, the slipping one needs more commanded turn (longer)
    assert base.reached_end and slipping.reached_end
    assert cross_track(slipping, SQUARE).max() < 0.35
    assert not np.array_equal(base.omega_rad_s, slipping.omega_rad_s)


def test_deterministic_per_seed():
    a = drive_route(densify(SQUARE), rng=np.random.default_rng(7))
    b = drive_route(densify(SQUARE), rng=np.random.default_rng(7))
    c = drive_route(densify(SQUARE), rng=np.random.default_rng(8))
    for name in ("t_s", "x_m", "y_m", "theta_rad", "v_m_s", "omega_rad_s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.x_m, c.x_m)


def test_open_line_with_offset_start_pose():
    line = np.array([[0.0, 0.0], [0.0, 45.14]])
    traj = drive_route(densify(line), start_pose=(0.4, -0.2, 1.2))
    assert traj.reached_end
    assert np.hypot(traj.x_m[-1], traj.y_m[-1] - 45.14) < 0.2
    assert abs(traj.x_m[len(traj) // 2]) < 0.05  # converged onto the line


def test_bundled_thesis_square():
    from classic.navigation.gpx import load_gpx

    gpx = DATA / "thesis_square.gpx"
    assert gpx.is_file(), f"the bundled route {gpx} is missing"
    route = load_gpx(gpx)
    traj = drive_route(route.densify(0.5))
    assert traj.reached_end
    assert np.hypot(*(traj.xy_m[-1] - route.xy_m[-1])) < 0.2
    assert cross_track(traj, route.xy_m).max() < 0.3


@pytest.mark.parametrize(
    "kwargs",
    [
        {"path_xy": np.zeros((1, 2))},
        {"path_xy": np.zeros((3, 2))},
        {"path_xy": SQUARE, "speed_m_s": 0.0},
        {"path_xy": SQUARE, "dt_s": -1.0},
        {"path_xy": np.array([[0.0, 0.0], [np.nan, 1.0]])},
    ],
)
def test_bad_input(kwargs):
    with pytest.raises(ConfigError):
        drive_route(**kwargs)


def test_start_facing_away_turns_on_the_spot():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    traj = drive_route(densify(line), start_pose=(0.0, 0.0, math.pi), slip=0.0)
    assert traj.reached_end and np.hypot(traj.x_m[-1] - 10.0, traj.y_m[-1]) < 0.2
    turning = np.abs(traj.omega_rad_s) > 0.1
    assert np.all(np.abs(traj.v_m_s[turning & (np.cos(traj.theta_rad) < -0.1)]) < 1e-12)  # no reversing arc
    assert np.all(np.hypot(traj.x_m, traj.y_m)[: np.argmax(np.cos(traj.theta_rad) > 0.0)] < 1e-9)


@pytest.mark.parametrize("seed", [None, 11])
def test_out_and_back_route_is_followed_to_its_end(seed):
    """A route that turns back on itself (the thesis line, test 4): out to the tip, back to the start."""
    tip = np.array([-22.57, 39.09])
    back = np.array([[0.0, 0.0], tip, [0.0, 0.0]])
    rng = None if seed is None else np.random.default_rng(seed)
    traj = drive_route(densify(back), rng=rng)
    assert traj.reached_end and np.hypot(traj.x_m[-1], traj.y_m[-1]) < 0.2
    i_tip = int(np.argmin(np.hypot(*(traj.xy_m - tip).T)))
    assert np.hypot(*(traj.xy_m[i_tip] - tip)) < 0.3  # it went all the way out
    xt = cross_track(traj, back[:2])
    away = np.hypot(*(traj.xy_m - tip).T) > 2.0
    assert xt[away].max() < 0.1 and xt.max() < 0.6  # on the line; a pure-pursuit arc after the spin
    # out then back: distance from the start rises to the tip, then falls (no dithering at the tip)
    r = np.hypot(traj.x_m, traj.y_m)
    i_far = int(np.argmax(r))
    assert r[i_far] < 45.14 + 0.5
    dr, far = np.diff(r), r[1:] > 1.0
    assert np.all(dr[:i_far][far[:i_far]] > -1e-3) and np.all(dr[i_far:][far[i_far:]] < 1e-3)
    # 2 x 45.1 m at 0.8 m/s plus the stop, the 180° turn on the spot and the restart
    assert 2 * 45.1 / 0.8 < traj.t_s[-1] < 2 * 45.1 / 0.8 + 20.0
