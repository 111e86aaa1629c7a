"""classic.perception.curbs' local step test (a drop the global ground line misses) on ray-marched height fields.

The regression scene is the bench's last missed drop-off (seed 0): the chair on flat sidewalk, its scan
line on a curb cut falling sideways (~10 cm over 2.5 m) that ends in a 4.4 cm lip to the street. The
ground fit follows the ramp (a roll of ~2°), from which the street reads as level or even above it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from heightfield import cast_field

from classic.perception.conf import CurbConf
from classic.perception.curb_steps import window_lines
from classic.perception.curbs import CurbDetector
from classic.perception.scanner import ScannerGeometry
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
        a, b, ym = window_lines(y, z, k)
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
    """The ramp (down to Y = 1.3) is not a drop. The street beyond it, 15 cm below the chair, the fit
    (rolled along the ramp) reads as rising: not a wall (no obstacle rises from below the chair's
    plane) but a negative obstacle of the street's depth."""
    zf, y_low = sideways_cut(0.15, 1.8, 0.0, y0=-0.5)
    obs = observe(zf, np.random.default_rng(seed), noise=0.01)
    assert not [o for o in obs.negative if o.lateral_min_m < y_low + 0.1]
    assert not [o for o in obs.positive if o.lateral_max_m > 0.0]
    street = [o for o in obs.negative if o.lateral_min_m > y_low]
    assert len(street) == 1 and street[0].height_m == pytest.approx(-0.15, abs=0.02)


@pytest.mark.parametrize("lip", [0.05, 0.10, 0.15])
def test_lip_of_5_to_15_cm_after_a_cut_is_found_with_its_depth(lip):
    zf, y_lip = sideways_cut(0.08, 2.0, lip)
    obs = observe(zf, np.random.default_rng(11), noise=0.01)
    far = [o for o in obs.negative if o.lateral_max_m > y_lip]
    assert len(far) == 1 and far[0].edge
    assert -far[0].height_m == pytest.approx(lip, abs=0.015)
    assert obs.den2.source == "measured" and obs.den2.y_m == pytest.approx(y_lip, abs=0.15)


@pytest.mark.parametrize(
    ("drop", "pitch_deg"),
    [
        (d, p)
        if (d, p) != (0.05, -2.0)
        else pytest.param(
            d,
            p,
            marks=pytest.mark.xfail(
                strict=True, reason="known gap (H10 report): 5 cm curb seen from 2° nose-down: first beams missed"
            ),
        )
        for d in (0.05, 0.10, 0.15)
        for p in (-2.0, 0.0, 2.0)
    ],
)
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


def _negative_mask(obs):
    neg = np.zeros(GEOM.num_beams, dtype=bool)
    for o in obs.negative:
        neg[o.first_beam : o.last_beam + 1] = True
    return neg


def frontal_curb_beside_a_box(drop_m=0.10):
    """A frontal curb 2.2 m ahead (the street ``drop_m`` below beyond it), a sidewalk strip continuing at
    the chair's level at 0.8 < Y < 1.2, a 25 cm box just before the curb at -0.1 < Y < 0.45: the scan
    line meets the street right of the box, the box, the strip, the street again."""

    def zf(X, Y):
        z = np.where(X < 2.2, 0.0, -drop_m)
        z = np.where((Y > 0.8) & (Y < 1.2) & (X < 4.0), 0.0, z)
        return np.where((Y > -0.1) & (Y < 0.45) & (X > 1.7) & (X < 2.2), 0.25, z)

    return zf


@pytest.mark.parametrize("seed", range(3))
def test_chair_level_stepping_down_onto_the_fitted_ground_makes_that_ground_a_drop(seed):
    obs = observe(frontal_curb_beside_a_box(), np.random.default_rng(seed), noise=0.01)
    # the fit takes the street for the ground (the curb ahead absorbed as a nose-up pitch) ...
    assert obs.ground.offset_m == pytest.approx(-0.10, abs=0.01)
    assert obs.ground.pitch_rad < -math.radians(1.5)
    # ... so the street right of the box is level with the fit and no step leads to it from the
    # chair's level (the box's top is not ground): only the second rule marks it, with its depth
    r = cast_field(frontal_curb_beside_a_box(), 0.0, geom=GEOM)
    y = GEOM.points_body(GEOM.angles_rad, r)[:, 1]
    street_right = np.flatnonzero(np.isfinite(r) & (r < 0.9 * GEOM.max_range_m) & (y < -0.15))
    assert len(street_right) > 40
    assert _negative_mask(obs)[street_right].all()
    right = [o for o in obs.negative if o.lateral_max_m < 0.0]
    assert len(right) == 1 and right[0].height_m == pytest.approx(-0.10, abs=0.015)
    # the strip at the chair's level is not a drop
    strip = np.flatnonzero(np.isfinite(r) & (y > 0.85) & (y < 1.15))
    assert len(strip) >= 3 and not _negative_mask(obs)[strip].any()


def narrow_curb_cut(drop_m=0.15):
    """A 2 m wide sidewalk (|Y| < 1, the street ``drop_m`` below on both sides and beyond X = 2.6) with a
    1.2 m wide curb cut (|Y| < 0.6, vertical sides) ramping 1:12 from X = 0.8 down to the street."""

    def zf(X, Y):
        z = np.where(X < 2.6, 0.0, -drop_m)
        ramp = -drop_m * np.clip((X - 0.8) / 1.8, 0.0, 1.0)
        z = np.where(np.abs(Y) < 0.6, ramp, z)
        return np.where(np.abs(Y) > 1.0, -drop_m, z)

    return zf


@pytest.mark.parametrize("seed", range(3))
def test_narrow_curb_cut_ahead_is_not_a_drop_but_the_street_beside_the_sidewalk_is(seed):
    """The chair at the top of the cut heading to the street: the fit takes the cut's surface (~14 cm
    below the chair, the widest level) and the chair's level (the sidewalk's sides) steps down outward
    onto the street, also on the fitted level. The second rule would mark the cut too; it does not
    apply when the fitted ground is straight ahead (curb cut or frontal curb, FrontalDropDetector's case)."""
    obs = observe(narrow_curb_cut(), np.random.default_rng(seed), noise=0.01)
    assert obs.ground.offset_m < -0.12  # the cut surface is the fitted ground
    r = cast_field(narrow_curb_cut(), 0.0, geom=GEOM)
    y = GEOM.points_body(GEOM.angles_rad, r)[:, 1]
    ok = np.isfinite(r) & (r < 0.9 * GEOM.max_range_m)
    neg = _negative_mask(obs)
    assert not neg[ok & (np.abs(y) < 0.55)].any()
    outside = ok & (np.abs(y) > 1.1)
    assert outside.sum() > 40 and neg[outside].all()


def diagonal_cut_with_a_side_lip(lip_m):
    """Bench seed 2's missed scene: level sidewalk under the chair (X < 1.6), then no level ground in the
    scan: a steep cut falling leftward from 5 cm below the chair at Y = -0.2 to the street (22 cm below)
    at Y = 0.8, and right of it the street ``lip_m`` below the cut's high side (a vertical lip)."""

    def zf(X, Y):
        ramp = -0.05 - 0.17 * np.clip((Y + 0.2) / 1.0, 0.0, 1.0)
        z = np.where(Y < -0.2, -0.05 - lip_m, ramp)
        return np.where(X < 1.6, 0.0, z)

    return zf


@pytest.mark.parametrize("lip", [0.08, 0.12, 0.17])
def test_lip_beside_the_surface_straight_ahead_is_a_drop(lip):
    """The third reference level: neither the chair's level nor the fitted one (a compromise pitched
    3-4° through the street) is seen beside the lip; the cut straight ahead is, and the lip falls from it."""
    obs = observe(diagonal_cut_with_a_side_lip(lip), np.random.default_rng(7), noise=0.01)
    assert obs.ground.pitch_rad < -math.radians(2.0)
    r = cast_field(diagonal_cut_with_a_side_lip(lip), 0.0, geom=GEOM)
    y = GEOM.points_body(GEOM.angles_rad, r)[:, 1]
    ok = np.isfinite(r) & (r < 0.9 * GEOM.max_range_m)
    neg = _negative_mask(obs)
    assert neg[ok & (y < -0.3)].all()
    assert not neg[ok & (y > -0.15) & (y < 0.5)].any()  # the cut itself is not a drop
    right = [o for o in obs.negative if o.lateral_max_m < 0.0]
    assert len(right) == 1 and right[0].height_m <= -conf_threshold()


def conf_threshold():
    return CurbConf().drop_threshold_m


# bench seed 5's laser: 0.45 m high, tilted 13.39° (1.94 m reference ray)
GEOM5 = ScannerGeometry(tilt_rad=math.radians(13.39))


def cut_falling_into_the_street(street_m=0.24, y_low=-2.0, y_high=0.5):
    """Bench seed 5's missed scene: level sidewalk under the chair (X < 1.2), then a curb cut falling
    rightward from the chair's level at Y = ``y_high`` to the street (``street_m`` below) at ``y_low``
    with no lip, the street beyond it; left of the cut a vertical lip down to the street."""
    slope = street_m / (y_high - y_low)

    def zf(X, Y):
        z = np.where(y_low > Y, -street_m, np.where(y_high > Y, -slope * (y_high - Y), -street_m))
        return np.where(X < 1.2, 0.0, z)

    return zf


@pytest.mark.parametrize("seed", range(3))
def test_street_below_the_chair_beyond_a_rolled_fit_is_a_drop_not_a_wall(seed):
    """The fit follows the cut (rolled ~-5°: the widest level in the scan), from which the street beyond
    the cut's low side reads as rising ground, a "wall". It lies far below the chair's own plane: no
    obstacle rises from below the ground the chair stands on, so it is a negative obstacle."""
    zf = cut_falling_into_the_street()
    obs = observe(zf, np.random.default_rng(seed), noise=0.01, geom=GEOM5)
    assert obs.ground.roll_rad < -math.radians(3.0)  # the fit through the cut: the case the line misses
    r = cast_field(zf, 0.0, geom=GEOM5)
    pts = GEOM5.points_body(GEOM5.angles_rad, r)
    ok = np.isfinite(r) & (r < 0.9 * GEOM5.max_range_m)
    # the street where it lies >= 4 cm above the cut's line extended (Y < -2.42; 0.1 m spare)
    street_right = np.flatnonzero(ok & (pts[:, 1] < -2.52))
    assert len(street_right) > 15
    neg = _negative_mask(obs)  # same beam count as GEOM's
    assert neg[street_right].all()
    assert not [o for o in obs.positive if o.lateral_max_m < -2.0]
    right = [o for o in obs.negative if o.lateral_max_m < -2.0]
    # its depth is the street's below the chair's plane
    assert len(right) == 1 and right[0].height_m == pytest.approx(-0.24, abs=0.03)
    assert right[0].lateral_max_m > -2.6  # its near end is the street's, near the cut's low end
    # the cut itself (above the street, within 4 cm of the chair's level near the centre) is not a drop
    cut = np.flatnonzero(ok & (pts[:, 1] > -0.3) & (pts[:, 1] < 0.4))
    assert len(cut) > 10 and not neg[cut].any()


def test_window_extreme_equals_the_sliding_window_reduction():
    from classic.perception.curb_steps import window_extreme

    rng = np.random.default_rng(9)
    win = np.lib.stride_tricks.sliding_window_view
    for n, k in ((5, 5), (12, 1), (181, 4), (181, 7)):
        x = rng.normal(0.0, 0.05, n)
        x[rng.integers(0, n, 3)] = np.nan  # NaN propagates in both
        np.testing.assert_array_equal(window_extreme(x, k), win(x, k).max(axis=1))
        np.testing.assert_array_equal(window_extreme(x, k, np.minimum), win(x, k).min(axis=1))
