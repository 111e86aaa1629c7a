"""Foxglove's standard schemas in the session log, so Foxglove shows the chair on the map with its scan.

Beside the ``wheelnav.*`` channels (:mod:`deploy.log`) the runtime writes, as JSON with the
``jsonschema`` encoding (Foxglove's JSON form of its schemas; no protobuf dependency):

- ``/gps/fix`` ``foxglove.LocationFix`` (Map panel): every new fix: latitude, longitude, altitude,
  an approximated diagonal covariance from the fix's σ (m) (``position_covariance_type`` 1);
- ``/laser/scan`` ``foxglove.LaserScan`` (3D panel): every new scan in frame ``base_link``; the
  angles from the chair's forward axis (the SICK's beam 0, at the chair's right, is -π/2); the mount
  pose is the identity (the scanner's tilt is not applied); an unknown beam is ``null``;
- ``/tf`` ``foxglove.FrameTransform``: ``map`` -> ``base_link`` from the localiser's estimate (map =
  the route's ENU frame, x east, y north, metres) every tick the controller has an estimate;
- ``/pose/estimate`` and (in simulation, when the truth is known) ``/pose/true``
  ``foxglove.PoseInFrame`` in ``map``.

Time stamps are the loop clock (``{"sec", "nsec"}``), as the log time of every message.
"""

from __future__ import annotations

import math

import numpy as np

from classic.types import GpsFix, LaserScan, Pose2D

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}

SCHEMAS: dict[str, dict] = {
    "/gps/fix": {
        "title": "foxglove.LocationFix",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "latitude": {"type": "number"},
            "longitude": {"type": "number"},
            "altitude": {"type": "number"},
            "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
            "position_covariance_type": {"type": "integer", "enum": [0, 1, 2, 3]},
        },
    },
    "/laser/scan": {
        "title": "foxglove.LaserScan",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": _POSE,
            "start_angle": {"type": "number"},
            "end_angle": {"type": "number"},
            "ranges": {"type": "array", "items": {"type": ["number", "null"]}},
            "intensities": {"type": "array", "items": {"type": "number"}},
        },
    },
    "/tf": {
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VEC3,
            "rotation": _QUAT,
        },
    },
    "/pose/estimate": {
        "title": "foxglove.PoseInFrame",
        "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    },
}
SCHEMAS["/pose/true"] = SCHEMAS["/pose/estimate"]
MAP_FRAME = "map"
BODY_FRAME = "base_link"
IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def timestamp(t_s: float) -> dict:
    """Foxglove time ``{"sec", "nsec"}`` of a loop-clock time (s, >= 0)."""
    ns = max(0, round(t_s * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def yaw_quaternion(theta_rad: float) -> dict:
    """The rotation of ``theta_rad`` about z as a unit quaternion."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta_rad / 2.0), "w": math.cos(theta_rad / 2.0)}


def location_fix(t_s: float, fix: GpsFix, sigma_m: float) -> dict:
    """``foxglove.LocationFix`` of a fix with a horizontal per-axis σ (m); vertical σ taken as 2σ."""
    var, vvar = sigma_m**2, (2.0 * sigma_m) ** 2
    return {
        "timestamp": timestamp(t_s),
        "frame_id": "gps",
        "latitude": float(fix.lat_deg),
        "longitude": float(fix.lon_deg),
        "altitude": float(fix.alt_m) if fix.alt_m is not None else 0.0,
        "position_covariance": [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, vvar],
        "position_covariance_type": 1,
    }


def laser_scan(scan: LaserScan) -> dict:
    """``foxglove.LaserScan`` of a scan (angles from the chair's x axis; unknown beams ``null``)."""
    angles = np.asarray(scan.angles_rad) - math.pi / 2.0
    ranges = [float(r) if math.isfinite(r) else None for r in np.asarray(scan.ranges_m, dtype=float)]
    return {
        "timestamp": timestamp(scan.t_s),
        "frame_id": BODY_FRAME,
        "pose": IDENTITY_POSE,
        "start_angle": float(angles[0]) if angles.size else 0.0,
        "end_angle": float(angles[-1]) if angles.size else 0.0,
        "ranges": ranges,
        "intensities": [],
    }


def frame_transform(t_s: float, pose: Pose2D) -> dict:
    """``foxglove.FrameTransform`` map -> base_link of a pose (ENU m, rad)."""
    return {
        "timestamp": timestamp(t_s),
        "parent_frame_id": MAP_FRAME,
        "child_frame_id": BODY_FRAME,
        "translation": {"x": float(pose.x_m), "y": float(pose.y_m), "z": 0.0},
        "rotation": yaw_quaternion(float(pose.theta_rad)),
    }


def pose_in_frame(t_s: float, pose: Pose2D) -> dict:
    """``foxglove.PoseInFrame`` of a pose in the map frame."""
    return {
        "timestamp": timestamp(t_s),
        "frame_id": MAP_FRAME,
        "pose": {
            "position": {"x": float(pose.x_m), "y": float(pose.y_m), "z": 0.0},
            "orientation": yaw_quaternion(float(pose.theta_rad)),
        },
    }


class FoxgloveTopics:
    """Writes the Foxglove topics of one tick into a :class:`deploy.log.LogWriter` (new fix, new scan,
    the estimate and the truth when given); ``sigma_of(fix)`` gives a fix's horizontal σ (m)."""

    def __init__(self, log, sigma_of):
        self.log, self.sigma_of = log, sigma_of
        self._fix: GpsFix | None = None
        self._scan: LaserScan | None = None

    def write(self, t_s: float, fix: GpsFix | None, scan: LaserScan | None, estimate, truth: Pose2D | None) -> None:
        if fix is not None and fix is not self._fix and fix.has_fix:
            self._fix = fix
            self.log.write("/gps/fix", t_s, location_fix(t_s, fix, self.sigma_of(fix)))
        if scan is not None and scan is not self._scan:
            self._scan = scan
            self.log.write("/laser/scan", scan.t_s, laser_scan(scan))
        if estimate is not None:
            self.log.write("/tf", t_s, frame_transform(t_s, estimate.pose))
            self.log.write("/pose/estimate", t_s, pose_in_frame(t_s, estimate.pose))
        if truth is not None:
            self.log.write("/pose/true", t_s, pose_in_frame(t_s, truth))


__all__ = [
    "BODY_FRAME",
    "MAP_FRAME",
    "SCHEMAS",
    "FoxgloveTopics",
    "frame_transform",
    "laser_scan",
    "location_fix",
    "pose_in_frame",
    "timestamp",
    "yaw_quaternion",
]
