"""Test helper: the tilted laser's first hits on an analytic height field (an independent ray-marching
oracle for classic.perception.curbs / classic.perception.curb_margins tests, no pybullet)."""

from __future__ import annotations

import math

import numpy as np

from classic.perception.scanner import ScannerGeometry


def rotation(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """Body -> world rotation R_z(yaw) R_y(pitch) R_x(roll) (REP-103, rad)."""
    cz, sz, cy, sy, cx, sx = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(roll),
        math.sin(roll),
    )
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def cast_field(zf, x, y=0.0, yaw=0.0, pitch=0.0, z0=0.0, geom: ScannerGeometry | None = None, step=0.004) -> np.ndarray:
    """Ranges (m) of every beam's first hit on the height field zf(X, Y) (vertical faces at its steps)
    from a chair with its axle at (x, y, z0): march by ``step``, then bisect; inf where nothing is hit
    within the scanner's max range."""
    geom = geom or ScannerGeometry()
    R = rotation(yaw, pitch)
    o = np.array([x, y, z0]) + R @ np.array([geom.forward_m, 0.0, geom.height_m])
    d = geom.directions_body(geom.angles_rad) @ R.T
    t = np.arange(step, geom.max_range_m, step)
    p = o + t[None, :, None] * d[:, None, :]
    below = p[..., 2] < zf(p[..., 0], p[..., 1])
    k = np.argmax(below, axis=1)
    lo, hi = np.where(k > 0, t[np.maximum(k - 1, 0)], 0.0), t[k]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        q = o + mid[:, None] * d
        inside = q[:, 2] < zf(q[:, 0], q[:, 1])
        lo, hi = np.where(inside, lo, mid), np.where(inside, mid, hi)
    return np.where(below.any(axis=1), hi, np.inf)
