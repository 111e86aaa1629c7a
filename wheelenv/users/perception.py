"""What the simulated user sees of the TRUE world and when they notice it.

:class:`SeenWorld` is the world as the user's eyes can know it, built once per episode (or leg) from the
simulator's :class:`~wheelenv.world.layout.Layout` and the user's path: every obstacle and hole as a
hazard with a centre, a bounding radius and a box in the path's (arc length s, lateral d + left) frame,
and the sidewalk's edges (drop, wall or flush) as lateral bounds. Never the controller's estimate.

:class:`Perception` decides, every tick, which hazards the user has *noticed*: a hazard is seen when it
lies within the field of view (±``fov_deg`` about the chair's heading) and range (``upright_range_m``
for obstacles, ``flush_range_m`` for holes) while the user is attentive; it is noticed
``reaction_s`` later and stays noticed (people remember a bin they saw). A hazard not yet noticed does
not exist for the driver. Low vision (:class:`LowVisionConf`) shortens the ranges, adds to the reaction
time and misses each hole and each low (drop) edge with a probability, drawn once per episode from the
seeded generator: same seed, same misses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from wheelenv.world.layout import station_on

UPRIGHT, FLUSH = 0, 1
"""Hazard classes: upright obstacles (seen far) and flush holes (seen late)."""


@dataclass(frozen=True)
class PerceptionConf:
    """A seated adult's view of the sidewalk (SI units, angles in degrees)."""

    fov_deg: float = 100.0
    """Half-angle of the field of view about the heading (eyes and head, not the fovea)."""
    upright_range_m: float = 10.0
    """Range at which an upright obstacle (pole, bin, tree, bench, bike, box) is seen."""
    flush_range_m: float = 4.0
    """Range at which a flush hole is seen (looking down from a seat)."""
    reaction_s: float = 0.7
    """Time from first sight to noticing (perception-reaction time)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.fov_deg <= 180.0:
            raise ValueError(f"fov_deg {self.fov_deg} must be in (0, 180]")
        if not (self.upright_range_m > 0.0 and self.flush_range_m > 0.0):
            raise ValueError("upright_range_m and flush_range_m must be > 0")
        if not 0.0 <= self.reaction_s <= 10.0:
            raise ValueError(f"reaction_s {self.reaction_s} must be in [0, 10] s")


@dataclass(frozen=True)
class LowVisionConf:
    """Low vision: shorter ranges, later noticing, flush holes and low edges missed."""

    range_factor: float = 0.5
    """Multiplies both ranges."""
    extra_reaction_s: float = 0.8
    miss_flush_prob: float = 0.3
    """Probability that a hole is never noticed (drawn per hole and episode)."""
    miss_edge_prob: float = 0.3
    """Probability that a drop edge is not kept clear of (drawn per side and episode)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.range_factor <= 1.0:
            raise ValueError(f"range_factor {self.range_factor} must be in (0, 1]")
        if not 0.0 <= self.extra_reaction_s <= 10.0:
            raise ValueError(f"extra_reaction_s {self.extra_reaction_s} must be in [0, 10] s")
        for name in ("miss_flush_prob", "miss_edge_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} {getattr(self, name)} must be in [0, 1]")


@dataclass(frozen=True)
class Edges:
    """The sidewalk's lateral bounds in the path frame (m, + left) and what lies beyond each."""

    right_m: float
    left_m: float
    right_kind: str = "drop"
    left_kind: str = "drop"


class SeenWorld:
    """The layout's hazards and edges in the frame of the user's path (precomputed, numpy arrays).

    ``xy`` (N, 2) centres, ``radius`` (N,) bounding radii, ``kind`` (N,) UPRIGHT / FLUSH, and the
    path-frame boxes ``s_lo``, ``s_hi``, ``d_lo``, ``d_hi`` (N,) of their footprints.
    """

    def __init__(self, footprints: list[np.ndarray], kinds: list[int], path_xy: np.ndarray, edges: Edges):
        self.edges = edges
        self.path_xy = np.asarray(path_xy, dtype=float)
        seg = np.diff(self.path_xy, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        seg_dir, s0 = seg / seg_len[:, None], np.concatenate([[0.0], np.cumsum(seg_len)])
        n = len(footprints)
        self.polygons = [Polygon(pts) for pts in footprints]
        """The footprints (world frame, m), for what a turn on the spot sweeps."""
        self.kind = np.asarray(kinds, dtype=int).reshape(n)
        self.xy = np.zeros((n, 2))
        self.radius = np.zeros(n)
        self.s_lo, self.s_hi, self.d_lo, self.d_hi = (np.zeros(n) for _ in range(4))
        for i, pts in enumerate(footprints):
            pts = np.asarray(pts, dtype=float)
            centre = pts.mean(axis=0)
            self.xy[i] = centre
            self.radius[i] = float(np.max(np.linalg.norm(pts - centre, axis=1)))
            s, d = station_on(self.path_xy, seg_dir, seg_len, s0, False, pts[:, 0], pts[:, 1])
            self.s_lo[i], self.s_hi[i], self.d_lo[i], self.d_hi[i] = s.min(), s.max(), d.min(), d.max()

    def __len__(self) -> int:
        return len(self.kind)

    @classmethod
    def from_layout(cls, layout, path_xy) -> SeenWorld:
        """Obstacle footprints (upright) and holes (flush) of ``layout``; its edges at ± half the width
        (a wall stands ``wall_gap_m`` further out)."""
        footprints = [np.asarray(o.footprint.exterior.coords)[:-1] for o in layout.obstacles]
        footprints += [np.asarray(h.polygon.exterior.coords)[:-1] for h in layout.holes]
        kinds = [UPRIGHT] * len(layout.obstacles) + [FLUSH] * len(layout.holes)
        sw = layout.conf.sidewalk
        half = 0.5 * sw.width_m

        def bound(kind: str) -> float:
            return half + (sw.wall_gap_m if kind == "wall" else 0.0)

        right, left = layout.right_edge_type, layout.left_edge_type
        return cls(footprints, kinds, path_xy, Edges(-bound(right), bound(left), right, left))

    @classmethod
    def open(cls, path_xy) -> SeenWorld:
        """No hazards and no edges (a user driving on a path alone, as in unit tests)."""
        return cls([], [], path_xy, Edges(-math.inf, math.inf, "flush", "flush"))


class Perception:
    """Which hazards of a :class:`SeenWorld` the user has noticed (module docstring)."""

    def __init__(self, conf: PerceptionConf, rng: np.random.Generator, low_vision: LowVisionConf | None = None):
        self.conf = conf
        self.rng = rng
        self.low_vision = low_vision
        lv = low_vision
        factor = lv.range_factor if lv else 1.0
        self._range = np.array([conf.upright_range_m, conf.flush_range_m]) * factor
        self.reaction_s = conf.reaction_s + (lv.extra_reaction_s if lv else 0.0)
        self._cos_fov = math.cos(math.radians(conf.fov_deg))
        self.world = SeenWorld.open(np.array([[0.0, 0.0], [1.0, 0.0]]))
        self.noticed_at = np.zeros(0)

    def reset(self, world: SeenWorld) -> None:
        """A new episode or leg: nothing seen yet; low vision's misses drawn now."""
        self.world = world
        n = len(world)
        self.seen_at = np.full(n, math.inf)
        self.noticed_at = np.full(n, math.inf)
        lv = self.low_vision
        draws = self.rng.random(n + 2)  # always n + 2 draws: the stream does not depend on what is missed
        self.missed = (world.kind == FLUSH) & (draws[:n] < (lv.miss_flush_prob if lv else 0.0))
        p_edge = lv.miss_edge_prob if lv else 0.0
        e = world.edges
        self.edge_missed = (
            e.right_kind == "drop" and draws[n] < p_edge,
            e.left_kind == "drop" and draws[n + 1] < p_edge,
        )
        self._pending = np.flatnonzero(~self.missed)
        """Hazards not yet seen (and not missed): the only ones looked at each tick."""
        self._ranges = self._range[world.kind]

    def update(self, t_s: float, x_m: float, y_m: float, heading_rad: float, attentive: bool = True) -> np.ndarray:
        """Look once (at the chair's true pose); the boolean mask of the hazards noticed by ``t_s``."""
        idx = self._pending
        if attentive and len(idx):
            w = self.world
            dx, dy = w.xy[idx, 0] - x_m, w.xy[idx, 1] - y_m
            dist = np.hypot(dx, dy)
            near = np.maximum(dist - w.radius[idx], 0.0)
            ahead = (dx * math.cos(heading_rad) + dy * math.sin(heading_rad)) / np.maximum(dist, 1e-9)
            # within view: the centre within the half-angle, or the footprint over the chair
            in_view = (near <= self._ranges[idx]) & ((ahead >= self._cos_fov) | (dist <= w.radius[idx]))
            if in_view.any():
                hit = idx[in_view]
                self.seen_at[hit] = t_s
                self.noticed_at[hit] = t_s + self.reaction_s
                self._pending = idx[~in_view]
        return self.noticed_at <= t_s + 1e-9
