"""The line of a frontal drop's edge, kept in the odometry frame (the project's, not the thesis').

:class:`classic.perception.curb_margins.FrontalDropDetector` knows that the scan line crossed an edge spanning the
scan, and how far ahead on the chair's axis (at most the look-ahead, 2.19 m). It does not know the edge's
orientation, and the reflex's hazard across the corridor at that one distance is right only for an edge
square to the chair. An edge met at an angle is nearer on one side: the chair turned in place at a
hole, toward the street beside it, the scan line found the street 2.19 m ahead on its axis, and the curb
was 1.3 m ahead of the right wheel (held-out impaired city seed 106: the chair then crept off it, held
only by that distance).

Before the fit settles on the lower level, the scan line crosses such an edge partly: each of those
scans sees a drop edge on one side, whose end points the drop memory keeps (odometry frame). They lie on
the edge. :func:`fit_edge_line` fits a line through the detection's point on the axis and the remembered
edge points near it; with too few of them, or points that are not on one line (a side curb beside a
square corner), the line is square to the chair's heading at detection. Seen from wherever the chair
has turned since, the line's nearest point in the corridor holds the reflex (:func:`frontal_hazard`),
and its points go to the swept guard (:func:`edge_hazards`).
Deterministic; no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.errors import ConfigError
from classic.perception.hazard_memory import lateral_sides
from classic.types import Hazard, HazardSet, Pose2D


@dataclass(frozen=True)
class EdgeLineConf:
    """How the frontal edge's line is fitted and sampled (m)."""

    fit_radius_m: float = 1.2
    """Remembered edge points within this of the detection's point on the axis are fitted."""
    fit_min_points: int = 4
    """Fewer points than this near it: the line is square to the heading at detection."""
    fit_max_rms_m: float = 0.10
    """Points farther (RMS, m) from their fitted line than this are not one edge: square line."""
    min_angle_deg: float = 15.0
    """A fitted line closer than this to the heading is not kept either (square line): an edge along the
    chair's path does not span the scan."""
    half_length_m: float = 1.5
    """The line is sampled this far on each side of the detection's point (m)."""
    spacing_m: float = 0.05
    """Spacing of the sampled points (m): the swept guard's step."""

    def __post_init__(self) -> None:
        for name in ("fit_radius_m", "fit_max_rms_m", "min_angle_deg", "half_length_m", "spacing_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"EdgeLineConf.{name} must be finite and > 0, got {value!r}")
        if self.fit_min_points < 2:
            raise ConfigError(f"EdgeLineConf.fit_min_points must be >= 2, got {self.fit_min_points}")


@dataclass(frozen=True)
class EdgeLine:
    """A frontal drop's edge in the odometry frame: sampled points and the direction of the lower level."""

    points: np.ndarray
    """(N, 2) m, odometry frame: the line sampled every ``spacing_m``."""
    normal: np.ndarray
    """(2,) unit vector across the line toward its lower level (away from the chair at detection)."""
    fitted: bool
    """True when the orientation came from remembered edge points, False: square to the heading."""

    def body(self, pose: Pose2D) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body-frame x, y (m) of the points seen from the odometry ``pose``, and :meth:`side` for each."""
        x, y = pose.to_body(self.points)
        return x, y, np.full(len(x), self.side(pose), dtype=int)

    def side(self, pose: Pose2D) -> int:
        """The body-y side of the lower level seen from the odometry ``pose``: -1 right, +1 left, 0 mostly
        ahead (hazard_memory.lateral_sides)."""
        return int(lateral_sides(self.normal[None, :], pose)[0])

    def nearest_ahead(self, pose: Pose2D, half_width_m: float) -> float:
        """The least body x (m) of the line within ``half_width_m`` of the chair's axis, seen from the
        odometry ``pose`` (exact: the sampled segment clipped to the corridor); inf when it misses it."""
        x, y = pose.to_body(self.points[[0, -1]])
        (x0, x1), (y0, y1) = (x[0], x[-1]), (y[0], y[-1])
        if abs(y1 - y0) < 1e-12:
            return min(x0, x1) if abs(y0) <= half_width_m else math.inf
        t = sorted(((-half_width_m - y0) / (y1 - y0), (half_width_m - y0) / (y1 - y0)))
        lo, hi = max(t[0], 0.0), min(t[1], 1.0)
        if lo > hi:
            return math.inf
        return float(min(x0 + lo * (x1 - x0), x0 + hi * (x1 - x0)))


def fit_edge_line(
    pose: Pose2D, distance_m: float, edge_points: np.ndarray, conf: EdgeLineConf | None = None
) -> EdgeLine:
    """The edge of a frontal drop detected from the odometry ``pose`` ``distance_m`` ahead on the axis,
    oriented by the remembered ``edge_points`` (M, 2) m odometry frame near that point (module docstring).

    The fitted line passes through the point on the axis (the detection's one measurement of the edge);
    its direction is the principal axis of the nearby points about it."""
    conf = conf or EdgeLineConf()
    if not (math.isfinite(distance_m) and distance_m >= 0.0):
        raise ValueError(f"distance_m must be finite and >= 0, got {distance_m!r}")
    heading = np.array([math.cos(pose.theta_rad), math.sin(pose.theta_rad)])
    anchor = np.array([pose.x_m, pose.y_m]) + distance_m * heading
    along, fitted = np.array([-heading[1], heading[0]]), False
    rel = np.asarray(edge_points, dtype=float).reshape(-1, 2) - anchor
    rel = rel[np.hypot(rel[:, 0], rel[:, 1]) <= conf.fit_radius_m]
    if len(rel) >= conf.fit_min_points:
        _, sv, vt = np.linalg.svd(rel, full_matrices=False)  # through the anchor: no centring
        rms = sv[-1] / math.sqrt(len(rel))  # (2 singular values: fit_min_points >= 2)
        if rms <= conf.fit_max_rms_m and abs(vt[0] @ heading) <= math.cos(math.radians(conf.min_angle_deg)):
            along, fitted = vt[0], True
    normal = np.array([along[1], -along[0]])
    if normal @ heading < 0.0:  # the lower level lies beyond the line, away from the chair
        normal = -normal
    s = np.arange(-conf.half_length_m, conf.half_length_m + 1e-9, conf.spacing_m)
    return EdgeLine(anchor + s[:, None] * along, normal, fitted)


def frontal_hazard(x_bound_m: float, line: EdgeLine | None, pose: Pose2D, half_width_m: float) -> Hazard:
    """The frontal drop across the corridor (``half_width_m`` each side of the axis) for the reflex: at
    the detector's distance bound ``x_bound_m`` less the travel since (m), or nearer where the edge
    ``line`` (None: not fitted yet) crosses the corridor, with the side of its lower level (body y)."""
    x, side = x_bound_m, 0
    if line is not None:
        x, side = min(x, line.nearest_ahead(pose, half_width_m)), line.side(pose)
    return Hazard("negative", max(x, 1e-3), 0.0, -half_width_m, half_width_m, True, side)


def edge_hazards(line: EdgeLine | None, pose: Pose2D) -> HazardSet:
    """The edge ``line``'s points seen from the odometry ``pose`` as point drop hazards (body frame, m;
    for the swept guard, which checks a turn in place against them too); none without a line."""
    if line is None:
        return HazardSet.points(True, (), (), True, ())
    ex, ey, es = line.body(pose)
    return HazardSet.points(True, ex, ey, True, es)


__all__ = ["EdgeLine", "EdgeLineConf", "edge_hazards", "fit_edge_line", "frontal_hazard"]
