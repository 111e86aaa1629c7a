"""The ground the chair has stood on, and how far it may back up over it (project addition).

The tilted laser looks ahead only (§C.2.6). Behind the chair the perception knows only what the scan
line saw before the chair drove there, and the drop memory forgets sidewalk edges by time
(``edge_memory_s``), so a chair backed up by its user at 0.3 m/s for three seconds travels a metre over
ground nothing has looked at. In the 2026-12-25 failure-start set four of the stack's six falls and
collisions began that way: the seat into a wall, a drive wheel off a curb (docs/experiments.md,
2026-12-25 afternoon). Ground that the chair's own footprint has covered is known to carry it.

:class:`DrivenGround` keeps the chair's recent poses in the odometry frame (a new one every
``spacing_m`` of travel or ``turn_rad`` of turn, the last ``length_m`` of them); :meth:`reverse_room_m`
is how far the chair can back along an arc with every corner of its ground-contact box (the wheels'
and castors' box of :func:`classic.arbitration.footprint.footprint_boxes`) inside the footprint of one
of those poses or of where it stands. Unknown ground stays unknown: there is no room on it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from classic.arbitration.footprint import arc_poses_complex, box_signed_distance
from classic.errors import ConfigError
from classic.types import Pose2D


@dataclass(frozen=True)
class DrivenGroundConf:
    """Settings of the driven-ground trace (m, rad)."""

    spacing_m: float = 0.05
    """A pose is kept every this much travel of the axle..."""
    turn_rad: float = 0.05
    """...or this much turn."""
    length_m: float = 15.0
    """Poses farther than this along the trace (travel and turn at the box's reach) are dropped."""
    max_poses: int = 400
    """Cap on the poses kept."""
    step_m: float = 0.05
    """Spacing of the checked positions along the backing arc."""
    horizon_m: float = 1.0
    """Farthest backing distance checked (the room reported is at most this)."""
    tolerance_m: float = 0.01
    """A corner this close outside a kept footprint still counts as on it (the poses' spacing)."""

    def __post_init__(self) -> None:
        for name in ("spacing_m", "turn_rad", "length_m", "step_m", "horizon_m"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"DrivenGroundConf.{name} must be > 0, got {getattr(self, name)!r}")
        if self.max_poses < 1 or self.tolerance_m < 0.0:
            raise ConfigError("DrivenGroundConf: max_poses >= 1 and tolerance_m >= 0")


class DrivenGround:
    """``reset()``, ``update(pose)`` every tick (odometry frame), ``reverse_room_m(pose, v, ω)`` on demand.

    ``box`` is the ground-contact box (x_min, x_max, half width) m in the body frame."""

    def __init__(self, box: tuple[float, float, float], conf: DrivenGroundConf | None = None):
        self.conf = conf or DrivenGroundConf()
        x0, x1, h = box
        if not (x0 < x1 and h > 0.0):
            raise ConfigError(f"DrivenGround: the box needs x_min < x_max and a half width > 0, got {box!r}")
        self.box = (float(x0), float(x1), float(h))
        self._corners = np.array([complex(x0, -h), complex(x0, 0.0), complex(x0, h), complex(x1, -h), complex(x1, h)])
        self._reach_m = max(math.hypot(max(abs(x0), abs(x1)), h), 1e-6)
        self.reset()

    def reset(self) -> None:
        """Nothing driven yet (a new episode, or the memories cleared after a transport)."""
        self._poses: deque[tuple[complex, float, float]] = deque()  # (x + iy, θ, distance along the trace)
        self._along_m = 0.0

    def __len__(self) -> int:
        return len(self._poses)

    def update(self, pose: Pose2D) -> None:
        """The chair stands at ``pose``: keep it if it moved or turned enough since the last one kept."""
        c = self.conf
        z = complex(pose.x_m, pose.y_m)
        if self._poses:
            z0, th0, _ = self._poses[-1]
            moved, turned = abs(z - z0), abs(math.remainder(pose.theta_rad - th0, math.tau))
            if moved < c.spacing_m and turned < c.turn_rad:
                return
            self._along_m += moved + turned * self._reach_m
        self._poses.append((z, float(pose.theta_rad), self._along_m))
        while len(self._poses) > c.max_poses or self._along_m - self._poses[0][2] > c.length_m:
            self._poses.popleft()

    def reverse_room_m(self, pose: Pose2D, v_m_s: float, omega_rad_s: float) -> float:
        """Backing distance (m, at most ``horizon_m``) along the arc of (``v_m_s`` < 0, ``omega_rad_s``)
        over which every corner of the box stays on ground a kept footprint (or the current one) covered."""
        c = self.conf
        n = round(c.horizon_m / c.step_m) + 1
        curvature = omega_rad_s / abs(v_m_s) if v_m_s != 0.0 else 0.0
        p, th = arc_poses_complex(np.array([-1.0]), np.array([curvature]), np.array([c.horizon_m]), n)
        here = complex(pose.x_m, pose.y_m)
        heading = np.exp(1j * pose.theta_rad)
        # the box's corners at each checked pose, odometry frame (n, 5)
        corners = here + heading * (p[0][:, None] + self._corners[None, :] * np.exp(1j * th[0])[:, None])
        kept = [*self._poses, (here, float(pose.theta_rad), 0.0)]
        zq = np.array([q[0] for q in kept])
        thq = np.array([q[1] for q in kept])
        # each corner in each kept pose's body frame (n, 5, N): on ground if inside one footprint
        local = (corners[..., None] - zq) * np.exp(-1j * thq)
        inside = box_signed_distance(local.real, local.imag, self.box) <= c.tolerance_m
        on_ground = inside.any(axis=-1).all(axis=-1)
        off = np.flatnonzero(~on_ground)
        k = int(off[0]) - 1 if len(off) else n - 1
        return max(k, 0) * c.step_m
