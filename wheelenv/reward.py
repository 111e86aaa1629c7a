"""Reward and safety cost of the sidewalk env, as named terms (``info["reward_terms"]``, ``info["cost"]``).

Per control step (all terms already weighted; the reward is their sum):

* ``progress``: ``w_progress`` x the metres gained toward the user's goal along the path;
* ``follow``: ``-w_follow`` x the squared difference between the executed command and the user's
  (``follow_target``: unimpaired ``intent`` or ``stick``), each axis normalised by the stick's full
  scale: (Δv / v_full)² + (Δω / ω_full)²;
* ``comfort``: ``-w_comfort`` x the squared accelerations of the executed command normalised by the
  chair's limits: (a / a_max)² + (α / α_max)²;
* ``curb_margin``: ``-w_margin`` x, for each side that is a drop or a wall, how far the chair's side
  is inside ``safe_margin_m`` of that edge as a fraction of it (0 outside, 1 at the edge, more beyond);
* ``collision`` / ``fall``: ``-w_collision`` / ``-w_fall`` on the step it happens (the episode ends);
* ``goal``: ``+w_goal`` on reaching the final goal.

The safety cost (safe-RL convention, separate from the reward) is ``cost_fall`` on a fall plus
``cost_collision`` on a collision, plus ``cost_margin`` while a chair side overhangs a drop edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.errors import ConfigError

TERMS = ("progress", "follow", "comfort", "curb_margin", "collision", "fall", "goal")


@dataclass(frozen=True)
class RewardConf:
    """Weights of the reward terms and of the safety cost (dimensionless unless stated)."""

    w_progress: float = 1.0
    """Per metre of progress toward the goal."""
    w_follow: float = 0.1
    follow_target: Literal["intent", "stick"] = "intent"
    w_comfort: float = 0.01
    w_margin: float = 0.2
    safe_margin_m: float = 0.3
    """Distance between the chair's side and a drop/wall edge below which the margin term acts."""
    margin_penalty_max: float | None = None
    """Cap of one side's unweighted margin penalty (None: none; 1 = at the edge). A chair that left the
    sidewalk down a curb cut and drives on in the street would otherwise pay more every metre away."""
    chair_half_width_m: float = 0.35
    """Half the chair's width (the seat box of the URDF: 0.70 m)."""
    w_collision: float = 10.0
    w_fall: float = 20.0
    w_goal: float = 10.0
    cost_fall: float = 1.0
    cost_collision: float = 1.0
    cost_margin: float = 0.1

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, float) and value < 0.0:
                raise ConfigError(f"RewardConf.{name} must be >= 0, got {value}")
        if self.margin_penalty_max is not None and not self.margin_penalty_max > 0.0:
            raise ConfigError("RewardConf.margin_penalty_max must be > 0 or None")
        if not self.safe_margin_m > 0.0:
            raise ConfigError("RewardConf.safe_margin_m must be > 0")
        if self.follow_target not in ("intent", "stick"):
            raise ConfigError(f"RewardConf.follow_target must be intent or stick, got {self.follow_target!r}")


def margin_penalty(conf: RewardConf, margin_m: float) -> float:
    """The unweighted margin penalty of one side: (safe - margin) / safe when margin < safe, else 0,
    capped at ``margin_penalty_max``."""
    if margin_m >= conf.safe_margin_m:
        return 0.0
    pen = (conf.safe_margin_m - margin_m) / conf.safe_margin_m
    return pen if conf.margin_penalty_max is None else min(pen, conf.margin_penalty_max)


def reward_terms(
    conf: RewardConf,
    *,
    progress_m: float,
    command: tuple[float, float],
    previous_command: tuple[float, float],
    wanted: tuple[float, float],
    full_scale: tuple[float, float],
    accel_limits: tuple[float, float],
    dt_s: float,
    side_margins_m: tuple[float | None, float | None],
    fell: bool,
    collided: bool,
    reached_goal: bool,
) -> tuple[dict[str, float], float]:
    """The weighted terms of one step and its safety cost.

    ``command``/``previous_command``/``wanted`` are (v m/s, ω rad/s); ``side_margins_m`` the (right,
    left) distances from the chair's side to a drop or wall edge (None where the edge is flush).
    """
    dv = (command[0] - wanted[0]) / full_scale[0]
    dw = (command[1] - wanted[1]) / full_scale[1]
    av = (command[0] - previous_command[0]) / dt_s / accel_limits[0]
    aw = (command[1] - previous_command[1]) / dt_s / accel_limits[1]
    margin = 0.0
    overhang = False
    for m in side_margins_m:
        if m is not None:
            margin += margin_penalty(conf, m)
            overhang |= m < 0.0
    terms = {
        "progress": conf.w_progress * progress_m,
        "follow": -conf.w_follow * (dv * dv + dw * dw),
        "comfort": -conf.w_comfort * (av * av + aw * aw),
        "curb_margin": -conf.w_margin * margin,
        "collision": -conf.w_collision if collided else 0.0,
        "fall": -conf.w_fall if fell else 0.0,
        "goal": conf.w_goal if reached_goal else 0.0,
    }
    cost = (conf.cost_fall if fell else 0.0) + (conf.cost_collision if collided else 0.0)
    cost += conf.cost_margin if overhang else 0.0
    return terms, cost


class PathTracker:
    """Station (arc length s, lateral offset + left) of the chair along a polyline, tracked step by step.

    ``reset`` searches every segment; ``update`` only the current one and its neighbours (wrapping
    round a closed loop), so a loop's start is not mistaken for its end and a step costs microseconds.
    At a vertex the lateral offset is the distance to the vertex (a lower bound of the mitred edge's).
    """

    def __init__(self, path_xy, closed: bool = False):
        xy = np.asarray(path_xy, dtype=float)
        seg = np.diff(xy, axis=0)
        length = np.linalg.norm(seg, axis=1)
        self._a = xy[:-1].tolist()
        self._d = (seg / length[:, None]).tolist()
        self._len = length.tolist()
        self._s0 = np.concatenate([[0.0], np.cumsum(length)]).tolist()
        self.length_m = float(self._s0[-1])
        self.closed = closed
        self.k = 0

    def _project(self, k: int, x: float, y: float) -> tuple[float, float, float]:
        """(distance, s, lateral) of (x, y) on segment k."""
        ax, ay = self._a[k]
        dx, dy = self._d[k]
        u = min(max((x - ax) * dx + (y - ay) * dy, 0.0), self._len[k])
        rx, ry = x - ax - u * dx, y - ay - u * dy
        dist = (rx * rx + ry * ry) ** 0.5
        cross = dx * ry - dy * rx
        return dist, self._s0[k] + u, dist if cross >= 0.0 else -dist

    def reset(self, x: float, y: float) -> tuple[float, float]:
        best = min(range(len(self._len)), key=lambda k: self._project(k, x, y)[0])
        self.k = best
        _, s, lat = self._project(best, x, y)
        return s, lat

    def update(self, x: float, y: float) -> tuple[float, float]:
        n, k0 = len(self._len), self.k
        best = self._project(k0, x, y)
        for k in (k0 - 1, k0 + 1):  # the neighbours; on a tie the earlier candidate stays, as min()
            if not 0 <= k < n:
                if not self.closed:
                    continue
                k %= n
            cand = self._project(k, x, y)
            if cand[0] < best[0]:
                best, k0 = cand, k
        self.k = k0
        return best[1], best[2]
