"""What the simulated user wants: a private goal and the unimpaired joystick command toward it.

The user knows the sidewalk path (a polyline in ENU metres) and a hidden :class:`Goal` (usually the
route's end, sometimes a door beside the path, a stop partway, or a change of mind at some time). From
the chair's TRUE pose they steer by pure pursuit on the stretch of path that leads to the goal: a target
point ``lookahead`` metres further along, curvature κ = 2 sin(e) / d toward it, speed reduced for large
heading errors and when approaching the goal. The controller never sees the goal; the reward may use
the resulting intent ("follow the user").

Stick mapping: ``forward = v / v_full``, ``turn = ω / ω_full``, both clipped to [-1, 1], where
``v_full``/``ω_full`` are the speeds full deflection means to the manual controller (the chair's limits,
given to :class:`~wheelenv.users.user.SimulatedUser`). By default full forward is a nominal
comfortable user speed of 1.0 m/s (not the chair's 1.7 m/s top speed) and full turn 1.0 rad/s.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.errors import ConfigError
from classic.types import Pose2D, wrap_angle


@dataclass(frozen=True)
class Goal:
    """A destination the user holds privately (ENU m). ``then`` replaces it at ``change_at_s``."""

    xy_m: tuple[float, float]
    kind: Literal["end", "door", "stop"] = "end"
    radius_m: float = 0.5
    """Arrival radius: inside it the user lets the stick go."""
    change_at_s: float | None = None
    """Change of mind: from this time on the user pursues ``then`` instead."""
    then: Goal | None = None

    def active(self, t_s: float) -> Goal:
        """The goal the user pursues at time ``t_s`` (following changes of mind)."""
        goal = self
        while goal.then is not None and goal.change_at_s is not None and t_s >= goal.change_at_s:
            goal = goal.then
        return goal


@dataclass(frozen=True)
class IntentConf:
    """Pure-pursuit intention (SI units)."""

    cruise_m_s: float = 0.9
    """Speed the user wants on straight sidewalk (stick 0.9 with the default 1.0 m/s full scale)."""
    lookahead_m: float = 1.5
    lookahead_time_s: float = 0.5
    """Lookahead grows by this many seconds of the chair's true speed."""
    approach_gain_1_s: float = 0.8
    """Near the goal v <= gain x distance: the user eases off as they arrive."""
    turn_speed_m_s: float = 0.4
    """Speed used for the pursuit curvature when the user has (nearly) stopped, so they turn on the spot."""

    def __post_init__(self) -> None:
        for name in ("cruise_m_s", "lookahead_m", "approach_gain_1_s", "turn_speed_m_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        if self.lookahead_time_s < 0.0:
            raise ValueError("lookahead_time_s must be >= 0")


def validate_path(path_xy) -> np.ndarray:
    """The path as an (M, 2) float array with M >= 2 finite points and a positive length."""
    path = np.asarray(path_xy, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.all(np.isfinite(path)):
        raise ConfigError(f"user path must be (M>=2, 2) finite ENU metres, got shape {path.shape}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    path = np.vstack([path[:1], path[1:][seg > 1e-9]])
    if len(path) < 2:
        raise ConfigError("user path has zero length")
    return path


class Polyline:
    """A polyline with arc length: projection (optionally within an arc-length window) and interpolation.

    Per-tick queries run on plain-float copies of the segments (a windowed projection visits only the
    few segments in its window, found by bisection), with the same arithmetic as the array forms.
    """

    def __init__(self, pts: np.ndarray):
        self.pts = np.asarray(pts, dtype=float)
        self.seg = np.diff(self.pts, axis=0)
        self.seg_len = np.linalg.norm(self.seg, axis=1)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.length = float(self.cum[-1])
        self._p0 = self.pts[:-1].tolist()
        self._seg = self.seg.tolist()
        self._len = self.seg_len.tolist()
        self._cum = self.cum.tolist()

    def project(self, xy, s_lo: float = -math.inf, s_hi: float = math.inf) -> tuple[float, float]:
        """(arc length, distance) of the closest point to ``xy`` among points with s in [s_lo, s_hi]."""
        qx, qy = float(xy[0]), float(xy[1])
        lo, hi = max(s_lo, 0.0), min(s_hi, self.length)
        if lo > hi:
            lo = hi = min(max(s_lo, 0.0), self.length)
        cum = self._cum
        # segments k with cum[k] <= hi and cum[k + 1] >= lo (cum is sorted)
        first = max(bisect.bisect_left(cum, lo, 1) - 1, 0)
        last = min(bisect.bisect_right(cum, hi) - 1, len(self._len) - 1)
        best_d, best_s = math.inf, 0.0
        for k in range(first, last + 1):
            a, seg_len = cum[k], self._len[k]
            ax, ay = self._p0[k]
            dx, dy = self._seg[k]
            u = ((qx - ax) * dx + (qy - ay) * dy) / (seg_len * seg_len)
            u_lo = min(max((lo - a) / seg_len, 0.0), 1.0)
            u_hi = min(max((hi - a) / seg_len, 0.0), 1.0)
            u = min(max(u, u_lo), u_hi)
            ex, ey = ax + u * dx - qx, ay + u * dy - qy
            d = math.sqrt(ex * ex + ey * ey)
            if d < best_d:  # the first of equals, as argmin
                best_d, best_s = d, a + u * seg_len
        return best_s, best_d

    def point_xy(self, s: float) -> tuple[float, float]:
        """The point (x, y) at arc length ``s`` (clamped to the ends)."""
        s = min(max(s, 0.0), self.length)
        k = min(bisect.bisect_right(self._cum, s) - 1, len(self._len) - 1)
        u = (s - self._cum[k]) / self._len[k]
        (px, py), (dx, dy) = self._p0[k], self._seg[k]
        return px + u * dx, py + u * dy

    def point(self, s: float) -> np.ndarray:
        """The point at arc length ``s`` (clamped to the ends), as an array."""
        return np.array(self.point_xy(s))

    def sub(self, s0: float, s1: float) -> np.ndarray:
        """Points from arc length ``s0`` to ``s1`` (reversed when s1 < s0), ends included."""
        lo, hi = min(s0, s1), max(s0, s1)
        inner = self.pts[(self.cum > lo) & (self.cum < hi)]
        pts = np.vstack([self.point(lo), inner, self.point(hi)])
        return pts[::-1] if s1 < s0 else pts


def goal_track(path: Polyline, from_xy, goal: Goal) -> Polyline:
    """The stretch of path from the projection of ``from_xy`` to the goal's, then off the path to the goal."""
    s0, _ = path.project(from_xy)
    sg, dg = path.project(goal.xy_m)
    pts = path.sub(s0, sg)
    if dg > 0.05:
        pts = np.vstack([pts, np.asarray(goal.xy_m, dtype=float)])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
    pts = pts[keep]
    if len(pts) < 2:  # already at the goal
        pts = np.vstack([pts[:1], pts[:1] + 1e-6])
    return Polyline(pts)


def pursuit_command(
    conf: IntentConf, track: Polyline, progress_s: float, pose: Pose2D, speed_m_s: float, goal: Goal
) -> tuple[float, float, float]:
    """(v m/s, ω rad/s, new progress s) of the unimpaired user at ``pose``; (0, 0) once arrived."""
    x, y = pose.x_m, pose.y_m
    s, _ = track.project((x, y), progress_s - 0.5, progress_s + 3.0)
    s = max(s, progress_s)
    gx, gy = goal.xy_m[0] - x, goal.xy_m[1] - y
    dist_goal = math.sqrt(gx * gx + gy * gy)
    tx, ty = track.point_xy(s + lookahead_m(conf, speed_m_s))
    v, omega = pursue_point(conf, pose, (tx, ty), min(conf.cruise_m_s, conf.approach_gain_1_s * dist_goal))
    return v, omega, s


def lookahead_m(conf: IntentConf, speed_m_s: float) -> float:
    """The pursuit lookahead (m) at the chair's true speed."""
    return conf.lookahead_m + conf.lookahead_time_s * max(speed_m_s, 0.0)


def pursue_point(conf: IntentConf, pose: Pose2D, target_xy, v_max_m_s: float) -> tuple[float, float]:
    """(v m/s, ω rad/s) of pure pursuit from ``pose`` toward ``target_xy`` at most ``v_max_m_s``:
    slower for a large heading error, on the spot when the target is behind."""
    dx, dy = target_xy[0] - pose.x_m, target_xy[1] - pose.y_m
    d = math.hypot(dx, dy)
    if d < 1e-6:
        return 0.0, 0.0
    e = wrap_angle(math.atan2(dy, dx) - pose.theta_rad)
    v = min(conf.cruise_m_s * max(0.0, math.cos(e)), v_max_m_s)
    omega = 2.0 * max(v, conf.turn_speed_m_s) * math.sin(e) / max(d, 0.3)  # pure pursuit κ = 2 sin e / d
    if abs(e) > math.pi / 2:  # target behind: turn toward it on the spot, whichever way is shorter
        omega = math.copysign(2.0 * conf.turn_speed_m_s / max(d, 0.3), e)
    return v, omega


def sample_goal(
    rng: np.random.Generator,
    path_xy,
    t_s: float = 0.0,
    probs: tuple[float, float, float, float] = (0.6, 0.15, 0.15, 0.1),
) -> Goal:
    """A random private goal: (route end, door beside the path, stop partway, change of mind) w.p. ``probs``.

    Doors are 0.8-1.5 m to a random side of the path at 30-90 % of its length; stops on the path at
    30-90 %; a change of mind heads for the end, then 5-30 s after ``t_s`` for a stop at 10-50 %
    (possibly behind: the user turns round).
    """
    path = Polyline(validate_path(path_xy))
    p = np.asarray(probs, dtype=float)
    if p.shape != (4,) or np.any(p < 0) or not p.sum() > 0:
        raise ConfigError(f"goal probabilities must be 4 non-negative numbers, got {probs}")
    kind = int(rng.choice(4, p=p / p.sum()))
    end = Goal(tuple(path.pts[-1].tolist()))
    if kind == 0:
        return end
    if kind == 3:
        stop = Goal(tuple(path.point(rng.uniform(0.1, 0.5) * path.length).tolist()), kind="stop")
        return Goal(end.xy_m, change_at_s=t_s + float(rng.uniform(5.0, 30.0)), then=stop)
    s = rng.uniform(0.3, 0.9) * path.length
    xy = path.point(s)
    if kind == 2:
        return Goal(tuple(xy.tolist()), kind="stop")
    k = min(int(np.searchsorted(path.cum, s, side="right")) - 1, len(path.seg) - 1)
    normal = np.array([-path.seg[k, 1], path.seg[k, 0]]) / path.seg_len[k]  # left of the path
    side = 1.0 if rng.random() < 0.5 else -1.0
    door = xy + side * float(rng.uniform(0.8, 1.5)) * normal
    return Goal(tuple(door.tolist()), kind="door")
