"""The curb detector's local step test (:func:`classic.perception.curb_steps.step_drops_reference`) as one
numba kernel: the same operations in the same order on the same float64 values (sliding sums by a
sequential cumulative sum, as ``np.cumsum``; no fused multiply-add, no fast-math), so the same marked
beams, depths and flag, bit for bit (tests/test_perception_kernels.py). A scan has ~180 beams: the
reference's ~100 whole-array numpy calls cost more in call overhead than in arithmetic.
Heights in metres, as the reference's; :func:`step_drops` is its drop-in replacement.
"""

from __future__ import annotations

import numpy as np

from classic.perception.conf import CurbConf
from classic.perception.curb_steps import step_drops_reference

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency (pyproject); the reference still works
    numba = None


def _wsum(x, k):  # pragma: no cover - compiled
    """Sums of every k consecutive values: c[k:] - c[:-k] of c = [0, cumsum(x)]."""
    c = np.empty(len(x) + 1)
    c[0] = 0.0
    for t in range(len(x)):
        c[t + 1] = c[t] + x[t]
    out = np.empty(len(x) - k + 1)
    for t in range(len(out)):
        out[t] = c[t + k] - c[t]
    return out


def _window_max(x, k, sign):  # pragma: no cover - compiled
    """np.maximum (sign 1) or np.minimum (sign -1) over every k consecutive values, NaN propagating."""
    out = np.empty(len(x) - k + 1)
    for t in range(len(out)):
        m = x[t]
        for s in range(1, k):
            v = x[t + s]
            if m == m and (v != v or (v > m if sign > 0 else v < m)):
                m = v
        out[t] = m
    return out


def _ahead(zc, zcc, idx, i90, k, tol, thr):  # pragma: no cover - compiled
    """:func:`classic.perception.curb_steps.ahead_windows`."""
    n = len(idx)
    out = np.zeros(n - k + 1, dtype=np.bool_)
    c = np.searchsorted(idx, i90)
    best, best_d = -1, 0
    for j in range(max(c - 1, 0), min(c + 1, n - 1) + 1):
        d = abs(idx[j] - i90)
        if best < 0 or d < best_d:
            best, best_d = j, d
    c = best
    if abs(idx[c] - i90) > 2:
        return out
    lo, hi = 0, n - 1
    for b in range(n - 1):
        smooth = abs(zc[b + 1] - zc[b]) < 0.5 * thr and idx[b + 1] - idx[b] == 1
        if not smooth:
            if b < c:
                lo = b + 1
            elif hi == n - 1 and b >= c:
                hi = b
                break
    if hi - lo + 1 < k:
        return out
    hmax = _window_max(zcc, k, 1)
    hmin = _window_max(zc, k, -1)
    for j in range(lo, hi - k + 2):
        out[j] = hmax[j] <= tol and hmin[j] >= -tol
    return out


def _step(z, z_chair, y, valid, i90, k, tol, thr, rise_thr):  # pragma: no cover - compiled
    """:func:`classic.perception.curb_steps.step_drops_reference`: (marked, level, below_chair)."""
    idx = np.flatnonzero(valid)
    marked = np.zeros(len(z), dtype=np.bool_)
    level = np.zeros(len(z))
    n = len(idx)
    if n < 2 * k:
        return marked, level, False
    zc, yc, zcc = z[idx], y[idx], z_chair[idx]
    ym = _wsum(yc, k) / k
    a = _wsum(zc, k) / k
    syy = _wsum(yc * yc, k) / k - ym * ym
    syz = _wsum(yc * zc, k) / k - ym * a
    bs = np.zeros(len(syz))
    for t in range(len(syz)):
        if syy[t] > 1e-12:
            bs[t] = syz[t] / syy[t]
    on_fit = _window_max(np.abs(zc), k, 1) <= tol
    on_chair = _window_max(np.abs(zcc), k, 1) <= tol
    ground = on_fit | on_chair | _ahead(zc, zcc, idx, i90, k, tol, thr)
    below_chair = False
    nb = n - k - (k - 1)  # breaks br = k - 1 .. n - k - 1, between compact br and br + 1
    if nb <= 0:
        return marked, level, below_chair
    for outward in (1, -1):
        up = np.zeros(n - 1, dtype=np.bool_)  # the lower surface ends between compact s and s + 1
        for s in range(n - 1):
            up[s] = idx[s + 1] - idx[s] > 1 or outward * (zc[s + 1] - zc[s]) >= rise_thr
        near = np.empty(nb)
        far = np.empty(nb)
        for h in range(nb):
            br = k - 1 + h
            if outward == 1:
                jn, jf, at = br - k + 1, br + 1, br
            else:
                jn, jf, at = br + 1, br - k + 1, br + 1
            ya = yc[at]
            near[h] = a[jn] + bs[jn] * (ya - ym[jn])
            far[h] = a[jf] + bs[jf] * (ya - ym[jf])
            if far[h] - near[h] >= rise_thr:
                up[br] = True
        for h in range(nb):
            br = k - 1 + h
            if outward == 1:
                jn, jf = br - k + 1, br + 1
                side = idx[br] >= i90
            else:
                jn, jf = br + 1, br - k + 1
                side = idx[br + 1] <= i90
            fall = outward * (zc[br] - zc[br + 1])
            hit = side and ground[jn] and near[h] - far[h] >= thr and fall >= 0.5 * thr and a[jn] - a[jf] >= 0.5 * thr
            if not hit:
                continue
            if on_chair[jn] and not on_fit[jn] and abs(far[h]) <= tol:
                below_chair = True
            first = br + 1 if outward == 1 else br  # B, compact
            if outward == 1:
                last = n - 1
                for s in range(first, n - 1):
                    if up[s]:
                        last = s
                        break
                lo, hi = first, last
            else:
                last = 0
                for s in range(first - 1, -1, -1):
                    if up[s]:
                        last = s + 1
                        break
                lo, hi = last, first
            for t in range(lo, hi + 1):
                beam = idx[t]
                if not marked[beam]:
                    marked[beam] = True
                    level[beam] = far[h] - near[h]
    return marked, level, below_chair


if numba is None:  # pragma: no cover
    _kernel = None
else:
    _jit = numba.njit(cache=True, error_model="numpy")
    _wsum, _window_max, _ahead = _jit(_wsum), _jit(_window_max), _jit(_ahead)
    _kernel = _jit(_step)


def step_drops(z: np.ndarray, z_chair: np.ndarray, y: np.ndarray, valid: np.ndarray, i90: int, conf: CurbConf):
    """:func:`classic.perception.curb_steps.step_drops_reference`, from the compiled kernel."""
    if _kernel is None:  # pragma: no cover
        return step_drops_reference(z, z_chair, y, valid, i90, conf)
    f = np.ascontiguousarray
    marked, level, below = _kernel(
        f(z, dtype=float),
        f(z_chair, dtype=float),
        f(y, dtype=float),
        f(valid, dtype=np.bool_),
        int(i90),
        int(conf.step_window),
        float(conf.ground_tolerance_m),
        float(conf.drop_threshold_m),
        float(conf.rise_threshold_m),
    )
    return marked, level, bool(below)


__all__ = ["step_drops"]
