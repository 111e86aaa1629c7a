"""The ground fit's per-scan array work (:mod:`classic.perception.ground_fit`) as numba kernels.

Two kernels, each beside the numpy code it replaces (kept in ``ground_fit`` as the reference the tests
compare against):

* :func:`refine_pass`: one pass of the fit's refinement: every beam's height above the line, the inliers
  of the longest gap-closed run, and the band tightened to 4 robust sigmas. The reference's operations
  in its order on the same float64 values (no fused multiply-add, no fast-math): the same inliers and
  band, bit for bit.
* :func:`msac_costs`: the truncated-quadratic (MSAC) cost of every candidate line and its support in
  the chair's corridor. The reference sums with BLAS (``z @ w``, ``A @ P.T``), whose order and fused
  multiply-adds a loop does not reproduce: the costs agree to ~1e-15 relative, not bit for bit. They only
  choose a line (the best and the few refined around it); the refinement that follows sets the values.

A scan has ~180 beams and the search ~230 candidate lines: the reference's whole-array numpy calls
cost more in call overhead and temporaries than in arithmetic. Heights in metres.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency (pyproject); the references still work
    numba = None


def _msac(P, Pc, w, nx, ny, dist, H, prior, tau, tau2, prior_scale, min_support):  # pragma: no cover - compiled
    """Per line m: sum_k min(z_k², τ²) w_k + prior_scale prior_m, z_k = H (1 - (u_k cos ψ + v_k sin ψ) / D),
    or inf when fewer than ``min_support`` corridor beams Pc lie within τ of it (τ² given: the reference's)."""
    n = len(nx)
    cost = np.empty(n)
    for m in range(n):
        s = H[m] / dist[m]
        a0 = nx[m] * s
        a1 = ny[m] * s
        hm = H[m]
        c = 0.0
        for k in range(len(P)):
            z = hm - (a0 * P[k, 0] + a1 * P[k, 1])
            zz = z * z
            c += (tau2 if zz > tau2 else zz) * w[k]  # np.minimum: NaN stays NaN
        support = 0
        for k in range(len(Pc)):
            if abs(hm - (a0 * Pc[k, 0] + a1 * Pc[k, 1])) <= tau:
                support += 1
        cost[m] = c + prior_scale * prior[m] if support >= min_support else np.inf
    return cost


def _sorted_median(s):  # pragma: no cover - compiled
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


def _refine(u, v, valid, cpsi, spsi, dist, H, tol, max_tol):  # pragma: no cover - compiled
    """(inliers, their count, the new band): ground_fit's refinement pass, the reference's operations."""
    n = len(u)
    z = np.empty(n)
    mask = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        z[k] = H * (1.0 - (u[k] * cpsi + v[k] * spsi) / dist)
        mask[k] = valid[k] and abs(z[k]) <= tol
    # the runs of True, and the longest group of runs <= 3 beams apart (the first of equal ones)
    best_a, best_b, best_len = -1, -1, -1.0
    grp_a, grp_len, last_e, runs = -1, 0.0, -10, 0
    k = 0
    while k < n:
        if not mask[k]:
            k += 1
            continue
        s = k
        while k < n and mask[k]:
            k += 1
        e = k - 1
        runs += 1
        if grp_a < 0 or s - last_e > 3:
            if grp_a >= 0 and grp_len > best_len:
                best_a, best_b, best_len = grp_a, last_e, grp_len
            grp_a, grp_len = s, 0.0
        grp_len += e - s + 1
        last_e = e
    if grp_a >= 0 and grp_len > best_len:
        best_a, best_b, best_len = grp_a, last_e, grp_len
    inl = np.zeros(n, dtype=np.bool_)
    count = 0
    if runs == 1:
        inl[:] = mask
        count = int(best_len)
    elif runs > 1:
        for k in range(best_a, best_b + 1):
            if mask[k]:
                inl[k] = True
                count += 1
    if count:
        zi = np.empty(count)
        c = 0
        for k in range(n):
            if inl[k]:
                zi[c] = z[k]
                c += 1
        med = _sorted_median(np.sort(zi))
        for k in range(count):
            zi[k] = abs(zi[k] - med)
        mad = _sorted_median(np.sort(zi))
        tol = min(max(4.0 * 1.4826 * mad, 0.003), max_tol)
    return inl, count, tol


if numba is None:  # pragma: no cover
    _msac_kernel = _refine_kernel = None
else:
    _jit = numba.njit(cache=True, error_model="numpy")
    _sorted_median = _jit(_sorted_median)
    _msac_kernel, _refine_kernel = _jit(_msac), _jit(_refine)

available = numba is not None
"""Whether the kernels are compiled (numba installed); ``ground_fit`` uses its references otherwise."""


def msac_costs(
    P, Pc, w, nx, ny, dist, H, prior, tau: float, tau2: float, prior_scale: float, min_support: int
) -> np.ndarray:
    """MSAC cost of each candidate line (module docstring); arrays of the admissible lines, m and rad; the
    band ``tau`` m and its square ``tau2`` as the reference computes it."""
    f = np.ascontiguousarray
    return _msac_kernel(
        f(P, dtype=float),
        f(Pc, dtype=float),
        f(w, dtype=float),
        f(nx, dtype=float),
        f(ny, dtype=float),
        f(dist, dtype=float),
        f(H, dtype=float),
        f(prior, dtype=float),
        float(tau),
        float(tau2),
        float(prior_scale),
        int(min_support),
    )


def refine_pass(u, v, valid, cos_psi: float, sin_psi: float, dist_m: float, H_m: float, tol_m: float, max_tol_m: float):
    """One refinement pass (module docstring): (inlier mask, inlier count, band in m)."""
    f = np.ascontiguousarray
    inl, count, tol = _refine_kernel(
        f(u, dtype=float),
        f(v, dtype=float),
        f(valid, dtype=np.bool_),
        float(cos_psi),
        float(sin_psi),
        float(dist_m),
        float(H_m),
        float(tol_m),
        float(max_tol_m),
    )
    return inl, int(count), float(tol)


__all__ = ["available", "msac_costs", "refine_pass"]
