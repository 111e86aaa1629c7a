"""A short memory of hazard points seen by the laser, kept in the odometry frame (the project's, not the
thesis': its tilted laser sees only one line ahead, and §C.4's reflexes act on that line alone).

The chair's footprint reaches places the scan line no longer covers: a hole that has passed under the
line, the tree beside the seat while the chair turns in place at its stopping distance, the bin behind
it while it reverses. :class:`HazardMemory` keeps the points of earlier scans so that the arbiter's swept
guard (:func:`classic.arbitration.footprint.swept_guard`) can check those motions too.

Points are kept in the odometry frame (:attr:`classic.controller.ClassicalController.odometry_pose`:
the localizer's prediction steps alone, which no GPS correction moves), so a remembered point stays where
the real one is relative to the chair. A point is forgotten once the chair is ``travel_m`` (odometry,
straight line) from where it last saw it, once it is both behind the axle and farther than ``range_m``,
and once it was last seen longer ago than ``max_age_s`` (``edge`` points: ``edge_max_age_s``). The
distance is the chair's displacement, not the distance driven: an impaired user's stick rocking the
chair back and forth in front of a hole drives metres without going anywhere, and forgetting the hole
then let the chair into it (city seed 119: 4 m driven in 112 s of rocking, the hole 1 m ahead).
Points in one grid cell of ``cell_m`` are one: a re-detection refreshes its stamps. Deterministic; no
randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError
from classic.types import HazardSet, Pose2D


@dataclass(frozen=True)
class MemoryConf:
    """How long a :class:`HazardMemory` keeps its points."""

    travel_m: float = 4.0
    """A point is forgotten once the chair is this far (odometry, m) from where it last saw the point."""
    range_m: float = 4.0
    """Points farther than this from the chair (m) are not reported; forgotten once also behind the axle."""
    max_age_s: float = math.inf
    """A point is forgotten this long (s) after it was last seen (inf: never by time alone)."""
    edge_max_age_s: float = math.inf
    """The same for ``edge`` points (a sidewalk's edge, a wall: seen again on every scan)."""
    cell_m: float = 0.05
    """Points closer than this grid cell (m) are one (the latest)."""
    max_points: int = 4000
    """Most points kept; beyond it the farthest from the chair are forgotten first."""

    def __post_init__(self) -> None:
        for name in ("travel_m", "range_m", "max_age_s", "edge_max_age_s"):
            value = getattr(self, name)
            if math.isnan(value) or value < 0.0:
                raise ConfigError(f"MemoryConf.{name} must be >= 0, got {value!r}")
        if not (math.isfinite(self.cell_m) and self.cell_m > 0.0):
            raise ConfigError(f"MemoryConf.cell_m must be finite and > 0, got {self.cell_m}")
        if self.max_points < 1:
            raise ConfigError(f"MemoryConf.max_points must be >= 1, got {self.max_points}")


class HazardMemory:
    """Hazard points (x, y) m in the odometry frame with when (travel m, time s) each was last seen."""

    def __init__(self, conf: MemoryConf | None = None):
        self.conf = conf or MemoryConf()
        self.reset()

    def reset(self) -> None:
        self.xy = np.empty((0, 2))
        """(N, 2) m: the points, odometry frame."""
        self._seen = np.empty((0, 2))  # the chair's odometry position (m) when each was last seen
        self._t = np.empty(0)  # scan time (s) when each was last seen
        self.edge = np.empty(0, dtype=bool)
        """(N,) True for an edge point (module docstring)."""
        self.drop_dir = np.empty((0, 2))
        """(N, 2): unit vector (odometry frame) toward an edge point's lower level, 0 where unknown."""

    def __len__(self) -> int:
        return len(self.xy)

    def update(
        self, body_xy: np.ndarray, edge: np.ndarray, pose: Pose2D, t_s: float, drop_side: np.ndarray | None = None
    ) -> None:
        """Add one scan's points (body frame (N, 2) m, seen from the odometry ``pose``; ``edge`` (N,)
        bool; ``drop_side`` (N,) -1 / 0 / +1, the body-y side of an edge point's lower level, None: all
        0), merge those in one cell, forget the expired. ``t_s``: the scan's time."""
        conf = self.conf
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        body_xy = np.asarray(body_xy, dtype=float).reshape(-1, 2)
        bx, by = body_xy[:, 0], body_xy[:, 1]
        add = np.column_stack([pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by])
        side = np.zeros(len(add)) if drop_side is None else np.asarray(drop_side, dtype=float).reshape(-1)
        xy = np.vstack([self.xy, add])
        direction = np.vstack([self.drop_dir, np.column_stack([-s * side, c * side])])  # body (0, side)
        seen = np.vstack([self._seen, np.full((len(add), 2), (pose.x_m, pose.y_m), dtype=float)])
        t = np.concatenate([self._t, np.full(len(add), float(t_s))])
        edge = np.concatenate([self.edge, np.asarray(edge, dtype=bool).reshape(-1)])
        if len(add):  # one point per cell: the latest (a re-detection refreshes its stamps)
            idx = latest_per_cell(xy, conf.cell_m)
            xy, seen, t, edge, direction = xy[idx], seen[idx], t[idx], edge[idx], direction[idx]
        dx, dy = xy[:, 0] - pose.x_m, xy[:, 1] - pose.y_m
        dist, ahead = np.hypot(dx, dy), c * dx + s * dy > 0.0
        moved = np.hypot(seen[:, 0] - pose.x_m, seen[:, 1] - pose.y_m)
        keep = (moved <= conf.travel_m) & ((dist <= conf.range_m) | ahead)
        keep &= t_s - t <= np.where(edge, conf.edge_max_age_s, conf.max_age_s)
        xy, seen, t, edge, direction, dist = (xy[keep], seen[keep], t[keep], edge[keep], direction[keep], dist[keep])
        if len(xy) > conf.max_points:  # the nearest are the ones that matter
            near = np.sort(np.argsort(dist, kind="stable")[: conf.max_points])
            xy, seen, t, edge, direction = xy[near], seen[near], t[near], edge[near], direction[near]
        self.xy, self._seen, self._t, self.edge, self.drop_dir = xy, seen, t, edge, direction

    def body(self, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame (m) coordinates (x, y) of every point seen from the odometry ``pose``."""
        return pose.to_body(self.xy)

    def hazards(
        self,
        pose: Pose2D,
        within_m: float,
        kind: str,
        ahead_only: bool = False,
        sides: bool = False,
        edge: bool | None = None,
    ) -> HazardSet:
        """The points within ``within_m`` of the odometry ``pose`` (only those ahead of the axle with
        ``ahead_only``) as point hazards of ``kind``, body frame (m), in memory order; ``edge`` the
        memory's flags (None) or that value for all, ``drop_side`` from :meth:`drop_sides` with ``sides``
        (else 0). Arrays (:class:`classic.types.HazardSet`): the controller asks for hundreds each tick."""
        negative = kind == "negative"
        if not len(self.xy):
            return HazardSet.points(negative, (), (), False, ())
        bx, by = self.body(pose)
        near = np.hypot(bx, by) <= within_m
        if ahead_only:
            near &= bx > 0.0
        side = self.drop_sides(pose)[near] if sides else 0
        flags = self.edge[near] if edge is None else edge
        x = bx[near]
        return HazardSet.points(negative, x, by[near], flags, np.broadcast_to(side, len(x)))

    def drop_sides(self, pose: Pose2D, min_lateral: float = 0.5) -> np.ndarray:
        """(N,) int: the body-y side (-1 right, +1 left) each point's lower level lies on, seen from the
        odometry ``pose``; 0 where unknown (:func:`lateral_sides`)."""
        return lateral_sides(self.drop_dir, pose, min_lateral)


def latest_per_cell(xy: np.ndarray, cell_m: float) -> np.ndarray:
    """Sorted indices of the last point (N, 2) in each grid cell of ``cell_m`` (m). The cell (i, j) is
    one int64 key, i·2³² + j (exact for |i|, |j| < 2³¹ cells): a 1-D unique, several times faster than
    ``np.unique(cells, axis=0)`` (its reference, tests/test_hazard_memory.py), same indices."""
    cells = np.floor(xy / cell_m).astype(np.int64)
    key = (cells[:, 0] << 32) + cells[:, 1]
    _, last = np.unique(key[::-1], return_index=True)
    return np.sort(len(xy) - 1 - last)


def lateral_sides(directions: np.ndarray, pose: Pose2D, min_lateral: float = 0.5) -> np.ndarray:
    """(N,) int: the body-y side (-1 right, +1 left) of unit ``directions`` (N, 2, odometry frame) seen
    from the odometry ``pose``; 0 for a zero direction, or one the chair has turned so far from that it
    points mostly ahead or behind (its lateral part below ``min_lateral``)."""
    _, lateral = pose.rotate_to_body(directions)
    return np.where(np.abs(lateral) >= min_lateral, np.sign(lateral), 0.0).astype(int)


__all__ = ["HazardMemory", "MemoryConf", "lateral_sides", "latest_per_cell"]
