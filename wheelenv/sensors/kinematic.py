"""Kinematic trajectory generator: a unicycle with slip follows a polyline by pure pursuit (no physics).

For benchmarks of the localisers and the GPS / odometry models without pybullet: the true motion of
the chair (x, y, theta, v, omega) along a route given in ENU metres (e.g. ``route.densify(0.5)``).
Integration is the unicycle model of §3.3 (eq. 3.16-3.18) with the mid-point heading.

The follower: a look-ahead point ``lookahead_m`` ahead along the path (arc length from the chair's
projection, searched in a window so a closed route's start is not taken for its end, and continuous
where the path runs back over itself, so an out-and-back route is followed out and back); curvature
``kappa = 2 sin(alpha) / L`` (pure pursuit); speed limited by the comfort limits (``accel_m_s2``,
``omega_max_rad_s``, ``yaw_accel_rad_s2``), by the curvature (|v kappa| <= omega_max) and by the
distance left (v <= sqrt(2 a d)), so the chair stops at the end.

Slip: the chair turns less than commanded, ``omega = omega_cmd (1 - slip |omega_cmd|)`` (slip in
s/rad), with, when an ``rng`` is given, a random part: ``v`` and ``omega`` get relative white noise of
std ``slip_noise`` and ``slip_noise + slip |omega_cmd|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError


@dataclass(frozen=True)
class Trajectory:
    """True motion sampled every ``dt_s``: arrays of equal length (s, m, m, rad, m/s, rad/s).

    ``v_m_s[i]``, ``omega_rad_s[i]`` are the speeds applied from ``t_s[i]`` to ``t_s[i + 1]`` (the last
    one is 0: stopped).
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    v_m_s: np.ndarray
    omega_rad_s: np.ndarray
    reached_end: bool

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def xy_m(self) -> np.ndarray:
        return np.column_stack([self.x_m, self.y_m])


@dataclass(frozen=True)
class FollowerConf:
    """Pure-pursuit follower and comfort limits (m, s, rad)."""

    lookahead_m: float = 0.6
    accel_m_s2: float = 0.5
    omega_max_rad_s: float = 0.8
    yaw_accel_rad_s2: float = 2.0
    goal_tol_m: float = 0.05
    max_time_s: float = 3600.0


def _arc(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


def _point_at(path: np.ndarray, s_cum: np.ndarray, s: float) -> np.ndarray:
    s = min(max(s, 0.0), s_cum[-1])
    i = min(int(np.searchsorted(s_cum, s, side="right")) - 1, len(path) - 2)
    seg = s_cum[i + 1] - s_cum[i]
    f = 0.0 if seg <= 0.0 else (s - s_cum[i]) / seg
    return path[i] + f * (path[i + 1] - path[i])


def _project(
    path: np.ndarray,
    s_cum: np.ndarray,
    p: np.ndarray,
    s_lo: float,
    s_hi: float,
    s_pred: float | None = None,
    tie_m: float = 0.05,
) -> float:
    """Arc length of the closest point of the path to ``p`` among segments overlapping [s_lo, s_hi].

    Where the path runs back over itself (an out-and-back route) several stations are (nearly) as
    close; among those within ``tie_m`` of the closest, the one nearest the predicted station
    ``s_pred`` (the last station plus the distance driven) wins, so progress stays continuous.
    """
    i0 = max(int(np.searchsorted(s_cum, s_lo, side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(s_cum, s_hi, side="right")), len(path) - 1)
    a, b = path[i0:i1], path[i0 + 1 : i1 + 1]
    d = b - a
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    f = np.clip(np.einsum("ij,ij->i", p - a, d) / l2, 0.0, 1.0)
    q = a + f[:, None] * d
    dist = np.hypot(*(q - p).T)
    s = s_cum[i0:i1] + f * np.sqrt(l2)
    if s_pred is None:
        return float(s[int(np.argmin(dist))])
    near = dist <= dist.min() + tie_m
    return float(s[near][int(np.argmin(np.abs(s[near] - s_pred)))])


def drive_route(
    path_xy: np.ndarray,
    speed_m_s: float = 0.8,
    dt_s: float = 0.1,
    rng: np.random.Generator | None = None,
    slip: float = 0.05,
    slip_noise: float = 0.01,
    start_pose: tuple[float, float, float] | None = None,
    follower: FollowerConf | None = None,
) -> Trajectory:
    """Drive the polyline ``path_xy`` (M, 2) ENU m at ``speed_m_s`` and return the true trajectory.

    ``start_pose`` (x_m, y_m, theta_rad) defaults to the first point, heading along the first segment.
    Deterministic for a given ``rng`` state (``rng=None``: no random slip).
    """
    path = np.asarray(path_xy, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.all(np.isfinite(path)):
        raise ConfigError("drive_route: path_xy must be a finite (M >= 2, 2) array of ENU metres")
    keep = np.concatenate([[True], np.hypot(*np.diff(path, axis=0).T) > 1e-9])
    path = path[keep]
    if len(path) < 2:
        raise ConfigError("drive_route: path has zero length")
    if not (speed_m_s > 0.0 and dt_s > 0.0 and slip >= 0.0 and slip_noise >= 0.0):
        raise ConfigError("drive_route: speed_m_s and dt_s must be > 0, slip and slip_noise >= 0")
    fc = follower or FollowerConf()
    s_cum = _arc(path)
    total = float(s_cum[-1])
    if start_pose is None:
        d0 = path[1] - path[0]
        x, y, th = float(path[0, 0]), float(path[0, 1]), math.atan2(d0[1], d0[0])
    else:
        x, y, th = (float(v) for v in start_pose)
    s_prog = _project(path, s_cum, np.array([x, y]), 0.0, min(total, 2.0))
    v = w = 0.0
    ts, xs, ys, ths, vs, ws = [], [], [], [], [], []
    t = 0.0
    reached = False
    n_max = int(fc.max_time_s / dt_s)
    for k in range(n_max):
        p = np.array([x, y])
        s_prog = _project(
            path, s_cum, p, s_prog - 0.5, s_prog + max(2.0, 3.0 * speed_m_s * dt_s + 1.0), s_pred=s_prog + abs(v) * dt_s
        )
        end = path[-1]
        d_end = math.hypot(end[0] - x, end[1] - y)
        left = max(total - s_prog, 0.0)
        stoppable = abs(v) <= fc.accel_m_s2 * dt_s + 1e-9  # can stop within one step
        if left < 1.0 and stoppable and (d_end <= fc.goal_tol_m or left <= 1e-6):
            reached = d_end <= 0.2
            break
        target = _point_at(path, s_cum, s_prog + fc.lookahead_m)
        dx, dy = target[0] - x, target[1] - y
        lx = math.cos(th) * dx + math.sin(th) * dy  # target in the body frame
        ly = -math.sin(th) * dx + math.cos(th) * dy
        ld2 = max(lx * lx + ly * ly, 1e-6)
        kappa = 2.0 * ly / ld2
        dist_left = min(left + 0.0, d_end) if left < fc.lookahead_m else left
        v_des = min(speed_m_s, math.sqrt(2.0 * fc.accel_m_s2 * max(dist_left - fc.goal_tol_m / 4, 0.0)))
        spin = lx < 0.0  # target behind: turn on the spot towards it
        if spin:
            v_des = 0.0
        if abs(kappa) > 1e-9:
            v_des = min(v_des, fc.omega_max_rad_s / abs(kappa))
        v = min(v_des, v + fc.accel_m_s2 * dt_s) if v_des >= v else max(v_des, v - fc.accel_m_s2 * dt_s)
        w_des = math.copysign(fc.omega_max_rad_s, ly) if spin else v * kappa
        w_des = max(-fc.omega_max_rad_s, min(fc.omega_max_rad_s, w_des))
        dw = fc.yaw_accel_rad_s2 * dt_s
        w = max(w - dw, min(w + dw, w_des))
        # the chair's actual motion: slip in turns
        v_true = v
        w_true = w * (1.0 - min(slip * abs(w), 0.5))
        if rng is not None:
            nv, nw = rng.standard_normal(2)
            v_true *= 1.0 + slip_noise * nv
            w_true *= 1.0 + (slip_noise + slip * abs(w)) * nw
        ts.append(t)
        xs.append(x)
        ys.append(y)
        ths.append(th)
        vs.append(v_true)
        ws.append(w_true)
        mid = th + 0.5 * w_true * dt_s
        x += v_true * math.cos(mid) * dt_s
        y += v_true * math.sin(mid) * dt_s
        th = math.remainder(th + w_true * dt_s, 2.0 * math.pi)
        t = (k + 1) * dt_s
    ts.append(t)
    xs.append(x)
    ys.append(y)
    ths.append(th)
    vs.append(0.0)
    ws.append(0.0)
    return Trajectory(np.array(ts), np.array(xs), np.array(ys), np.array(ths), np.array(vs), np.array(ws), reached)
