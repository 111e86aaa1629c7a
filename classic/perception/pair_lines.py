"""Two-point ground-line candidates of the ground fit and their attitude (App. C.2.3-C.2.6), compiled.

:func:`pair_lines` gives, for point pairs (i, j) of the scan-plane points P (N, 2) m, the line through
each pair as ``u cos ψ + v sin ψ = D`` (the unit normal (cos ψ, sin ψ) and D >= 0) and the chair's
(pitch, roll) relative to it and the mount height H above it
(:meth:`classic.perception.scanner.ScannerGeometry.line_attitude`). :func:`pair_lines_reference` is the
same in numpy, whole-array operations (the ground fit's original code, kept as the reference the tests
compare against, bit for bit); :func:`pair_lines` runs its elementwise part as one numba kernel (the
search scores ~230 pairs per scan: numpy's per-call overhead, not the arithmetic, dominated) and the
two arctangents in numpy, so that every value is the same IEEE operation as the reference's (no fused
multiply-add, no fast-math; numpy's own SIMD arctan2). Without numba, :func:`pair_lines` is the reference.
"""

from __future__ import annotations

import math

import numpy as np

from classic.perception.scanner import ScannerGeometry

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency (pyproject); the reference still works
    numba = None


def pair_lines_reference(P: np.ndarray, i: np.ndarray, j: np.ndarray, geom: ScannerGeometry):
    """(cos ψ, sin ψ, D, pitch, roll, H) arrays of the lines through the pairs (i, j) of P (N, 2) m."""
    du, dv = P[j, 0] - P[i, 0], P[j, 1] - P[i, 1]
    norm = np.hypot(du, dv) + 1e-12
    nx, ny = dv / norm, -du / norm
    dist = nx * P[i, 0] + ny * P[i, 1]
    flip = np.where(dist < 0.0, -1.0, 1.0)
    nx, ny, dist = nx * flip, ny * flip, np.abs(dist)
    pitch, roll, H = geom.line_attitude(nx, ny, dist)
    return nx, ny, dist, pitch, roll, H


def _pair_normals(P, i, j, h, f, ca, sa):  # pragma: no cover - compiled; tested through pair_lines
    """The kernel: per pair, the line's (cos ψ, sin ψ, D), the ground normal's body (x, z) and scan-plane
    v components of the last of line_attitude's four fixed-point iterations, and H; one loop, the
    reference's operations in its order."""
    n = len(i)
    cx, cy, dd = np.empty(n), np.empty(n), np.empty(n)
    gx, gz, gv, hh = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for m in range(n):
        a, b = i[m], j[m]
        du = P[b, 0] - P[a, 0]
        dv = P[b, 1] - P[a, 1]
        norm = np.hypot(du, dv) + 1e-12
        nx = dv / norm
        ny = -du / norm
        dist = nx * P[a, 0] + ny * P[a, 1]
        if dist < 0.0:
            nx, ny = -nx, -ny
        dist = abs(dist)
        H = h
        ux = uz = sv = 0.0
        for _ in range(4):
            k = H / dist
            if k < -1.0:  # np.clip's bounds; NaN stays NaN
                k = -1.0
            elif k > 1.0:
                k = 1.0
            root = math.sqrt(1.0 - k * k)
            cu = -k * nx
            sv = -k * ny
            ux = cu * ca + root * sa
            uz = root * ca - cu * sa
            rp = np.hypot(ux, uz)
            rr = np.hypot(sv, uz)
            H = h * (uz / rp) * (uz / rr) + f * (ux / rp)
        cx[m], cy[m], dd[m] = nx, ny, dist
        gx[m], gz[m], gv[m], hh[m] = ux, uz, sv, H
    return cx, cy, dd, gx, gz, gv, hh


_kernel = None if numba is None else numba.njit(cache=True, error_model="numpy")(_pair_normals)


def pair_lines(P: np.ndarray, i: np.ndarray, j: np.ndarray, geom: ScannerGeometry):
    """:func:`pair_lines_reference`, the same values from the compiled kernel (module docstring)."""
    if _kernel is None:  # pragma: no cover
        return pair_lines_reference(P, i, j, geom)
    P = np.ascontiguousarray(P, dtype=float)
    i, j = np.ascontiguousarray(i, dtype=np.int64), np.ascontiguousarray(j, dtype=np.int64)
    ca, sa = math.cos(geom.tilt_rad), math.sin(geom.tilt_rad)
    nx, ny, dist, gx, gz, gv, H = _kernel(P, i, j, geom.height_m, geom.forward_m, ca, sa)
    return nx, ny, dist, -np.arctan2(gx, gz), np.arctan2(gv, gz), H


__all__ = ["pair_lines", "pair_lines_reference"]
