"""Robust ground-line fit in the tilted laser's scan plane (App. C.2, §C.2.3-C.2.6).

Geometry (§C.2.3-C.2.6). The scan plane is pitched down by α; beam φ (SICK convention: 0 right, 90°
ahead, 180° left) with β = φ - 90° has the body direction (cos β cos α, sin β, -cos β sin α). In the
scan plane, with in-plane coordinates u = r cos β (forward-down) and v = r sin β (= body y), flat
ground is the line ``u cos ψ + v sin ψ = D``: nominally ψ = 0 and D = h / sin α (the reference ray R of
§C.2.6, 1.80 m). The chair's pitch changes D, its roll turns ψ (tan ψ = tan γ / sin α). The ground line
is fitted robustly to the ROI beams: two-point lines within the pitch/roll bounds (coarse-to-fine: pairs
of every third beam, then all pairs near the best few) are scored by a truncated-quadratic (MSAC) cost
weighted towards the beams straight ahead plus an attitude prior, must be seen in the chair's own
corridor, and the best is refined by total least squares on its contiguous inliers. Each beam's height
above that ground is then z_i = H (1 - r_i / R_i) with R_i = D / cos(β_i - ψ) (see :mod:`classic.perception.curbs`,
which uses :func:`fit_ground` and its :class:`GroundFit`).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.perception import ground_kernel
from classic.perception.conf import CurbConf
from classic.perception.pair_lines import pair_lines
from classic.perception.scanner import ScannerGeometry

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroundFit:
    """The ground line in the scan plane: ``u cos ψ + v sin ψ = D``, and the tilt it implies."""

    psi_rad: float
    dist_m: float
    pitch_rad: float
    """Chair attitude relative to the ground implied by the line (REP-103, + nose down), rad."""
    roll_rad: float
    mount_height_m: float
    """The mount's height above the fitted ground (h, changed by the pitch about the axle)."""
    offset_m: float
    """Height of the fitted ground under a level chair: -h (D / D0 - 1); a frontal drop reads < 0."""
    inliers: int
    band_m: float
    """Height band of the ground beams: 4 robust sigmas of the fit's residuals, 3 mm to the tolerance."""
    source: Literal["fit", "nominal"]


def _ground_from_line(psi, dist, geom: ScannerGeometry):
    """(pitch, roll, H) of ground line(s) (ψ, D): :meth:`ScannerGeometry.line_attitude`. Arrays allowed."""
    return geom.line_attitude(np.cos(psi), np.sin(psi), np.asarray(dist, dtype=float))


def _tls_line(P: np.ndarray) -> tuple[float, float]:
    """Total-least-squares line (ψ, D >= 0) of points (N, 2): closed-form 2x2 principal axes."""
    c = P.mean(axis=0)
    X = P - c
    sxx, syy, sxy = float(X[:, 0] @ X[:, 0]), float(X[:, 1] @ X[:, 1]), float(X[:, 0] @ X[:, 1])
    theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # direction of the largest spread
    n0, n1 = -math.sin(theta), math.cos(theta)
    d = n0 * float(c[0]) + n1 * float(c[1])
    if d < 0.0:
        n0, n1, d = -n0, -n1, -d
    return math.atan2(n1, n0), d


@dataclass(frozen=True)
class _FitData:
    """Per-scan arrays of the candidate search (the ROI's valid beams)."""

    P: np.ndarray
    Pc: np.ndarray
    """Corridor beams only."""
    w: np.ndarray
    prior_scale: float


def _score_pairs(data: _FitData, i: np.ndarray, j: np.ndarray, geom: ScannerGeometry, conf: CurbConf):
    """MSAC cost of the lines through point pairs (i, j) within the attitude bounds.

    Returns (cos ψ, sin ψ, D, cost, i, j) of the admissible pairs only.
    """
    nx, ny, dist, pitch, roll, H = pair_lines(data.P, i, j, geom)
    ok = ((dist > H) & (np.abs(pitch) <= conf.max_pitch_rad) & (np.abs(roll) <= conf.max_roll_rad)).nonzero()[0]
    nx, ny, dist, H, pitch, roll = nx[ok], ny[ok], dist[ok], H[ok], pitch[ok], roll[ok]
    prior = (pitch / conf.max_pitch_rad) ** 2 + (roll / conf.max_roll_rad) ** 2
    tol = conf.ground_tolerance_m
    if ground_kernel.available:
        cost = ground_kernel.msac_costs(
            data.P, data.Pc, data.w, nx, ny, dist, H, prior, tol, tol**2, data.prior_scale, conf.resume_beams
        )
    else:  # pragma: no cover - numba is a dependency
        cost = _msac_costs_reference(data, nx, ny, dist, H, prior, conf)
    return nx, ny, dist, cost, i[ok], j[ok]


def _msac_costs_reference(data: _FitData, nx, ny, dist, H, prior, conf: CurbConf) -> np.ndarray:
    """The MSAC cost of each admissible line, in numpy (:func:`classic.perception.ground_kernel.msac_costs`
    is the same to rounding): the truncated residuals' weighted sum plus the attitude prior, or inf when
    fewer than ``resume_beams`` corridor beams lie on the line."""
    # z_k(beam) = H (1 - (u cos ψ + v sin ψ) / D), as one matrix product
    A = np.stack([nx, ny], axis=1) * (H / dist)[:, None]
    tau2 = conf.ground_tolerance_m**2
    z = H[:, None] - A @ data.P.T
    cost = np.minimum(z * z, tau2) @ data.w + data.prior_scale * prior
    zc = H[:, None] - A @ data.Pc.T
    support = (np.abs(zc) <= conf.ground_tolerance_m).sum(axis=1)
    cost[support < conf.resume_beams] = np.inf
    return cost


@functools.lru_cache(maxsize=256)
def _pair_grid(n: int, stride: int, gap: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Candidate pairs (i, j) of ``n`` points on every ``stride``-th one (and the last), j - i >= gap, and
    the fine search's offsets (di, dj) within ``stride - 1``; read-only arrays, cached per scan size."""
    pos = np.arange(0, n, stride)
    if pos[-1] != n - 1:
        pos = np.append(pos, n - 1)
    a, b = np.triu_indices(len(pos), k=1)
    keep = pos[b] - pos[a] >= gap
    r = np.arange(-(stride - 1), stride)
    out = (pos[a[keep]], pos[b[keep]], *(x.ravel() for x in np.meshgrid(r, r, indexing="ij")))
    for x in out:
        x.flags.writeable = False
    return out


def _candidate_search(data: _FitData, geom: ScannerGeometry, conf: CurbConf):
    """Best two-point line (ψ, D) or None: coarse pairs on every ``fit_stride``-th beam, then all pairs
    around the best few coarse ones (the TLS refinement follows); ``fit_stride`` 1 is exhaustive."""
    n = len(data.P)
    gap = max(2, n // 8)
    s = conf.fit_stride
    if s <= 1:
        i, j = np.triu_indices(n, k=gap)
        res = _score_pairs(data, i, j, geom, conf)
    else:
        ci, cj, di, dj = _pair_grid(n, s, gap)
        res = _score_pairs(data, ci, cj, geom, conf)
        cost = res[3]
        top = np.argsort(cost, kind="stable")[: conf.fit_refine_pairs]
        top = top[np.isfinite(cost[top])]
        if len(top):
            fi = (res[4][top][:, None] + di[None, :]).ravel()
            fj = (res[5][top][:, None] + dj[None, :]).ravel()
            keep = (fi >= 0) & (fj < n) & (fj - fi >= gap)
            code = np.unique(fi[keep] * n + fj[keep])
            fine = _score_pairs(data, code // n, code % n, geom, conf)
            res = tuple(np.concatenate([a, b]) for a, b in zip(res, fine, strict=True))
    nx, ny, dist, cost = res[:4]
    if not len(cost):
        return None
    k = int(np.argmin(cost))
    if not np.isfinite(cost[k]):
        return None
    ties = (cost == cost[k]).nonzero()[0]
    if len(ties) > 1:  # equal cost: the line nearest the nominal ground
        dev = np.abs(dist[ties] / geom.reference_range_m - 1.0) + np.abs(np.arctan2(ny[ties], nx[ties]))
        k = int(ties[np.argmin(dev)])
    return math.atan2(ny[k], nx[k]), float(dist[k])


def fit_ground(u, v, valid, fit_mask, geom: ScannerGeometry, conf: CurbConf) -> GroundFit:
    """Robust ground line: best-supported two-point line within the pitch/roll bounds, then TLS refits."""
    d0 = geom.reference_range_m
    h = geom.height_m
    sel = (valid & fit_mask).nonzero()[0]
    P_all = np.stack([u, v], axis=1)
    best = None
    if len(sel) >= conf.fit_min_points:
        P = P_all[sel]
        # MSAC: truncated quadratic cost; a line bridging a step or a shallow dip pays for the
        # residuals its tilt leaves across the sidewalk, the true ground only for the off-level beams
        # plus a prior on the attitude (a chair is seldom pitched or rolled much on its ground),
        # which decides between a near level ground and a far one of similar support
        # Beams are weighted by how near ahead they meet flat ground (the chair stands on the
        # surface around its own heading, whatever the tilt makes the ROI span laterally).
        # The chair's ground must show in its own corridor ahead; if nothing does (a bin or a box
        # right ahead), keep the nominal ground rather than adopt a far one seen beside it.
        w = np.exp(-0.5 * (P[:, 1] / conf.fit_sigma_m) ** 2)
        corridor = np.abs(P[:, 1]) <= geom.half_width_m + conf.corridor_margin_m
        data = _FitData(P, P[corridor], w, conf.attitude_prior * float(w.sum()) * conf.ground_tolerance_m**2)
        best = _candidate_search(data, geom, conf)
    if best is None:
        log.debug("curbs: ground fit failed, nominal ground")
        return GroundFit(0.0, d0, 0.0, 0.0, h, 0.0, 0, conf.ground_tolerance_m, "nominal")
    psi, dist = best
    inl = np.zeros(len(u), dtype=bool)
    tol = conf.ground_tolerance_m
    state = None
    att = geom.line_attitude_float(psi, dist)  # (pitch, roll, H) of the current line
    for _ in range(4):
        if state == (psi, dist, tol):
            break  # a fixed point: the next iteration would repeat this one exactly
        state = (psi, dist, tol)
        inl, n_inl, tol = _refine(u, v, valid, psi, dist, att[2], tol, conf.ground_tolerance_m)
        if n_inl < conf.fit_min_points:
            break
        p2, d2 = _tls_line(P_all[inl])
        att2 = geom.line_attitude_float(p2, d2)
        if d2 <= att2[2] or abs(att2[0]) > conf.max_pitch_rad or abs(att2[1]) > conf.max_roll_rad:
            break
        psi, dist, att = p2, d2, att2
    pitch, roll, H = att
    return GroundFit(psi, dist, float(pitch), float(roll), float(H), -h * (dist / d0 - 1.0), int(inl.sum()), tol, "fit")


def _refine(u, v, valid, psi: float, dist: float, H: float, tol: float, max_tol: float):
    """One refinement pass: (inliers, their count, the band): the heights above the line (ψ rad, D m;
    mount height H m), the valid beams within ``tol`` m of it in the longest gap-closed run, and the band
    tightened to the observed noise (4 robust sigmas, >= 3 mm, at most ``max_tol``) so low obstacles (a
    pole's foot, a shallow ramp) do not bias the refit. Compiled when numba is there (the same values)."""
    if ground_kernel.available:
        return ground_kernel.refine_pass(u, v, valid, math.cos(psi), math.sin(psi), dist, H, tol, max_tol)
    return _refine_reference(u, v, valid, psi, dist, H, tol, max_tol)  # pragma: no cover


def _refine_reference(u, v, valid, psi: float, dist: float, H: float, tol: float, max_tol: float):
    """:func:`_refine` in numpy: the reference the compiled pass is compared against, bit for bit."""
    z = H * (1.0 - (u * math.cos(psi) + v * math.sin(psi)) / dist)
    inl = _main_run(valid & (np.abs(z) <= tol))
    n_inl = int(np.count_nonzero(inl))
    if n_inl:
        zi = z[inl]
        mad = _median(np.abs(zi - _median(zi)))
        tol = min(max(4.0 * 1.4826 * mad, 0.003), max_tol)
    return inl, n_inl, tol


def _main_run(mask: np.ndarray) -> np.ndarray:
    """The True beams of the longest gap-closed run only: far beams that cross the line by chance
    would otherwise dominate the refit by their leverage."""
    keep = np.zeros_like(mask)
    s, e = _run_bounds(mask)
    if not len(s):
        return keep
    if len(s) == 1:
        return mask.copy()
    group = np.concatenate(([0], np.cumsum(s[1:] - e[:-1] > 3)))  # runs <= 3 beams apart merge
    g = int(np.argmax(np.bincount(group, weights=e - s + 1)))  # the first of the most supported
    members = (group == g).nonzero()[0]
    a, b = s[members[0]], e[members[-1]]
    keep[a : b + 1] = mask[a : b + 1]
    return keep


def _run_bounds(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last indices (arrays) of the True runs of a 1-D boolean array."""
    m = np.zeros(len(mask) + 2, dtype=bool)
    m[1:-1] = mask
    edges = (m[1:] != m[:-1]).nonzero()[0]
    return edges[::2], edges[1::2] - 1


def _median(x: np.ndarray) -> float:
    """np.median of a small non-empty 1-D array, without its generic machinery."""
    s = np.sort(x)
    m = len(s) // 2
    return float(s[m]) if len(s) % 2 else 0.5 * float(s[m - 1] + s[m])
