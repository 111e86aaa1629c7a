"""The chair's footprint swept along a unicycle arc: the geometry of the arbiter's swept guard.

Body frame (REP-103): x forward, y left, origin at the midpoint of the drive axle (m); ω + = left.
A footprint is a union of axis-aligned boxes symmetric about the x axis, each ``(x_min, x_max,
half_y)`` (m). A motion is the arc of a constant command (v, ω) followed for ``duration_s``: a
command braked with v and ω scaled together keeps its curvature, so its path is this arc with the
braked duration (see :func:`classic.arbiter.sweep_duration_s`).

Everything is vectorised numpy over candidates × poses × points; deterministic, no randomness.
"""

from __future__ import annotations

import math

import numpy as np

Box = tuple[float, float, float]
"""(x_min_m, x_max_m, half_y_m): the box x_min <= x <= x_max, |y| <= half_y of the body frame."""


def box_signed_distance(px: np.ndarray, py: np.ndarray, box: Box) -> np.ndarray:
    """Signed distance (m) of body-frame points to one box: > 0 outside, < 0 inside (exact)."""
    x0, x1, h = box
    qx = np.maximum(x0 - px, px - x1)
    qy = np.abs(py) - h
    ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
    return np.sqrt(ox * ox + oy * oy) + np.minimum(np.maximum(qx, qy), 0.0)  # (np.hypot is ~10x slower)


def footprint_distance(px: np.ndarray, py: np.ndarray, boxes: tuple[Box, ...]) -> np.ndarray:
    """Signed distance (m) of body-frame points to the union of ``boxes`` (min over the boxes): exact
    outside; inside, negative with a magnitude at most the union's depth (the sign is what counts)."""
    out = box_signed_distance(px, py, boxes[0])
    for box in boxes[1:]:
        out = np.minimum(out, box_signed_distance(px, py, box))
    return out


def reach_radius_m(boxes: tuple[Box, ...]) -> float:
    """Largest distance (m) of a footprint point from the axle midpoint."""
    return max(math.hypot(max(abs(x0), abs(x1)), h) for x0, x1, h in boxes)


def arc_poses_complex(v_m_s: np.ndarray, omega_rad_s: np.ndarray, duration_s: np.ndarray,
                      n: int) -> tuple[np.ndarray, np.ndarray]:
    """(position x + iy (C, n) m, heading θ (C, n) rad) of C unicycle arcs at n evenly spaced times
    from 0 to ``duration_s`` (C,), started at the body origin. Closed form: x + iy = (v/ω)(sin θ +
    i(1 - cos θ)) = v t · sinc(θ/2) · e^{iθ/2}, θ = ωt (no division by ω: exact as ω -> 0)."""
    frac = np.arange(n) / (n - 1)
    t = np.asarray(duration_s, dtype=float)[:, None] * frac[None, :]
    th = np.asarray(omega_rad_s, dtype=float)[:, None] * t
    half = 0.5 * th
    small = np.abs(half) < 1e-6
    sinc = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / np.where(small, 1.0, half))
    return (np.asarray(v_m_s, dtype=float)[:, None] * t * sinc) * np.exp(1j * half), th


def arc_poses(v_m_s: np.ndarray, omega_rad_s: np.ndarray, duration_s: np.ndarray,
              n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (x_m, y_m, theta_rad), each (C, n), of :func:`arc_poses_complex`."""
    p, th = arc_poses_complex(v_m_s, omega_rad_s, duration_s, n)
    return p.real, p.imag, th


def points_in_poses_complex(points: np.ndarray, p: np.ndarray, th: np.ndarray) -> np.ndarray:
    """World-fixed points (M,) as x + iy in the body frame at t = 0, seen from each pose (C, n):
    body-frame x + iy at that pose, (C, n, M)."""
    return (points[None, None, :] - p[..., None]) * np.exp(-1j * th)[..., None]


def points_in_poses(points_xy: np.ndarray, x: np.ndarray, y: np.ndarray,
                    th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-fixed points (M, 2), given in the body frame at t = 0, seen from each pose (C, n):
    body-frame coordinates at that pose, each (C, n, M)."""
    z = points_in_poses_complex(points_xy[:, 0] + 1j * points_xy[:, 1], x + 1j * y, th)
    return z.real, z.imag


def swept_min_distance(points_xy: np.ndarray, boxes: tuple[Box, ...], v_m_s: np.ndarray,
                       omega_rad_s: np.ndarray, duration_s: np.ndarray,
                       n: int) -> tuple[np.ndarray, np.ndarray]:
    """(d0 (M,), dmin (C, M)): each point's signed distance (m) to the footprint at t = 0, and its
    smallest signed distance over the n poses of each candidate arc (t = 0 included)."""
    x, y, th = arc_poses(v_m_s, omega_rad_s, duration_s, n)
    px, py = points_in_poses(points_xy, x, y, th)
    d = footprint_distance(px, py, boxes)
    return d[0, 0], d.min(axis=1)


def poses_needed(v_m_s: float, omega_rad_s: float, duration_s: float, reach_m: float, step_m: float,
                 max_poses: int) -> int:
    """Number of poses (>= 2) so that no footprint point moves more than ``step_m`` between two
    of them: the path of the farthest point is at most (|v| + |ω| reach) · duration long."""
    length = (abs(v_m_s) + abs(omega_rad_s) * reach_m) * duration_s
    return int(min(max(math.ceil(length / step_m) + 1, 2), max_poses))


__all__ = ["Box", "arc_poses", "arc_poses_complex", "box_signed_distance", "footprint_distance",
           "points_in_poses", "points_in_poses_complex",
           "poses_needed", "reach_radius_m", "swept_min_distance"]
