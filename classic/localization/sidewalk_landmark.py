"""The sidewalk as a landmark in the closed loop: Den1 / Den2 (§C.4.6) as lateral position measurements.

The curb detector gives, on each scan, the body-frame lateral position ``y`` (m, left +) where the scan
line meets the sidewalk's right edge (Den1) and left edge (Den2), ``x_s`` = the scan line's look-ahead
(2.19 m) ahead of the axle. The edge is a line parallel to the path the navigator follows (the route, or
its §2.17 transposition), at the offset ``e`` (m, left +) from it. With the chair at the offset ``d``
from the path and heading ``φ`` against the segment's direction, the edge is seen at

    y = (e - d - x_s sin φ) / cos φ,

a scalar measurement of ``d`` and ``φ`` (:meth:`EkfLocalizer.update_edge` fuses it, χ² gated at the
localiser's ``gate_prob`` as a GPS fix).

What the controller knows of the sidewalk (:class:`SidewalkLandmarkConf`): either a survey (the
sidewalk's ``width_m`` and its centre's ``centre_offset_m`` from the path, one pair for the route: a tape
measure and the route drawn on the sidewalk's centreline), or nothing, and then each edge's offset is
learned over the first ``learn_m`` metres driven from the known start (the median of the edge seen from
the pose the start fixes; the same assumption as a survey: one width along the whole route). Without a
known start (§B.3 step 2) and without a survey nothing is fused.

What is not fused (:attr:`SidewalkLandmark.counts` says why): an edge not measured on this scan (unknown,
never a value); farther than ``max_lateral_m`` to the side (the beams are too far apart there); within
``corner_m`` of a vertex of the path (which edge is seen is ambiguous); a heading
more than ``max_yaw_rad`` off the segment; both edges seen but the sidewalk's measured width more than
``width_tol_m`` from the expected one (a driveway, a parked car or a bin read as an edge, a sidewalk
wider than surveyed); an edge that jumped by more than ``jump_m`` across the sidewalk from the line it
followed (odometry frame: a driveway, a curb cut), until it comes back to that line or the chair has
driven ``hold_m`` (then it must pass the χ² gate as a first sighting); and an innovation the χ² gate
rejects. One scan is fused every ``spacing_m`` of travel: successive scans' errors are correlated.

ENU metres about the route's datum, radians CCW from east.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString

from classic.errors import ConfigError
from classic.localization.sidewalk import SidewalkLine

SIDES = ("right", "left")
"""Den1 is the right edge, Den2 the left one."""


@dataclass(frozen=True)
class SidewalkLandmarkConf:
    """Fusing the detected sidewalk edges as lateral position measurements (m, rad)."""

    enabled: bool = False
    """Off by default (docs/localization-kidnap-landmarks.md says why)."""
    width_m: float | None = None
    """Surveyed width of the sidewalk (edge to edge); None: each edge's offset is learned at the start."""
    centre_offset_m: float = 0.0
    """Surveyed offset of the sidewalk's centre from the path (left +); used with ``width_m``."""
    learn_m: float = 4.0
    """Without a survey: metres driven from the known start over which each edge's offset is learned."""
    learn_min_scans: int = 10
    """Without a survey: scans of an edge needed to learn its offset."""
    sigma_m: float = 0.1
    """σ of one edge's measured lateral position (detection, the survey or learning, the chair's tilt)."""
    spacing_m: float = 0.8
    """Metres driven between fused scans."""
    max_lateral_m: float = 2.0
    """Edges farther to the side than this (m, body y) are not used: the beams' spacing there (0.07 m at 2 m,
    0.22 m at 4.5 m) is coarser than ``sigma_m`` (a street's curb beyond a flush verge)."""
    corner_m: float = 2.0
    """No measurement while the chair or its scan line is within this of a vertex of the path."""
    max_yaw_rad: float = 0.35
    """No measurement when the estimated heading is farther than this from the segment's direction."""
    width_tol_m: float = 0.25
    """Both edges seen: neither is fused when their distance apart differs from the expected width by more."""
    jump_m: float = 0.2
    """An edge farther than this across from the line it followed has jumped (not fused)."""
    hold_m: float = 8.0
    """After a jump, metres driven before a new line is taken (as a first sighting, χ² gated)."""
    offset_states: bool = True
    """A learned offset's error (the estimate's lateral error where it was learned) becomes a filter state,
    so that the edges never make the filter surer across the path than the start it learned them from;
    False: the learned offsets are taken as exact (as surveyed ones are)."""

    def __post_init__(self) -> None:
        positive = (
            "learn_m",
            "sigma_m",
            "spacing_m",
            "max_lateral_m",
            "corner_m",
            "max_yaw_rad",
            "width_tol_m",
            "jump_m",
            "hold_m",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"SidewalkLandmarkConf.{name} must be finite and > 0, got {value!r}")
        if self.width_m is not None and not (math.isfinite(self.width_m) and self.width_m > 0.0):
            raise ConfigError(f"SidewalkLandmarkConf.width_m must be > 0 or None, got {self.width_m!r}")
        if not math.isfinite(self.centre_offset_m):
            raise ConfigError(f"SidewalkLandmarkConf.centre_offset_m must be finite, got {self.centre_offset_m!r}")
        if self.learn_min_scans < 1:
            raise ConfigError(f"SidewalkLandmarkConf.learn_min_scans must be >= 1, got {self.learn_min_scans}")
        if self.max_yaw_rad >= 0.5 * math.pi:
            raise ConfigError(f"SidewalkLandmarkConf.max_yaw_rad must be < pi/2, got {self.max_yaw_rad}")


@dataclass(frozen=True)
class EdgeMeasurement:
    """One edge seen on one scan: the segment (point ``a``, unit direction ``u``), the scan line ``x_s_m``
    ahead of the axle, the edge's body-frame lateral position ``y_m`` and its offset ``e_m`` from the path."""

    side: str
    a: np.ndarray
    u: np.ndarray
    x_s_m: float
    y_m: float
    e_m: float

    def predicted(self, x_m: float, y_m: float, theta_rad: float) -> tuple[float, np.ndarray]:
        """The edge's lateral position (m) seen from the pose, and its derivatives by (x, y, θ)."""
        d = SidewalkLine.offset(self.a, self.u, x_m, y_m)
        phi = math.remainder(theta_rad - math.atan2(self.u[1], self.u[0]), 2.0 * math.pi)
        c, s = math.cos(phi), math.sin(phi)
        y = (self.e_m - d - self.x_s_m * s) / c
        dy_dd = -1.0 / c
        row = np.array([-self.u[1] * dy_dd, self.u[0] * dy_dd, (-self.x_s_m + (self.e_m - d) * s) / (c * c)])
        return y, row


def compose_point(pose: tuple[float, float, float], x_m: float, y_m: float) -> np.ndarray:
    """The body point (x, y) m seen from ``pose`` (x, y, θ) in that pose's frame."""
    px, py, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.array([px + c * x_m - s * y_m, py + s * x_m + c * y_m])


class _EdgeLine:
    """Where one side's edge was last followed, in the odometry frame: a point and its direction."""

    def __init__(self, q: np.ndarray, u: np.ndarray, travel_m: float, segment: int):
        self.q, self.u, self.travel_m, self.segment = q, u, travel_m, segment

    def across(self, q: np.ndarray) -> float:
        """Distance (m) of ``q`` across this line."""
        d = q - self.q
        return abs(float(self.u[0] * d[1] - self.u[1] * d[0]))


class SidewalkLandmark:
    """Forms the edge measurements of each new scan (module docstring); ``reset`` per episode."""

    def __init__(self, conf: SidewalkLandmarkConf, scan_ahead_m: float):
        if not (math.isfinite(scan_ahead_m) and scan_ahead_m > 0.0):
            raise ConfigError(f"the scan line's look-ahead must be > 0 m, got {scan_ahead_m!r}")
        self.conf = conf
        self.scan_ahead_m = float(scan_ahead_m)
        self.reset(None, learn=False)

    def reset(self, path_xy, learn: bool) -> None:
        """New episode along ``path_xy`` (M, 2) m (None: nothing to measure against); ``learn``: the start
        is known, so the edges' offsets may be learned from it when not surveyed."""
        c = self.conf
        self.line: SidewalkLine | None = None
        if path_xy is not None and len(path_xy) >= 2:
            corners = np.asarray(LineString(np.asarray(path_xy, float)).simplify(0.02).coords)
            self.line = SidewalkLine(corners, c.corner_m)
        self.offsets: dict[str, float | None] = dict.fromkeys(SIDES)
        """Each edge's offset from the path (m, left +): surveyed, learned, or None (unknown: not fused)."""
        if c.width_m is not None:
            self.offsets = {"right": c.centre_offset_m - 0.5 * c.width_m, "left": c.centre_offset_m + 0.5 * c.width_m}
        self._learning = {side: [] for side in SIDES} if learn and c.width_m is None else None
        self.learned: list[tuple[str, np.ndarray, float]] = []
        """Offsets learned on the last scan and not yet taken up: (side, the offset's derivatives by the
        estimate's (x, y, θ), the variance of the detection's part of the offset, m²)."""
        self._learn_row: np.ndarray | None = None
        self._lines: dict[str, _EdgeLine | None] = dict.fromkeys(SIDES)
        self._pending: dict[str, _EdgeLine] = {}
        self._travel_m = 0.0
        self._last_odo: tuple[float, float, float] | None = None
        self._last_fused_m = -math.inf
        self._last_t: float | None = None
        self.counts: dict[str, int] = dict.fromkeys(
            ("fused", "gated", "unknown", "far", "corner", "yaw", "width", "jump", "no_offset", "spacing"), 0
        )
        """Edges by what became of them this episode (unknown: not measured on a scan)."""

    def forget_lines(self) -> None:
        """Forget the lines the edges followed (a transport: the odometry frame no longer fits the world)."""
        self._lines = dict.fromkeys(SIDES)
        self._pending = {}

    def travel(self, odo_pose: tuple[float, float, float]) -> None:
        """Accumulate the distance driven (m) from the odometry pose."""
        if self._last_odo is not None:
            self._travel_m += math.hypot(odo_pose[0] - self._last_odo[0], odo_pose[1] - self._last_odo[1])
        self._last_odo = odo_pose

    def measurements(self, t_s: float, den_y: dict[str, float | None], pose, odo_pose) -> list[EdgeMeasurement]:
        """The edges of the scan taken at ``t_s`` to fuse: ``den_y`` the measured Den1 ('right') / Den2
        ('left') body y (m; None: not measured), ``pose`` the estimate (x, y, θ), ``odo_pose`` the
        odometry pose (x, y, θ). A scan already seen gives nothing."""
        self._pending = {}
        if self.line is None or t_s == self._last_t:
            return []
        self._last_t = t_s
        c = self.conf
        seen = {s: y for s, y in den_y.items() if y is not None and math.isfinite(y) and (y < 0) == (s == "right")}
        self.counts["unknown"] += 2 - len(seen)
        far = [s for s, y in seen.items() if abs(y) > c.max_lateral_m]
        self.counts["far"] += len(far)
        seen = {s: y for s, y in seen.items() if s not in far}
        if not seen:
            return []
        k = self._segment(pose)
        if k is None:
            self.counts["corner"] += len(seen)
            return []
        a, u = self.line.a[k], self.line.u[k]
        phi = math.remainder(pose[2] - math.atan2(u[1], u[0]), 2.0 * math.pi)
        if abs(phi) > c.max_yaw_rad:
            self.counts["yaw"] += len(seen)
            return []
        if len(seen) == 2 and None not in self.offsets.values():
            width = (seen["left"] - seen["right"]) * math.cos(phi)
            if abs(width - (self.offsets["left"] - self.offsets["right"])) > c.width_tol_m:
                self.counts["width"] += 2
                return []
        if self._learning is not None and self._travel_m <= c.learn_m:
            self._learn(seen, a, u, pose, phi)
            return []
        self._finish_learning()
        u_odo = _rotate(u, odo_pose[2] - pose[2])
        due = self._travel_m - self._last_fused_m >= c.spacing_m
        out = []
        for side, y in seen.items():
            if self.offsets[side] is None:
                self.counts["no_offset"] += 1
                continue
            here = _EdgeLine(compose_point(odo_pose, self.scan_ahead_m, y), u_odo, self._travel_m, k)
            line = self._lines[side]
            if line is not None and line.segment == k and self._travel_m - line.travel_m <= c.hold_m:
                if line.across(here.q) > c.jump_m:
                    self.counts["jump"] += 1
                    continue
                self._lines[side] = here  # the edge it followed, followed on
            else:
                self._pending[side] = here  # a first sighting: followed once the filter accepts it
            if not due:
                self.counts["spacing"] += 1
                continue
            out.append(EdgeMeasurement(side, a, u, self.scan_ahead_m, float(y), float(self.offsets[side])))
        return out

    def fused(self, m: EdgeMeasurement, accepted: bool) -> None:
        """What the filter did with ``m`` (one of the last :meth:`measurements`)."""
        self.counts["fused" if accepted else "gated"] += 1
        if accepted:
            self._last_fused_m = self._travel_m
            if m.side in self._pending:
                self._lines[m.side] = self._pending.pop(m.side)

    # ------------------------------------------------------------------ internals
    def _segment(self, pose) -> int | None:
        """The path segment both the axle and the scan line's centre lie along (away from its ends)."""
        k = self.line.segment(pose[0], pose[1])
        ahead = compose_point(pose, self.scan_ahead_m, 0.0)
        return k if k is not None and self.line.segment(float(ahead[0]), float(ahead[1])) == k else None

    def _learn(self, seen: dict[str, float], a, u, pose, phi: float) -> None:
        """Each seen edge's offset from the path, implied by the estimate near the known start."""
        d = SidewalkLine.offset(a, u, pose[0], pose[1])
        # e = d + x_s sin φ + y cos φ: by (x, y) the normal, by θ the scan line's x_s (the edge near y = 0)
        self._learn_row = np.array([-u[1], u[0], self.scan_ahead_m * math.cos(phi)])
        for side, y in seen.items():
            self._learning[side].append(d + self.scan_ahead_m * math.sin(phi) + y * math.cos(phi))

    def _finish_learning(self) -> None:
        """Past ``learn_m``: each side seen often enough takes the median as its offset; learning ends."""
        if self._learning is None:
            return
        for side, values in self._learning.items():
            if len(values) >= self.conf.learn_min_scans:
                self.offsets[side] = float(np.median(values))
                if self.conf.offset_states:  # the median's variance: pi/2 that of the mean
                    var = 0.5 * math.pi * self.conf.sigma_m**2 / len(values)
                    self.learned.append((side, self._learn_row, var))
        self._learning = None


def _rotate(u: np.ndarray, angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([c * u[0] - s * u[1], s * u[0] + c * u[1]])


__all__ = ["SIDES", "EdgeMeasurement", "SidewalkLandmark", "SidewalkLandmarkConf", "compose_point"]
