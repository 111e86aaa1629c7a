"""The kidnapping of §3.7.2 in the simulator: the chair is lifted mid-route and set down elsewhere.

A scenario's ``kidnap: {at_s, move_m, turn_deg}`` (or the ``kidnap`` reset option of ``SidewalkEnv``)
makes the env, at the first control step at or after ``at_s`` seconds, take the chair off the ground and
set it down at rest ``move_m`` metres further along the user's path (on the path, so on the sidewalk),
its heading turned by ``turn_deg`` degrees from the path's direction there. The wheel encoders are
re-zeroed with the wheels, so the odometry sees nothing of the transport: only the GPS (and the laser)
tell the controller the chair is somewhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError
from classic.types import Pose2D


@dataclass(frozen=True)
class KidnapConf:
    """One transport of the chair during an episode (s, m, degrees)."""

    at_s: float
    """Episode time (s) of the transport."""
    move_m: float
    """Where it is set down: this far (m) along the user's path from where it was lifted (< 0: back)."""
    turn_deg: float = 0.0
    """Its heading there: the path's direction turned by this (degrees, CCW)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.at_s) and self.at_s > 0.0):
            raise ConfigError(f"kidnap.at_s must be a time > 0 s, got {self.at_s}")
        if not (math.isfinite(self.move_m) and math.isfinite(self.turn_deg)):
            raise ConfigError("kidnap.move_m and kidnap.turn_deg must be finite")


def set_down_pose(path_xy: np.ndarray, x_m: float, y_m: float, conf: KidnapConf) -> Pose2D:
    """Where the chair lifted at (x, y) is set down: ``conf.move_m`` along ``path_xy`` (N, 2) from the
    point of the path nearest (x, y), clamped to the path's ends; heading the path's there + ``turn_deg``."""
    xy = np.asarray(path_xy, float)
    seg = np.diff(xy, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(length)])
    l2 = np.maximum(length**2, 1e-12)
    f = np.clip(((x_m - xy[:-1, 0]) * seg[:, 0] + (y_m - xy[:-1, 1]) * seg[:, 1]) / l2, 0.0, 1.0)
    near = xy[:-1] + f[:, None] * seg
    k = int(np.argmin(np.hypot(near[:, 0] - x_m, near[:, 1] - y_m)))
    s = float(np.clip(s0[k] + f[k] * length[k] + conf.move_m, 0.0, s0[-1]))
    j = int(min(max(np.searchsorted(s0, s, side="right") - 1, 0), len(seg) - 1))
    u = (s - s0[j]) / max(length[j], 1e-12)
    px, py = xy[j] + u * seg[j]
    heading = math.atan2(seg[j, 1], seg[j, 0]) + math.radians(conf.turn_deg)
    return Pose2D(float(px), float(py), math.atan2(math.sin(heading), math.cos(heading)))


__all__ = ["KidnapConf", "set_down_pose"]
