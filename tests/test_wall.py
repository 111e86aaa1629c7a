"""Wall alignment (§C.4.7): line fit on noisy laser points, and a kinematic chair that keeps its distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.navigation.wall import WallConf, WallError, drift_to_parallel_m, fit_wall, wall_command

DT = 0.1


def wall_points_body(x, y, th, rng, wall_y=0.0, side="left", n=40, noise=0.01, outliers=0):
    """Laser hits on the wall y = wall_y (world) seen from the chair (x, y, th), in the body frame."""
    xs = x + np.linspace(-0.5, 4.0, n)
    world = np.column_stack([xs, np.full(n, wall_y) + rng.normal(0.0, noise, n)])
    if outliers:  # clutter between the chair and the wall (poles, people)
        k = rng.integers(0, n, outliers)
        world[k, 1] = wall_y + (-1 if side == "left" else 1) * rng.uniform(0.2, 0.6, outliers)
    c, s = math.cos(th), math.sin(th)
    rel = world - [x, y]
    return np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("th", [0.0, 0.3, -0.4])
def test_fit_recovers_distance_and_angle(side, th):
    rng = np.random.default_rng(7)
    d_true = 1.3
    y = -d_true if side == "left" else d_true
    pts = wall_points_body(2.0, y, th, rng, side=side, noise=0.01, outliers=8)
    fit = fit_wall(pts)
    # oracle: the wall y = 0 in a body frame turned by th is at distance |y|·... = d_true·1 (the
    # perpendicular distance does not depend on the heading) and runs at angle −th
    assert fit.side == side
    assert fit.distance_m == pytest.approx(d_true, abs=0.01)
    assert fit.angle_rad == pytest.approx(-th, abs=0.01)
    assert fit.rms_m == pytest.approx(0.01, abs=0.005)
    assert fit.inliers.sum() >= 40 - 8
    assert fit.closing_rad == pytest.approx(th if side == "left" else -th, abs=0.01)


def test_fit_is_deterministic_and_matches_least_squares():
    rng = np.random.default_rng(3)
    pts = wall_points_body(0.0, -0.9, 0.1, rng, noise=0.005)
    a, b = fit_wall(pts), fit_wall(pts)
    assert a.distance_m == b.distance_m and a.angle_rad == b.angle_rad
    # without outliers, TLS ≈ ordinary least squares for a shallow line y = m x + q
    m, q = np.polyfit(pts[:, 0], pts[:, 1], 1)
    assert a.angle_rad == pytest.approx(math.atan(m), abs=2e-3)
    assert a.distance_m == pytest.approx(abs(q) / math.hypot(1.0, m), abs=2e-3)


def test_fit_errors():
    with pytest.raises(WallError):
        fit_wall(np.zeros((3, 2)))
    with pytest.raises(WallError):
        fit_wall(np.zeros((10, 3)))
    with pytest.raises(WallError):
        fit_wall(np.column_stack([np.linspace(-1, 1, 10), np.zeros(10)]))  # through the chair


def simulate(d0, th0, side="left", seconds=40.0, seed=0, conf=None, ramp=False):
    """The chair drives along a straight wall (y = 0) holding the distance; distance history (m)."""
    conf = conf or WallConf()
    rng = np.random.default_rng(seed)
    y0 = -d0 if side == "left" else d0
    x, y, th = 0.0, y0, th0
    v_now = w_now = 0.0
    dist, cmds = [], []
    for _ in range(int(seconds / DT)):
        cmd = wall_command(fit_wall(wall_points_body(x, y, th, rng, side=side), conf, rng), conf)
        v, w = cmd.v_m_s, cmd.omega_rad_s
        if ramp:  # a real chair's ramps (ChairConf: 1 m/s², 3 rad/s²)
            v = v_now + np.clip(v - v_now, -1.0 * DT, 1.0 * DT)
            w = w_now + np.clip(w - w_now, -3.0 * DT, 3.0 * DT)
        v_now, w_now = v, w
        for _ in range(10):  # integrate at 100 Hz
            x += v * DT / 10 * math.cos(th)
            y += v * DT / 10 * math.sin(th)
            th += w * DT / 10
            dist.append(abs(y))
        cmds.append((v, w))
    return np.array(dist), np.array(cmds), x


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("d0", [0.6, 1.0, 1.8])
def test_converges_to_the_set_distance(side, d0):
    conf = WallConf()
    dist, cmds, x = simulate(d0, 0.0, side)
    assert np.all(np.abs(dist[-50:] - conf.target_distance_m) <= conf.margin_m + 0.02)
    assert dist.min() > conf.red_line_m
    assert x > 25.0  # it kept moving along the wall
    assert np.abs(cmds[-50:, 1]).max() < 0.05  # parallel, no steering back and forth


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize(("d0", "toward"), [(0.9, 0.6), (0.7, 1.0), (0.6, 1.4), (1.8, 1.2)])
@pytest.mark.parametrize("ramp", [False, True])
def test_never_crosses_the_red_line_when_heading_at_the_wall(side, d0, toward, ramp):
    conf = WallConf()
    th0 = toward if side == "left" else -toward  # left wall at y = 0 above the chair: +θ closes in
    dist, _, _ = simulate(d0, th0, side, seconds=30.0, ramp=ramp)
    assert dist.min() >= conf.red_line_m
    assert abs(dist[-1] - conf.target_distance_m) <= conf.margin_m + 0.02


def test_at_the_red_line_it_only_turns_away():
    rng = np.random.default_rng(1)
    conf = WallConf()
    fit = fit_wall(wall_points_body(0.0, -0.5, 0.3, rng), conf)  # 0.5 m < red line, heading in
    cmd = wall_command(fit, conf)
    assert cmd.source == "wall" and cmd.v_m_s == 0.0 and cmd.omega_rad_s < 0.0  # turn right, away


def test_drift_bound_against_the_turn_integral():
    """The bound is >= the numerically integrated drift of the saturated-proportional turn."""
    conf = WallConf(reaction_s=0.0)
    for beta0 in (0.05, 0.3, 0.8, 1.3):
        beta, drift, dt = beta0, 0.0, 1e-4
        while beta > 1e-6:
            drift += math.sin(beta) * dt
            beta -= min(conf.max_omega_rad_s, conf.heading_gain_1_s * beta) * dt
            if drift > 10:
                break
        bound = drift_to_parallel_m(1.0, beta0, conf)
        assert drift <= bound <= drift * 1.35 + 0.01


def test_conf():
    assert from_mapping(WallConf, {"target_distance_m": 1.2}).target_distance_m == 1.2
    with pytest.raises(ConfigError):
        from_mapping(WallConf, {"target": 1.2})
    with pytest.raises(ConfigError):
        WallConf(target_distance_m=0.6, margin_m=0.1, red_line_m=0.55)
