"""Local step test and lower-ground rules of the curb detector (App. C.2.3, used by :mod:`classic.perception.curbs`).

Heights are in metres: ``z`` above the fitted ground (:func:`classic.perception.ground_fit.fit_ground`), ``z_chair``
above the chair's own plane (the level chair's ground line from the mount's height and tilt); ``y`` is
the beams' lateral position (m, body y). Thresholds are those of :class:`classic.perception.curbs.CurbConf`.

- Step test (:func:`step_drops_reference`; compiled: :func:`classic.perception.step_kernel.step_drops`):
  a fall of >= ``drop_threshold_m`` (4 cm) between neighbouring beams,
  measured at the edge's lateral position between the lines fitted to ``step_window`` beams on each side
  (:func:`window_lines`), from sidewalk-level ground (fitted level, the chair's level, or the smooth
  surface straight ahead, :func:`ahead_windows`) marks the surface beyond a negative obstacle up to the
  next rise of ``rise_threshold_m`` (4 cm) or missing return (§C.2.3 "R2 > R" at an edge).
- Lower ground (:func:`sunk_below_chair`): a beam >= ``rise_threshold_m`` above the fitted ground but
  >= ``sunk_threshold_m`` (8 cm) below the chair's plane is a negative obstacle, not a wall.
- Fitted ground below the chair (:func:`fitted_ground_below_chair`): when the chair's own level steps
  down onto the fitted ground, that ground (>= ``drop_threshold_m`` below the chair's plane) is a drop,
  unless it lies straight ahead.
- Ground ahead (:func:`ahead_on_fit`): whether the beams within 2 of 90° lie within
  ``ground_tolerance_m`` (2 cm) of the fitted ground.
"""

from __future__ import annotations

import numpy as np

from classic.perception.conf import CurbConf
from classic.perception.ground_fit import _run_bounds


def window_extreme(x: np.ndarray, k: int, ufunc=np.maximum) -> np.ndarray:
    """The max (``ufunc`` np.maximum) or min (np.minimum) of every ``k`` consecutive values: length
    n - k + 1, the same values as ``sliding_window_view(x, k).max(axis=1)`` (tested), in k - 1 whole-array
    operations instead of a strided view's reduction (several times faster on a scan's ~180 beams)."""
    n = len(x) - k + 1
    out = x[:n].copy()
    for j in range(1, k):
        ufunc(out, x[j : j + n], out=out)
    return out


def window_lines(y: np.ndarray, z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares lines z = a + b (y - ȳ) over every ``k`` consecutive points: (a, b, ȳ) arrays of
    length n - k + 1 (sliding sums; b = 0 where the window has no lateral spread)."""

    def wsum(x):
        c = np.concatenate(([0.0], np.cumsum(x)))
        return c[k:] - c[:-k]

    ym = wsum(y) / k
    a = wsum(z) / k
    syy = wsum(y * y) / k - ym * ym
    syz = wsum(y * z) / k - ym * a
    b = np.divide(syz, syy, out=np.zeros_like(syz), where=syy > 1e-12)
    return a, b, ym


def ahead_windows(zc: np.ndarray, zc_chair: np.ndarray, idx: np.ndarray, i90: int, conf: CurbConf):
    """Step-window starts (compact) on the surface straight ahead, the third reference level of the step
    test: the smooth run of returned beams (no gap, neighbours within ``drop_threshold_m / 2``) through
    the 90° beam, where it lies neither above the chair's own level nor below the fitted ground (a ramp
    the chair heads down, neither of the other two levels). A 4 cm fall from it is a lip, as from them:
    no pitch or roll of a chair standing on its wheels bends a surface by that between two neighbours."""
    k, tol = conf.step_window, conf.ground_tolerance_m
    n = len(idx)
    out = np.zeros(n - k + 1, dtype=bool)
    c = int(np.searchsorted(idx, i90))
    c = min(range(max(c - 1, 0), min(c + 1, n - 1) + 1), key=lambda j: abs(int(idx[j]) - i90))
    if abs(int(idx[c]) - i90) > 2:
        return out
    smooth = (np.abs(np.diff(zc)) < 0.5 * conf.drop_threshold_m) & (np.diff(idx) == 1)
    brk = np.flatnonzero(~smooth)  # the run breaks between compact b and b + 1
    lo = int(brk[brk < c][-1]) + 1 if np.any(brk < c) else 0
    hi = int(brk[brk >= c][0]) if np.any(brk >= c) else n - 1
    if hi - lo + 1 < k:
        return out
    j = np.arange(lo, hi - k + 2)
    ok = (window_extreme(zc_chair, k)[j] <= tol) & (window_extreme(zc, k, np.minimum)[j] >= -tol)
    out[j] = ok
    return out


def step_drops_reference(
    z: np.ndarray, z_chair: np.ndarray, y: np.ndarray, valid: np.ndarray, i90: int, conf: CurbConf
):
    """Local step test: (beams beyond a drop step, their depth below the ground the step starts from (< 0)).
    The numpy reference of the compiled :func:`classic.perception.step_kernel.step_drops`.

    ``z`` are the heights above the fitted ground, ``z_chair`` above the plane the chair stands on (the
    level chair's nominal ground), ``y`` the beams' lateral positions (m). Walking outward from 90° on
    each side over the returned beams, a step is a fall between neighbours A (near) and B (far) with the
    ``step_window`` beams up to A on sidewalk-level ground (all within the ground tolerance of the fitted
    ground, or all of the chair's own level) and the fall between the line fitted to them and the one
    fitted to the ``step_window`` beams from B, both taken at A's lateral y, >= ``drop_threshold_m``
    (§C.2.3 R2 > R; the lateral comparison keeps a ground line fitted along a ramp, tilted against the
    lower surface, from shrinking the fall). The beams from B outward up to the next rise of
    ``rise_threshold_m`` between neighbours or missing return are the lower surface: all marked."""
    k = conf.step_window
    idx = np.flatnonzero(valid)
    marked = np.zeros(len(z), dtype=bool)
    level = np.zeros(len(z))
    n = len(idx)
    if n < 2 * k:
        return marked, level, False
    zc, yc = z[idx], y[idx]
    a, b, ym = window_lines(yc, zc, k)
    tol = conf.ground_tolerance_m
    on_fit = window_extreme(np.abs(zc), k) <= tol
    on_chair = window_extreme(np.abs(z_chair[idx]), k) <= tol
    ground = on_fit | on_chair | ahead_windows(zc, z_chair[idx], idx, i90, conf)
    below_chair = False
    br = np.arange(k - 1, n - k)  # breaks between compact beams br and br + 1
    thr = conf.drop_threshold_m
    rise = np.diff(zc)
    gap = np.diff(idx) > 1
    for outward in (1, -1):
        if outward == 1:  # left side: near window ends at br, far window starts at br + 1
            jn, jf, at = br - k + 1, br + 1, br
            side = idx[br] >= i90
        else:  # right side: near window starts at br + 1, far window ends at br
            jn, jf, at = br + 1, br - k + 1, br + 1
            side = idx[br + 1] <= i90
        ya = yc[at]
        near = a[jn] + b[jn] * (ya - ym[jn])
        far = a[jf] + b[jf] * (ya - ym[jf])
        fall = outward * (zc[br] - zc[br + 1])
        # the fall at the edge, the first neighbours' fall and the windows' mean levels (noise guards)
        hit = np.flatnonzero(
            side & ground[jn] & (near - far >= thr) & (fall >= 0.5 * thr) & (a[jn] - a[jf] >= 0.5 * thr)
        )
        # the lower surface ends at a missing return or a rise (between neighbours, or between the lines)
        up = gap | (outward * rise >= conf.rise_threshold_m)
        up[br] |= far - near >= conf.rise_threshold_m
        stops = np.flatnonzero(up)  # between compact s and s + 1
        below_chair |= bool(np.any(on_chair[jn[hit]] & ~on_fit[jn[hit]] & (np.abs(far[hit]) <= tol)))
        for h in hit:
            first = int(br[h] + (1 if outward == 1 else 0))  # B, compact
            if outward == 1:
                s = stops[stops >= first]
                last = int(s[0]) if len(s) else n - 1
                seg = idx[first : last + 1]
            else:
                s = stops[stops < first]
                last = int(s[-1]) + 1 if len(s) else 0
                seg = idx[last : first + 1]
            new = seg[~marked[seg]]
            marked[new] = True
            level[new] = far[h] - near[h]
    return marked, level, below_chair


def sunk_below_chair(
    z: np.ndarray, z_chair: np.ndarray, valid: np.ndarray, stepped: np.ndarray, i90: int, conf: CurbConf
) -> np.ndarray:
    """Beams ``rise_threshold_m`` above the fitted ground but ``sunk_threshold_m`` below the chair's plane
    (``z_chair``): lower ground, not a wall, as nothing rises from below the ground under the wheels (a fit
    rolled along a cut reads the street beyond it as rising). Not beams the step test marked (their depth
    is the step's), nor a run through 90° ± 2 beams (the surface the chair heads onto)."""
    sunk = valid & ~stepped & (z >= conf.rise_threshold_m) & (z_chair <= -conf.sunk_threshold_m)
    s, e = _run_bounds(sunk)  # (first, last) of each run, as classic.perception.curbs._runs
    for a, b in zip(s.tolist(), e.tolist(), strict=True):
        sunk[a : b + 1] &= not (a <= i90 + 2 and b >= i90 - 2)
    return sunk


def fitted_ground_below_chair(
    z: np.ndarray, z_chair: np.ndarray, valid: np.ndarray, stepped: np.ndarray, i90: int, conf: CurbConf
) -> np.ndarray:
    """Beams on the fitted ground but ``drop_threshold_m`` below the chair's plane, for a scan where the
    chair's own level steps down onto the fitted ground (``step_drops_reference``' third output, the fit offset
    below the chair): that ground is a lower level (a frontal curb absorbed as pitch), so all of it below
    the chair's level is a drop. None when that lower ground is straight ahead (:func:`ahead_on_fit`):
    the chair is heading onto it, a curb cut (vertical sides in a sidewalk whose sides drop to the street)
    as well as a frontal curb, which one scan cannot tell (FrontalDropDetector decides across scans)."""
    if ahead_on_fit(z, valid, i90, conf):
        return np.zeros(len(z), dtype=bool)
    return valid & ~stepped & (np.abs(z) <= conf.ground_tolerance_m) & (z_chair <= -conf.drop_threshold_m)


def ahead_on_fit(heights: np.ndarray, valid: np.ndarray, i90: int, conf: CurbConf) -> bool:
    """Whether the surface straight ahead (the returned beams within 2 of 90°) is on the fitted ground."""
    sl = slice(max(i90 - 2, 0), i90 + 3)
    h = heights[sl][valid[sl]]
    return bool(len(h) >= 3 and np.median(np.abs(h)) <= conf.ground_tolerance_m)
