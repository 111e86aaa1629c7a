"""FrontalDropDetector: curb-cut ramps (<= 1:12) never hold the chair, curb steps (>= 5 cm) do, holds release.

Scans are ray-cast on height fields (the tilted laser of classic.perception.scanner) and fed to the detector as the
controller does; the synthetic-offset tests replay a measured GroundFit sequence (city seed 1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from heightfield import cast_field

from classic.perception.conf import CurbConf
from classic.perception.curb_margins import FrontalDropDetector
from classic.perception.curbs import CurbDetector
from classic.perception.ground_fit import GroundFit
from classic.perception.scanner import ScannerGeometry
from classic.types import LaserScan

GEOM = ScannerGeometry()
EDGE_X = 5.0  # where the ramp or the step begins (m along the path)


def cast(zf, x: float, pitch: float = 0.0, yaw: float = 0.0, step: float = 0.01) -> np.ndarray:
    """Ranges (m) of the first hits of every beam on the height field zf(X, Y), axle at (x, 0) on it; no
    hit reads the max range."""
    z0 = float(zf(np.array(x), np.array(0.0)))
    r = cast_field(zf, x, yaw=yaw, pitch=pitch, z0=z0, geom=GEOM, step=step)
    return np.where(np.isfinite(r), np.minimum(r, GEOM.max_range_m), GEOM.max_range_m)


def drive(zf, xs, pitch_of=lambda x: 0.0, fd: FrontalDropDetector | None = None, noise: float = 0.003, seed: int = 0):
    """(offsets, states) of scans along the axle positions ``xs`` (Y = 0, heading +X)."""
    det, rng = CurbDetector(GEOM), np.random.default_rng(seed)
    fd = fd or FrontalDropDetector(GEOM)
    offsets, states = [], []
    for k, x in enumerate(xs):
        r = cast(zf, float(x), pitch=pitch_of(float(x)))
        r = np.minimum(r + rng.normal(0.0, noise, r.shape), GEOM.max_range_m)
        obs = det.detect(LaserScan(0.1 * k, GEOM.angles_rad, r, GEOM.max_range_m))
        offsets.append(obs.ground.offset_m)
        step = 0.0 if k == 0 else float(x - xs[k - 1])  # driven forward: path length = advance
        states.append(fd.update(obs.ground, step, 0.0, step))
    return np.array(offsets), states


def curb_cut(drop_m: float, run_m: float, half_width_m: float = 0.75):
    """A city crossing's curb cut (wheelenv.world.layout): from X = EDGE_X a ramp down ``drop_m`` over
    ``run_m`` as wide as the sidewalk; beside it (the cut verges) and beyond it the street (-drop_m)."""

    def zf(X, Y):
        ramp = -drop_m * np.clip((X - EDGE_X) / run_m, 0.0, 1.0)
        return np.where(X < EDGE_X, 0.0, np.where(np.abs(Y) <= half_width_m, ramp, -drop_m))

    return zf


def ramp_pitch(drop_m: float, run_m: float, wheelbase_m: float = 0.5):
    """The chair's nose-down pitch (rad, REP-103 +): axle at x, castors ``wheelbase_m`` ahead on the ramp."""
    zf = curb_cut(drop_m, run_m)
    return lambda x: math.atan2(float(zf(np.array(x), 0.0) - zf(np.array(x + wheelbase_m), 0.0)), wheelbase_m)


def old_rule() -> FrontalDropDetector:
    """The detector without the abruptness test (every fall counts as fast): the behaviour before."""
    fd = FrontalDropDetector(GEOM)
    fd.ramp_slope_max = 1e-9
    return fd


def test_step_rate_matches_the_scan_line_on_a_slope():
    """Finite check of m tan α / (tan α - m): the offset fall per metre of travel on a long 1:12 slope."""
    fd = FrontalDropDetector(GEOM)
    fd.ramp_slope_max = 1.0 / 12.0
    zf = lambda X, Y: -np.clip(X - 3.0, 0.0, None) / 12.0 + 0.0 * Y  # noqa: E731
    xs = np.arange(0.0, 3.0, 0.1)  # the axle stays level, the scan line runs down the slope
    offsets, _ = drive(zf, xs, noise=0.0)
    on = (xs + fd.look_ahead_m > 3.3) & (xs + fd.look_ahead_m < 4.4)  # to -0.1 m (the fit gives up lower)
    slope = -np.polyfit(xs[on], offsets[on], 1)[0]
    assert slope == pytest.approx(fd.step_rate_per_m, rel=0.03)
    assert FrontalDropDetector(GEOM).step_rate_per_m == pytest.approx(
        (1 / 8) * 0.25 / math.sqrt(1 - 0.25**2) / (0.25 / math.sqrt(1 - 0.25**2) - 1 / 8)
    )


@pytest.mark.parametrize("drop_m, run_m", [(0.096, 1.2), (0.08, 0.96), (0.12, 1.44), (0.15, 1.8)])
def test_curb_cut_ramps_up_to_1_in_12_never_hold(drop_m, run_m):
    """City seed 1's curb cut (9.6 cm over 1.2 m, sides cut to the street) held the chair 58 s: the fit
    slides down the ramp, then jumps to the street. Ramps <= 1:12 must not hold; the old rule did."""
    xs = np.arange(2.0, EDGE_X + run_m + 1.0, 0.085)  # 0.85 m/s at 10 Hz, down the ramp to the street
    offsets, states = drive(curb_cut(drop_m, run_m), xs, ramp_pitch(drop_m, run_m))
    assert offsets.min() < -drop_m + 0.02  # the scan line did reach the street level
    assert not any(s.active for s in states)
    _, old = drive(curb_cut(drop_m, run_m), xs, ramp_pitch(drop_m, run_m), fd=old_rule())
    assert any(s.active for s in old)


@pytest.mark.parametrize("drop_m", [0.05, 0.08, 0.12, 0.15])
@pytest.mark.parametrize("speed_m", [0.04, 0.085])
def test_curb_steps_ahead_still_hold(drop_m, speed_m):
    """A curb across the path (no cut: a step down to the street, ahead and at the sides) is flagged on
    the first scan beyond it, with the distance bound covering the true distance."""
    zf = lambda X, Y: np.where(X < EDGE_X, 0.0, -drop_m) + 0.0 * Y  # noqa: E731
    fd = FrontalDropDetector(GEOM)
    xs = np.arange(1.0, EDGE_X - 1.2, speed_m)
    _, states = drive(zf, xs, fd=fd)
    first = next(k for k, s in enumerate(states) if s.active)
    assert xs[first - 1] + fd.look_ahead_m < EDGE_X <= xs[first] + fd.look_ahead_m + 0.02
    assert EDGE_X - xs[first] <= states[first].distance_m + 0.02
    assert all(s.active for s in states[first:])  # held while the chair stays short of the edge
    assert states[first].drop_m == pytest.approx(drop_m, abs=0.015)


def test_curb_cut_that_ends_in_a_step_still_holds():
    """A ramp that stops 6 cm above the street (a badly built cut): the fall to the street is a step."""

    def zf(X, Y):
        return np.where(X < EDGE_X, 0.0, np.where(X < EDGE_X + 0.6, -(X - EDGE_X) / 12.0, -0.11)) + 0.0 * Y

    xs = np.arange(1.0, 4.0, 0.085)
    _, states = drive(zf, xs)
    first = next(k for k, s in enumerate(states) if s.active)
    t = math.tan(GEOM.tilt_rad)
    seen_at = EDGE_X + 0.6 * (t - 1 / 12) / t  # the scan line slides down the ramp: it reaches the step early
    assert seen_at - 0.09 <= xs[first] + FrontalDropDetector(GEOM).look_ahead_m <= seen_at + 0.09
    assert all(s.active for s in states[first:])


def test_steep_ramp_hold_releases_once_the_chair_pitches_onto_it():
    """A 1:6 ramp is flagged like a step (too steep to tell); creeping on (the hold allows it up to the
    bound, which lies beyond the ramp's top) the chair pitches onto the slope it saw: the hold ends
    while the chair is on the ramp, not only once it sees its own level again."""
    drop, run = 0.12, 0.72
    zf = curb_cut(drop, run)
    pitch = ramp_pitch(drop, run)
    fd = FrontalDropDetector(GEOM)
    xs = np.concatenate([np.arange(1.0, 3.0, 0.085), np.arange(3.0, EDGE_X + 0.3, 0.02)])
    offsets, states = drive(zf, xs, pitch, fd=fd)
    first = next(k for k, s in enumerate(states) if s.active)
    assert xs[first] < EDGE_X - 2.0  # flagged from afar
    released = next(k for k in range(first, len(xs)) if not states[k].active)
    assert EDGE_X - 0.5 < xs[released] < EDGE_X  # released with the castors (0.5 m ahead) on the ramp
    assert offsets[released] < -CurbConf().drop_threshold_m  # before the chair's level was seen again
    assert not any(s.active for s in states[released:])


def test_real_curb_hold_does_not_release_while_creeping_up_to_it():
    """Short of a real 12 cm curb the chair stays level however slowly it creeps: the hold stays."""
    zf = lambda X, Y: np.where(X < EDGE_X, 0.0, -0.12) + 0.0 * Y  # noqa: E731
    xs = np.concatenate([np.arange(1.0, 3.0, 0.085), np.arange(3.0, EDGE_X - 0.35, 0.01)])
    _, states = drive(zf, xs)
    first = next(k for k, s in enumerate(states) if s.active)
    assert all(s.active for s in states[first:])


def _fit(z: float) -> GroundFit:
    return GroundFit(0.0, 1.8, 0.0, 0.0, 0.45, z, 100, 0.004, "fit")


# city seed 1, classical, t = 101.3-102.5 s: the fitted offsets (m) going down the curb cut, 0.085 m apart
CITY1_OFFSETS = (
    0.0,
    -0.002,
    -0.011,
    -0.021,
    -0.031,
    -0.040,
    -0.050,
    -0.060,
    -0.070,
    -0.096,
    -0.092,
    -0.095,
    -0.096,
    -0.096,
)


def test_measured_curb_cut_offsets_do_not_hold_but_a_step_does():
    fd = FrontalDropDetector(GEOM)
    for _ in range(20):
        fd.update(_fit(0.0), 0.085, 0.0, 0.085)
    assert not any(fd.update(_fit(z), 0.085, 0.0, 0.085).active for z in CITY1_OFFSETS)
    old = old_rule()
    assert any(old.update(_fit(z), 0.085, 0.0, 0.085).active for z in (0.0,) * 20 + CITY1_OFFSETS)
    for split in ((-0.05,), (-0.025, -0.05)):  # a 5 cm step seen in one scan, or over two
        fd = FrontalDropDetector(GEOM)
        for _ in range(20):
            fd.update(_fit(0.0), 0.085, 0.0, 0.085)
        assert [fd.update(_fit(z), 0.085, 0.0, 0.085).active for z in split][-1]
    fd = FrontalDropDetector(GEOM)  # up a ramp (offset up to +0.1), level on its top, then a 5 cm curb
    ups = tuple(0.01 * k for k in range(11)) + (0.0,) * 8
    assert not any(fd.update(_fit(z), 0.085, 0.0, 0.085).active for z in ups)
    assert fd.update(_fit(-0.05), 0.085, 0.0, 0.085).active
    fd = FrontalDropDetector(GEOM)  # no history at all (just reset): a fall counts as a step
    assert not fd.update(_fit(-0.01), 0.0, 0.0, 0.0).active
    assert fd.update(_fit(-0.08), 0.08, 0.0, 0.08).active
