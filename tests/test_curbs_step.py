"""classic.curbs' local step test (a drop the global ground line misses) on ray-marched height fields.

The regression scene is the bench's last missed drop-off (seed 0): the chair on flat sidewalk, its scan
line on a curb cut falling sideways (~10 cm over 2.5 m) that ends in a 4.4 cm lip to the street. The
ground fit follows the ramp (a roll of ~2°), from which the street reads as level or even above it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from heightfield import cast_field

from classic.curbs import CurbConf, CurbDetector, _window_lines
from classic.scanner import ScannerGeometry
from classic.types import LaserScan

# the missed scan's laser: 0.45 m high, 2.115 m reference ray
GEOM = ScannerGeometry(tilt_rad=math.asin(0.45 / 2.115))


def observe(zf, rng=None, noise=0.0, geom=GEOM, **pose):
    r = cast_field(zf, 0.0, geom=geom, **pose)
    if noise:
        r = r + rng.normal(0.0, noise, size=r.shape)
    r = np.where(np.isfinite(r) & (r < geom.max_range_m), r, geom.max_range_m)
    return CurbDetector(geom, CurbConf()).detect(LaserScan(0.0, geom.angles_rad, r, geom.max_range_m))


def sideways_cut(fall_m, width_m, lip_m, y0=-0.3, wall_y=-0.9):
    """A wall at Y < ``wall_y`` (as in the missed scan), flat sidewalk (Z = 0) up to y0, a ramp falling
    ``fall_m`` over ``width_m`` to the left, then the street ``lip_m`` below the ramp's low end."""
    slope = fall_m / width_m
    y1 = y0 + width_m

    def zf(X, Y):
        z = np.where(y0 > Y, 0.0, np.where(y1 > Y, -slope * (Y - y0), -fall_m - lip_m)) + 0.0 * X
        return np.where(wall_y > Y, 3.0, z)
    return zf, y1


def beams_beyond(geom, y_edge, drop_m):
    """Indices of the left beams that meet the lower level beyond lateral ``y_edge`` within 0.9 x the
    laser's range."""
    ang = geom.angles_rad
    near = geom.expected_range_flat(ang, drop_m) < 0.9 * geom.max_range_m
    return np.flatnonzero((geom.ground_lateral_m(ang) > y_edge + 0.05) & near)


def test_window_lines_match_polyfit():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.uniform(0.02, 0.4, size=30))
    z = rng.normal(0.0, 0.05, size=30)
    for k in (2, 4, 7):
        a, b, ym = _window_lines(y, z, k)
        for j in range(len(y) - k + 1):
            slope, icpt = np.polyfit(y[j : j + k], z[j : j + k], 1)
            assert b[j] == pytest.approx(slope, rel=1e-7, abs=1e-9)
            assert a[j] + b[j] * (0.7 - ym[j]) == pytest.approx(icpt + slope * 0.7, rel=1e-7, abs=1e-9)


GAP = pytest.mark.xfail(strict=True, reason="known gap (H10 report): a lip only ~0.4 cm above the threshold")


@pytest.mark.parametrize("seed", [0, 1, 2, pytest.param(3, marks=GAP), 4, 5])
def test_sideways_cut_ending_in_a_lip_is_a_drop_at_the_lip(seed):
    zf, y_lip = sideways_cut(0.105, 2.5, 0.044)
    obs = observe(zf, np.random.default_rng(seed), noise=0.005)
    assert obs.ground.roll_rad > math.radians(1.0)  # the fit follows the ramp: the case the line misses
    lip = [o for o in obs.negative if o.lateral_max_m > y_lip]
    assert len(lip) == 1 and lip[0].edge
    # the obstacle starts at the lip (the ramp itself is not a drop) and its depth is the lip's
    assert lip[0].lateral_min_m == pytest.approx(y_lip, abs=0.15)
    assert lip[0].height_m == pytest.approx(-0.044, abs=0.012)
    assert obs.den2.source == "measured" and obs.den2.y_m == pytest.approx(y_lip, abs=0.15)
    assert not [o for o in obs.negative if o.lateral_max_m < y_lip - 0.2]


@pytest.mark.parametrize("seed", range(4))
def test_smooth_1_in_12_sideways_ramp_without_lip_is_not_a_drop(seed):
    zf, _ = sideways_cut(0.15, 1.8, 0.0, y0=-0.5)
    obs = observe(zf, np.random.default_rng(seed), noise=0.01)
    assert obs.negative == ()


@pytest.mark.parametrize("lip", [0.05, 0.10, 0.15])
def test_lip_of_5_to_15_cm_after_a_cut_is_found_with_its_depth(lip):
    zf, y_lip = sideways_cut(0.08, 2.0, lip)
    obs = observe(zf, np.random.default_rng(11), noise=0.01)
    far = [o for o in obs.negative if o.lateral_max_m > y_lip]
    assert len(far) == 1 and far[0].edge
    assert -far[0].height_m == pytest.approx(lip, abs=0.015)
    assert obs.den2.source == "measured" and obs.den2.y_m == pytest.approx(y_lip, abs=0.15)


@pytest.mark.parametrize(("drop", "pitch_deg"), [
    (d, p) if (d, p) != (0.05, -2.0) else pytest.param(d, p, marks=pytest.mark.xfail(
        strict=True, reason="known gap (H10 report): 5 cm curb seen from 2° nose-down: first beams missed"))
    for d in (0.05, 0.10, 0.15) for p in (-2.0, 0.0, 2.0)])
def test_plain_curb_of_5_to_15_cm_is_found(drop, pitch_deg):
    def zf(X, Y):
        return np.where(Y < 0.9, 0.0, -drop) + 0.0 * X
    obs = observe(zf, np.random.default_rng(5), noise=0.01, pitch=math.radians(pitch_deg))
    assert obs.den2.source == "measured"
    assert obs.den2.y_m == pytest.approx(0.9, abs=0.05)
    assert obs.den2.drop_m == pytest.approx(drop, abs=0.015)
    beyond = beams_beyond(GEOM, 0.9 + 0.2 * abs(pitch_deg), drop)  # pitch moves the scan line
    neg = np.zeros(GEOM.num_beams, dtype=bool)
    for o in obs.negative:
        neg[o.first_beam : o.last_beam + 1] = True
    assert neg[beyond].all()

