"""The compiled kernels of the perception stage against the numpy code they replaced (kept as the
reference): the same values, bit for bit (the MSAC costs to rounding: BLAS sums in another order), on
random points and on noisy scans of random sidewalks."""

from __future__ import annotations

import numpy as np
import pytest
from test_curbs import GEOM, _random_sidewalk, cast, scan_of

import classic.perception.curbs as curbs
import classic.perception.ground_fit as ground_fit
import classic.perception.ground_kernel as ground_kernel
from classic.perception.conf import CurbConf
from classic.perception.curb_steps import step_drops_reference
from classic.perception.curbs import CurbDetector
from classic.perception.edge_kernel import first_edge_run, first_edge_run_reference, run_stats, run_stats_reference
from classic.perception.pair_lines import pair_lines, pair_lines_reference
from classic.perception.step_kernel import step_drops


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
    with np.errstate(divide="ignore", invalid="ignore"):  # the zero-length pair: 0 / 0 in both
        fast, ref = pair_lines(P, i, j, GEOM), pair_lines_reference(P, i, j, GEOM)
    assert all(_same_bits(a, b) for a, b in zip(fast, ref, strict=True))


def test_pair_lines_of_no_pairs_are_empty():
    P = _scan_plane_points(np.random.default_rng(0), 10)
    empty = np.zeros(0, dtype=np.int64)
    assert all(len(x) == 0 for x in pair_lines(P, empty, empty, GEOM))


def _scan_and_line(rng, n):
    """In-plane points (m) with invalid beams and a candidate line (ψ rad, D m, H m) near the ground."""
    P = _scan_plane_points(rng, n)
    valid = rng.random(n) > rng.choice([0.0, 0.1, 0.4])
    psi = rng.normal(0.0, 0.05)
    dist = GEOM.reference_range_m * rng.uniform(0.97, 1.03)
    H = GEOM.line_attitude_float(psi, dist)[2]
    return P, valid, psi, dist, H


@pytest.mark.parametrize("seed", range(4))
def test_refine_pass_matches_the_numpy_reference_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    kept = 0
    for _ in range(200):
        P, valid, psi, dist, H = _scan_and_line(rng, int(rng.choice([181, 60, 7])))
        tol = rng.choice([0.002, 0.01, 0.03])
        args = (P[:, 0], P[:, 1], valid, psi, dist, H, tol, 0.03)
        ref = ground_fit._refine_reference(*args)
        fast = ground_kernel.refine_pass(P[:, 0], P[:, 1], valid, np.cos(psi), np.sin(psi), dist, H, tol, 0.03)
        assert np.array_equal(fast[0], ref[0]) and fast[1] == ref[1] and _same_bits(fast[2], ref[2])
        kept += 0 < ref[1] < valid.sum()
    assert kept > 50  # the cases compared include runs split by outliers and gaps


@pytest.mark.parametrize("seed", range(4))
def test_msac_costs_match_the_numpy_reference_to_rounding(seed):
    rng = np.random.default_rng(seed)
    conf = CurbConf()
    for _ in range(50):
        P, _, _, _, _ = _scan_and_line(rng, int(rng.integers(20, 181)))
        i, j = np.triu_indices(len(P), k=max(2, len(P) // 8))
        with np.errstate(divide="ignore", invalid="ignore"):
            nx, ny, dist, pitch, roll, H = pair_lines(P, i, j, GEOM)
        ok = (dist > H) & np.isfinite(pitch)
        nx, ny, dist, H, pitch, roll = nx[ok], ny[ok], dist[ok], H[ok], pitch[ok], roll[ok]
        prior = (pitch / conf.max_pitch_rad) ** 2 + (roll / conf.max_roll_rad) ** 2
        w = np.exp(-0.5 * (P[:, 1] / conf.fit_sigma_m) ** 2)
        data = ground_fit._FitData(P, P[np.abs(P[:, 1]) <= 0.45], w, 0.7)
        ref = ground_fit._msac_costs_reference(data, nx, ny, dist, H, prior, conf)
        tol = conf.ground_tolerance_m
        fast = ground_kernel.msac_costs(data.P, data.Pc, w, nx, ny, dist, H, prior, tol, tol**2, 0.7, conf.resume_beams)
        assert np.array_equal(np.isinf(fast), np.isinf(ref))
        np.testing.assert_allclose(fast[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-12, atol=0.0)


def _step_inputs(rng, n=181):
    """Heights above the fit and the chair's plane (m) with steps up and down, a ramp, noise; lateral
    positions; returns with gaps (invalid beams): what the step test sees."""
    z = np.cumsum(rng.choice([-0.06, 0.05, -0.1], n) * (rng.random(n) < 0.08))
    z = z + np.linspace(0.0, rng.uniform(-0.1, 0.1), n) + rng.normal(0.0, rng.choice([0.0, 0.003, 0.01]), n)
    z_chair = z + rng.choice([0.0, rng.uniform(-0.1, 0.1)])
    if rng.random() < 0.3:  # the chair's level 5 cm above the fitted ground, which the sides step down to
        band = np.abs(np.arange(n) - n // 2) < rng.integers(5, 40)
        z = np.where(band, 0.05, 0.0) + rng.normal(0.0, 0.002, n)
        z_chair = z - 0.05
    y = np.tan(np.radians(np.linspace(-60.0, 60.0, n))) * 1.8 + rng.normal(0.0, 0.01, n)
    valid = rng.random(n) > rng.choice([0.0, 0.05, 0.3])
    z, z_chair = np.where(valid, z, np.nan), np.where(valid, z_chair, np.nan)
    return z, z_chair, y, valid, int(rng.integers(n // 2 - 3, n // 2 + 4))


@pytest.mark.parametrize("window", [2, 4, 6])
def test_step_drops_kernel_matches_the_numpy_reference_bit_for_bit(window):
    rng = np.random.default_rng(window)
    conf = CurbConf(step_window=window)
    marked_any = below_any = 0
    for _ in range(300):
        args = _step_inputs(rng, int(rng.choice([181, 40, 2 * window, 2 * window - 1])))
        m1, l1, b1 = step_drops(*args, conf)
        m2, l2, b2 = step_drops_reference(*args, conf)
        assert np.array_equal(m1, m2) and _same_bits(l1, l2) and b1 == b2
        marked_any += bool(m1.any())
        below_any += b1
    assert marked_any > 40 and below_any > 20  # the cases compared include drops found and the chair's level


def test_curb_detection_with_the_kernels_equals_the_references(monkeypatch):
    rng = np.random.default_rng(5)
    scans = []
    for k in range(40):
        sw, pose = _random_sidewalk(rng)
        scans.append(scan_of(cast(sw, **pose), rng, 0.01 * (k % 3), t_s=0.1 * k))
    fast = [CurbDetector(GEOM).detect(s) for s in scans]
    monkeypatch.setattr(ground_fit, "pair_lines", pair_lines_reference)
    monkeypatch.setattr(ground_kernel, "available", False)
    monkeypatch.setattr(curbs, "step_drops", step_drops_reference)
    monkeypatch.setattr(curbs, "first_edge_run", first_edge_run_reference)
    monkeypatch.setattr(curbs, "run_stats", run_stats_reference)
    ref = [CurbDetector(GEOM).detect(s) for s in scans]
    for a, b in zip(fast, ref, strict=True):
        assert repr(a) == repr(b) and _same_bits(a.heights_m, b.heights_m)


def _run_inputs(rng, n):
    """A scan's beam classes (0 ground, ±1 off-level, 2 unknown) in runs, heights and lateral distances
    (m) with invalid beams, NaN in a few, and infinite expected ranges."""
    cls = np.repeat(rng.choice([-1, 0, 1, 2], size=n), rng.integers(1, 6, size=n))[:n].astype(np.int8)
    valid = rng.random(n) > rng.choice([0.0, 0.1, 0.5, 1.0])
    heights = np.where(valid, rng.normal(0.0, 0.1, n), np.nan)
    r = rng.uniform(0.5, 4.0, n)
    expected = np.where(rng.random(n) < 0.05, np.inf, rng.uniform(1.0, 3.0, n))
    ay = rng.normal(0.0, 1.0, n)
    ay[rng.random(n) < 0.1] = 0.0  # ties for the nearest beam
    if rng.random() < 0.2:
        ay[rng.integers(n)] = np.nan
        heights[rng.integers(n)] = np.nan  # a NaN height on a valid beam: min / max propagate it
    unknown = ~valid & (rng.random(n) < 0.5)
    return cls, heights, r, expected, valid, ay, unknown


@pytest.mark.parametrize("seed", range(4))
def test_edge_kernels_match_the_numpy_references_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    found = resumed = runs = 0
    for _ in range(300):
        n = int(rng.choice([181, 30, 3, 1]))
        cls, heights, r, expected, valid, ay, unknown = _run_inputs(rng, n)
        for sign in (-1, 1):
            fast = run_stats(cls, sign, heights, r, expected, valid, ay, unknown)
            ref = run_stats_reference(cls, sign, heights, r, expected, valid, ay, unknown)
            assert all(_same_bits(a, b) for a, b in zip(fast, ref, strict=True))
            runs += len(fast[0])
        off, ground = (cls == -1) | (cls == 1), cls == 0
        ay_land, ay_haz = np.abs(rng.normal(0.0, 1.0, n)), np.abs(ay)
        for beams in (0, 1, 3):
            args = (off, ground, ay_land, ay_haz, float(rng.uniform(0.0, 1.0)), beams)
            k = first_edge_run(*args)
            assert k == first_edge_run_reference(*args)
            found += k[0] >= 0
            resumed += off.any() and k[0] < 0
    assert runs > 1000 and found > 100 and resumed > 50  # both outcomes of the walk compared
