"""The compiled kernels of the perception stage against the numpy code they replaced (kept as the
reference): the same values, bit for bit, on random points and on noisy scans of random sidewalks."""

from __future__ import annotations

import numpy as np
import pytest
from test_curbs import GEOM, _random_sidewalk, cast, scan_of

import classic.perception.ground_fit as ground_fit
from classic.perception.curbs import CurbDetector
from classic.perception.pair_lines import pair_lines, pair_lines_reference


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values, NaN where NaN (of either sign: no comparison sees it), the same sign of every zero."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
        return False
    number = ~np.isnan(a)
    return np.array_equal(np.signbit(a[number]), np.signbit(b[number]))


def _scan_plane_points(rng, n):
    """ROI-like in-plane points (u forward-down, v lateral; m): ground near 1.8 m, noise, a drop, outliers,
    repeated points (a zero-length pair) and a point at the origin."""
    beta = np.radians(np.linspace(-30.0, 30.0, n))
    r = GEOM.reference_range_m / np.cos(beta) * (1.0 + rng.normal(0.0, 0.01, n))
    r[rng.random(n) < 0.2] *= rng.uniform(0.3, 1.6)
    P = np.column_stack([r * np.cos(beta), r * np.sin(beta)])
    P[3] = P[2]
    P[-1] = 0.0
    return P


@pytest.mark.parametrize("seed", range(6))
def test_pair_lines_match_the_numpy_reference_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    P = _scan_plane_points(rng, int(rng.integers(20, 70)))
    i, j = np.triu_indices(len(P), k=1)
    fast, ref = pair_lines(P, i, j, GEOM), pair_lines_reference(P, i, j, GEOM)
    assert all(_same_bits(a, b) for a, b in zip(fast, ref, strict=True))


def test_pair_lines_of_no_pairs_are_empty():
    P = _scan_plane_points(np.random.default_rng(0), 10)
    empty = np.zeros(0, dtype=np.int64)
    assert all(len(x) == 0 for x in pair_lines(P, empty, empty, GEOM))


def test_curb_detection_with_the_kernel_equals_the_reference(monkeypatch):
    rng = np.random.default_rng(5)
    scans = []
    for k in range(40):
        sw, pose = _random_sidewalk(rng)
        scans.append(scan_of(cast(sw, **pose), rng, 0.01 * (k % 3), t_s=0.1 * k))
    fast = [CurbDetector(GEOM).detect(s) for s in scans]
    monkeypatch.setattr(ground_fit, "pair_lines", pair_lines_reference)
    ref = [CurbDetector(GEOM).detect(s) for s in scans]
    for a, b in zip(fast, ref, strict=True):
        assert repr(a) == repr(b) and _same_bits(a.heights_m, b.heights_m)
