"""The curb detector's run loops as numba kernels: the outward walk's search for the first edge
(:meth:`classic.perception.curbs.CurbDetector._side`) and the per-run figures of its obstacles
(:meth:`classic.perception.curbs.CurbDetector._obstacles`).

Only comparisons, ``abs``, ``min`` / ``max`` and one addition per run: the same values as the numpy code
they replace, bit for bit (kept as :func:`first_edge_run_reference` and :func:`run_stats_reference`;
tests/test_perception_kernels.py compares them on recorded and random scans). A scan has ~180 beams and
a handful of runs: the numpy code's few calls per run cost more in call overhead than in arithmetic.
"""

from __future__ import annotations

import numpy as np

from classic.perception.ground_fit import _run_bounds

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency (pyproject); the references still work
    numba = None


def _has_run(mask: np.ndarray, length: int) -> bool:
    """Whether a 1-D boolean array holds a run of at least ``length`` True values."""
    if length <= 1:
        return bool(mask.any())
    if len(mask) < length:
        return False
    cs = np.concatenate(([0], np.cumsum(mask)))
    return bool((cs[length:] - cs[:-length] == length).any())


def first_edge_run_reference(
    offlevel: np.ndarray, ground: np.ndarray, ay_land: np.ndarray, ay_haz: np.ndarray, resume_m: float, beams: int
) -> tuple[int, int]:
    """(first, last) positions of the first run of ``offlevel`` after which ``beams`` ground positions in a
    row lie within ``resume_m`` (m) of the run's widest ``ay_haz`` (their ``ay_land``); (-1, -1) if every
    run is followed by such ground (arrays in the walk's order, lateral distances |y| in m)."""
    s, e = _run_bounds(offlevel)
    for k, last in zip(s.tolist(), e.tolist(), strict=True):
        m = last + 1
        ok = ground[m:] & (ay_land[m:] <= ay_haz[k:m].max() + resume_m)
        if not _has_run(ok, beams):
            return k, last
    return -1, -1


def _first_edge_run(offlevel, ground, ay_land, ay_haz, resume_m, beams):  # pragma: no cover - compiled
    n = len(offlevel)
    need = max(beams, 1)
    k = 0
    while k < n:
        if not offlevel[k]:
            k += 1
            continue
        last = k
        while last + 1 < n and offlevel[last + 1]:
            last += 1
        widest = ay_haz[k]
        for t in range(k + 1, last + 1):  # np.max: NaN propagates
            v = ay_haz[t]
            if widest == widest and (v != v or v > widest):
                widest = v
        limit = widest + resume_m
        count = 0
        resumed = False
        for t in range(last + 1, n):
            if ground[t] and ay_land[t] <= limit:
                count += 1
                if count >= need:
                    resumed = True
                    break
            else:
                count = 0
        if not resumed:
            return k, last
        k = last + 1
    return -1, -1


def run_stats_reference(cls, sign, heights, r, expected, valid, ay, unknown):
    """Per run of ``cls == sign``: (first, last, nearest, extreme, jump, lateral min, lateral max, unknown)
    arrays. ``nearest``: the beam of the smallest |``ay``| (the first of equals); ``extreme``: the
    lowest (``sign`` < 0) or highest valid height (m; -inf when none is valid); ``jump``: the largest
    |r - expected| over valid beams (m; inf when none); ``unknown``: every beam of the run invalid."""
    s, e = _run_bounds(cls == sign)
    n = len(s)
    near, ext, jump = np.empty(n, np.int64), np.empty(n), np.empty(n)
    lo, hi, unk = np.empty(n), np.empty(n), np.empty(n, bool)
    for q, (a, b) in enumerate(zip(s.tolist(), e.tolist(), strict=True)):
        idx = slice(a, b + 1)
        y = ay[idx]
        near[q] = a + int(np.argmin(np.abs(y)))
        ok = valid[idx]
        hv = heights[idx][ok]
        ext[q] = (float(hv.min()) if sign < 0 else float(hv.max())) if len(hv) else -np.inf
        jumps = np.abs(r[idx] - expected[idx])[ok]
        jump[q] = float(jumps.max()) if len(jumps) else np.inf
        lo[q], hi[q], unk[q] = float(y.min()), float(y.max()), bool(unknown[idx].all())
    return s, e, near, ext, jump, lo, hi, unk


def _run_stats(cls, sign, heights, r, expected, valid, ay, unknown):  # pragma: no cover - compiled
    n = len(cls)
    runs = 0
    for t in range(n):
        if cls[t] == sign and (t == 0 or cls[t - 1] != sign):
            runs += 1
    first, last, near = np.empty(runs, np.int64), np.empty(runs, np.int64), np.empty(runs, np.int64)
    ext, jump = np.full(runs, -np.inf), np.full(runs, np.inf)
    lo, hi, unk = np.empty(runs), np.empty(runs), np.ones(runs, np.bool_)
    seen = np.zeros(runs, np.bool_)  # a valid beam met in the run
    q = -1
    for t in range(n):
        if cls[t] != sign:
            continue
        y = ay[t]
        if t == 0 or cls[t - 1] != sign:  # a run begins
            q += 1
            first[q], near[q], lo[q], hi[q] = t, t, y, y
        last[q] = t
        # np.argmin / np.min / np.max: the first NaN wins, else the first of equals
        a0 = abs(ay[near[q]])
        if a0 == a0 and (abs(y) != abs(y) or abs(y) < a0):
            near[q] = t
        if lo[q] == lo[q] and (y != y or y < lo[q]):
            lo[q] = y
        if hi[q] == hi[q] and (y != y or y > hi[q]):
            hi[q] = y
        if not unknown[t]:
            unk[q] = False
        if valid[t]:
            h = heights[t]
            d = abs(r[t] - expected[t])
            if not seen[q]:
                ext[q], jump[q], seen[q] = h, d, True
                continue
            e = ext[q]
            if e == e and (h != h or ((h < e) if sign < 0 else (h > e))):
                ext[q] = h
            j = jump[q]
            if j == j and (d != d or d > j):
                jump[q] = d
    return first, last, near, ext, jump, lo, hi, unk


_edge = None if numba is None else numba.njit(cache=True, error_model="numpy")(_first_edge_run)
_stats = None if numba is None else numba.njit(cache=True, error_model="numpy")(_run_stats)


def first_edge_run(offlevel, ground, ay_land, ay_haz, resume_m: float, beams: int) -> tuple[int, int]:
    """:func:`first_edge_run_reference`, compiled (module docstring)."""
    if _edge is None:  # pragma: no cover
        return first_edge_run_reference(offlevel, ground, ay_land, ay_haz, resume_m, beams)
    k, last = _edge(offlevel, ground, ay_land, ay_haz, float(resume_m), int(beams))
    return int(k), int(last)


def run_stats(cls, sign: int, heights, r, expected, valid, ay, unknown):
    """:func:`run_stats_reference`, compiled (module docstring)."""
    if _stats is None:  # pragma: no cover
        return run_stats_reference(cls, sign, heights, r, expected, valid, ay, unknown)
    return _stats(cls, np.int8(sign), heights, r, expected, valid, np.ascontiguousarray(ay), unknown)


__all__ = ["first_edge_run", "first_edge_run_reference", "run_stats", "run_stats_reference"]
