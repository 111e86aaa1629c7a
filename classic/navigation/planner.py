"""PlanAlgo (§B.3, §C.4.3): the list of points NavPointToPoint follows, and far-obstacle detours.

* :func:`plan_route` — §B.3 steps 1 and 3: the GPX route transposed onto the sidewalk (§2.17,
  :meth:`classic.navigation.route.Route.offset`) and cut into points at most ``spacing_m`` apart, every vertex
  (street corner) kept as a point. A spacing ≤ 2R makes the R circles of NavPointToPoint tile the path
  (§C.4.2: "bring the points of the list closer together").
* :func:`avoid_far_obstacle` — §C.4.3, Fig C.8: a far obstacle ahead produces two points before it and
  two after it, offset sideways to the right or to the left "according to the position and size of the
  obstacle" and "the distance separating the robot from the sidewalk's edges". The lateral room on
  each side is the curb margin on that side (path to the edge, as MRDD/MRDG give it) minus the part of
  the sidewalk the obstacle takes; the chair needs its width plus the obstacle clearance plus the edge
  margin. The roomier side that fits is chosen; if neither fits the result is :class:`Blocked` (the
  arbiter stops the chair). The detour's lateral offset is the smallest that clears the obstacle.

All positions are ENU metres in the route's frame; lateral offsets are + to the left of the direction
of travel.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.errors import ConfigError, WheelnavError
from classic.navigation.navigator import path_arclength, point_at
from classic.navigation.route import Route

log = logging.getLogger(__name__)


class PlanError(WheelnavError):
    """PlanAlgo was given unusable input (non-finite positions, an index outside the list)."""


@dataclass(frozen=True)
class PlanConf:
    """PlanAlgo settings (m)."""

    side: Literal["right", "left"] = "right"
    """Sidewalk the route is transposed onto (§2.17)."""
    offset_m: float = 4.0
    """Lateral distance of the sidewalk path from the GPX centreline."""
    spacing_m: float = 2.0
    """Largest distance between consecutive points (≤ 2R so the R = 1 m circles tile the path)."""
    clearance_m: float = 0.3
    """Free space kept between the chair's side and a far obstacle."""
    edge_margin_m: float = 0.1
    """Space kept between the chair's side and the sidewalk's edge (§C.4.6: 5-10 cm on narrow ones)."""
    detour_gap_m: float = 2.0
    """Along-path distance between the two points before (and the two after) the obstacle."""
    detour_ramp_m: float = 3.0
    """Along-path length over which the chair moves sideways onto (and back from) the detour."""
    chair_length_front_m: float = 0.85
    """How far the chair extends ahead of its reference point (the URDF footprint: −0.25 to 0.85)."""
    unknown_edge_lateral_m: float = 1.0
    """Largest lateral offset (m) of a detour toward a side with no known edge (margin ``math.inf``):
    the nominal deviation is allowed up to this (the project's bound, not the thesis'; it clears a
    0.3 m-radius obstacle on the path: 0.3 + clearance 0.3 + half-width 0.35 = 0.95 m)."""

    min_lead_m: float = 0.5
    """With the chair's position given, the detour is planned while the obstacle's near side (less the
    clearance and the chair's front) is at least this far ahead of the chair (m): an obstacle first seen
    on the scan's ground contact line (2.19 m ahead) is still a far one (§C.4.3)."""

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ConfigError(f"PlanConf.side must be 'right' or 'left', got {self.side!r}")
        for name in ("offset_m", "spacing_m", "detour_gap_m", "detour_ramp_m"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"PlanConf.{name} must be > 0, got {getattr(self, name)}")
        for name in ("clearance_m", "edge_margin_m", "chair_length_front_m", "unknown_edge_lateral_m", "min_lead_m"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"PlanConf.{name} must be >= 0, got {getattr(self, name)}")


def plan_route(
    route: Route, side: str | None = None, offset_m: float | None = None, conf: PlanConf | None = None
) -> np.ndarray:
    """The point list (M, 2), ENU m: ``route`` on the ``side`` sidewalk at ``offset_m``, densified.

    ``side``/``offset_m`` default to the configuration's; ``offset_m = 0`` keeps the centreline.
    """
    conf = conf or PlanConf()
    side = conf.side if side is None else side
    offset_m = conf.offset_m if offset_m is None else float(offset_m)
    path = route if offset_m == 0.0 else route.offset(side, offset_m)
    points = path.densify(conf.spacing_m)
    log.info(
        "planned %d points (%.1f m, spacing <= %.2f m) on the %s sidewalk at %.2f m",
        len(points),
        path.total_length_m,
        conf.spacing_m,
        side,
        offset_m,
    )
    return points


@dataclass(frozen=True)
class Detour:
    """A new point list that bypasses a far obstacle (or the old one when it is not in the way)."""

    points: np.ndarray
    """(M, 2) ENU m; NavPointToPoint resumes at ``first_index``."""
    side: Literal["left", "right", "none"]
    lateral_m: float
    """Signed lateral offset of the four detour points (+ left), 0 when ``side == "none"``."""
    first_index: int
    """Index NavPointToPoint resumes at: the current index (points before it are kept as they were)."""
    room_left_m: float
    room_right_m: float


@dataclass(frozen=True)
class Blocked:
    """Neither side has room for the chair: the arbiter must stop."""

    reason: str
    room_left_m: float
    room_right_m: float
    needed_m: float

    def __bool__(self) -> bool:  # "if plan:" reads as "if there is a way through"
        return False


def project_on_path(points: np.ndarray, s_cum: np.ndarray, first: int, p: np.ndarray) -> tuple[float, float, int]:
    """(arc length m, signed lateral offset m, + left, segment index) of p's projection on points[first-1:]
    (``s_cum``: the arc length at each point, :func:`classic.navigation.navigator.path_arclength`)."""
    i0 = max(first - 1, 0)
    a, b = points[i0:-1], points[i0 + 1 :]
    d = b - a
    l2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    f = np.clip(np.einsum("ij,ij->i", p - a, d) / l2, 0.0, 1.0)
    j = int(np.argmin(np.hypot(*(a + f[:, None] * d - p).T)))
    u = d[j] / math.sqrt(l2[j])
    lateral = float(u[0] * (p - a[j])[1] - u[1] * (p - a[j])[0])
    return float(s_cum[i0 + j] + f[j] * math.sqrt(l2[j])), lateral, i0 + j


def _left_normal_at(points: np.ndarray, s_cum: np.ndarray, s: float) -> np.ndarray:
    i = min(max(int(np.searchsorted(s_cum, s, side="right")) - 1, 0), len(points) - 2)
    u = (points[i + 1] - points[i]) / np.hypot(*(points[i + 1] - points[i]))
    return np.array([-u[1], u[0]])


def avoid_far_obstacle(
    points,
    current_index: int,
    obstacle_xy,
    obstacle_radius_m: float,
    margin_right_m: float,
    margin_left_m: float,
    chair_half_width_m: float = 0.35,
    conf: PlanConf | None = None,
    chair_xy=None,
) -> Detour | Blocked:
    """Four detour points around a far obstacle (§C.4.3, Fig C.8), or :class:`Blocked`.

    ``points`` (M, 2) ENU m is the current list and ``current_index`` the point NavPointToPoint is
    heading for; ``obstacle_xy`` (ENU m) and ``obstacle_radius_m`` describe the obstacle (a disc);
    ``margin_right_m``/``margin_left_m`` are the lateral distances from the path to the right and left
    sidewalk edges abreast the obstacle (MRDD/MRDG measured from the chair's centre line), each >= 0
    or ``math.inf`` for an absent edge (no known limit: the detour's nominal offset toward that side is
    allowed up to ``conf.unknown_edge_lateral_m``); the chair is ``2·chair_half_width_m`` wide. Two
    points sit before the obstacle (``detour_gap_m`` apart, the second abreast its near edge less the
    chair's front overhang) and two after it (the first abreast its far edge), all at the same lateral
    offset; the list's points from the start of the ramp to its end are replaced. Raises
    :class:`PlanError` for bad input (NaN, a negative margin).
    """
    conf = conf or PlanConf()
    pts = np.asarray(points, dtype=float)
    obs = np.asarray(obstacle_xy, dtype=float).reshape(-1)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise PlanError(f"points must be a finite (M>=2, 2) array, got shape {pts.shape}")
    if (
        obs.shape != (2,)
        or not np.all(np.isfinite(obs))
        or not all(math.isfinite(v) for v in (obstacle_radius_m, chair_half_width_m))
    ):
        raise PlanError("obstacle position, radius and chair width must be finite")
    for name, m in (("margin_right_m", margin_right_m), ("margin_left_m", margin_left_m)):
        if not (m >= 0.0):  # NaN fails too; math.inf (an absent edge) passes
            raise PlanError(f"{name} must be >= 0 or math.inf (no known edge), got {m!r}")
    if obstacle_radius_m < 0.0 or chair_half_width_m <= 0.0:
        raise PlanError("obstacle radius must be >= 0 and the chair half-width > 0")
    if not 0 <= current_index < len(pts):
        raise PlanError(f"current_index {current_index} outside the list of {len(pts)} points")
    s_cum = path_arclength(pts)
    s_obs, c, _ = project_on_path(pts, s_cum, current_index, obs)
    r, w = float(obstacle_radius_m), float(chair_half_width_m)
    # lateral room between the obstacle and each edge, and what the chair needs to pass there
    room_left = margin_left_m - (c + r)
    room_right = margin_right_m + (c - r)
    needed = 2.0 * w + conf.clearance_m + conf.edge_margin_m
    if abs(c) >= r + w + conf.clearance_m:
        log.debug("far obstacle %.2f m beside the path: no detour needed", c)
        return Detour(pts, "none", 0.0, current_index, room_left, room_right)
    offsets = {"left": c + r + conf.clearance_m + w, "right": c - r - conf.clearance_m - w}
    known = {"left": math.isfinite(margin_left_m), "right": math.isfinite(margin_right_m)}
    rooms = {"left": room_left, "right": room_right}
    # a measured side fits when its room does; an unknown one when the nominal offset is within the bound
    fits = {k: rooms[k] >= needed if known[k] else abs(offsets[k]) <= conf.unknown_edge_lateral_m for k in rooms}
    if not any(fits.values()):
        log.info(
            "far obstacle blocks the sidewalk: room left %.2f m, right %.2f m, need %.2f m",
            room_left,
            room_right,
            needed,
        )
        reason = "no room on either side of the obstacle"
        if not all(known.values()):
            reason += f" (nominal offset beyond {conf.unknown_edge_lateral_m:.2f} m toward an unknown edge)"
        return Blocked(reason, room_left, room_right, needed)
    if fits["left"] and fits["right"]:
        if known["left"] and known["right"]:
            side = "left" if room_left >= room_right else "right"
        elif known["left"] != known["right"]:
            side = "left" if known["left"] else "right"  # a measured room before an unknown one
        else:  # both unknown: as two equal margins, the roomier side is away from the obstacle
            side = "left" if abs(offsets["left"]) <= abs(offsets["right"]) else "right"
    else:
        side = "left" if fits["left"] else "right"
    lateral = offsets[side]
    # along the path: abreast the obstacle's extent, widened by the chair's overhang front and back
    s_near = s_obs - r - conf.clearance_m - conf.chair_length_front_m
    s_far = s_obs + r + conf.clearance_m + conf.chair_length_front_m
    s_along = [s_near - conf.detour_gap_m, s_near, s_far, s_far + conf.detour_gap_m]
    s_start = s_along[0] - conf.detour_ramp_m  # leave the path here ...
    s_min = _s_of(pts, s_cum, current_index)  # the first point must lie ahead of this
    if chair_xy is not None:
        s_chair = _chair_station(pts, s_cum, current_index, chair_xy)
        s_min = s_chair + 0.5 * conf.min_lead_m
        if s_near >= s_chair + conf.min_lead_m:
            s_along[0] = max(s_along[0], 0.5 * (s_chair + s_near))
            s_start = max(s_along[0] - conf.detour_ramp_m, s_chair)
    s_end = s_along[-1] + conf.detour_ramp_m  # ... and be back on it here
    if s_along[0] < s_min - 1e-9 or s_end > s_cum[-1]:
        log.info("far obstacle too close to the current point or to the end for a planned detour")
        return Blocked("obstacle too close for a planned detour (reactive mode)", room_left, room_right, needed)
    new = np.array([point_at(pts, s_cum, s) + lateral * _left_normal_at(pts, s_cum, s) for s in s_along])
    before = [k for k in range(current_index, len(pts)) if s_cum[k] < s_start - 1e-9]
    keep_head = pts[: before[-1] + 1] if before else pts[:current_index]
    after = np.nonzero(s_cum > s_end + 1e-9)[0]
    back = point_at(pts, s_cum, s_end)
    tail = np.vstack([back, pts[after]]) if len(after) else back[None]
    out = np.vstack([keep_head, new, tail])
    log.info(
        "far obstacle at s=%.1f m: detour %s by %.2f m (room left %.2f m, right %.2f m)",
        s_obs,
        side,
        lateral,
        room_left,
        room_right,
    )
    return Detour(out, side, float(lateral), current_index, room_left, room_right)


def _chair_station(points: np.ndarray, s_cum: np.ndarray, current_index: int, chair_xy) -> float:
    """Arc length (m) of the chair's position projected on the list about the current point."""
    xy = np.asarray(chair_xy, dtype=float).reshape(-1)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise PlanError(f"chair_xy must be a finite (x, y), got {chair_xy!r}")
    return project_on_path(points, s_cum, current_index, xy)[0]


def _s_of(points: np.ndarray, s_cum: np.ndarray, index: int) -> float:
    return float(s_cum[index - 1]) if index > 0 else 0.0
