"""The env's observation: honest sensor values of one :class:`classic.types.Frame`, nothing else.

Keys (float32, SI units): ``laser`` (181 ranges, m, SICK order: beam 0 right, 90 ahead), ``odometry``
(v m/s, omega rad/s from the wheel encoders), ``gps`` (x_m, y_m of the latest fix projected into the
ENU frame of the route's datum, valid 0/1, age_s since that fix, HDOP; zeros and valid 0 when no fix
has arrived or the last epoch had none) and ``joystick`` (forward, turn in [-1, 1]). No ground truth.

``flat`` mode concatenates them in that order into one Box (``laser | odometry | gps | joystick``).

:class:`AnchoredFrame` wraps the route's exact :class:`classic.gps.geo.EnuFrame` for the simulated GPS:
an affine map refreshed (exactly) whenever the point moves more than ``radius_m`` from its anchor, so
the 5 Hz geodesy costs microseconds instead of the exact inverse's ~0.5 ms; its error is the local
curvature term, below 0.1 mm within 50 m of the anchor (tested against the exact frame).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from gymnasium import spaces

from classic.gps.geo import EnuFrame
from classic.types import Frame, GpsFix

log = logging.getLogger(__name__)

GPS_AGE_MAX_S = 30.0
"""Reported GPS age is clipped here (a fix older than this is as good as none)."""
HDOP_MAX = 50.0
GPS_XY_MAX_M = 1.0e5
"""Bound of the projected fix coordinates (a route spans at most a few km about its datum)."""
ODOM_V_MAX_M_S = 5.0
ODOM_W_MAX_RAD_S = 10.0
KEYS = ("laser", "odometry", "gps", "joystick")


def observation_space(num_beams: int, max_range_m: float, flat: bool) -> spaces.Space:
    """The Dict (or flat Box) space of :func:`observe`."""
    big = np.float32(GPS_XY_MAX_M)
    parts = {
        "laser": spaces.Box(0.0, np.float32(max_range_m), (num_beams,), np.float32),
        "odometry": spaces.Box(
            np.array([-ODOM_V_MAX_M_S, -ODOM_W_MAX_RAD_S], np.float32),
            np.array([ODOM_V_MAX_M_S, ODOM_W_MAX_RAD_S], np.float32),
            dtype=np.float32,
        ),
        "gps": spaces.Box(
            np.array([-big, -big, 0.0, 0.0, 0.0], np.float32),
            np.array([big, big, 1.0, GPS_AGE_MAX_S, HDOP_MAX], np.float32),
            dtype=np.float32,
        ),
        "joystick": spaces.Box(-1.0, 1.0, (2,), np.float32),
    }
    if not flat:
        return spaces.Dict(parts)
    low = np.concatenate([parts[k].low for k in KEYS])
    high = np.concatenate([parts[k].high for k in KEYS])
    return spaces.Box(low, high, dtype=np.float32)


class Observer:
    """Turns Frames into observations; keeps the latest fix's projected position between epochs."""

    def __init__(self, frame: EnuFrame | AnchoredFrame, num_beams: int, max_range_m: float, flat: bool):
        self.frame = frame
        self.num_beams = num_beams
        self.max_range_m = max_range_m
        self.flat = flat
        self._fix: GpsFix | None = None
        self._gps_xy = (0.0, 0.0)

    def reset(self) -> None:
        self._fix = None
        self._gps_xy = (0.0, 0.0)

    def gps_xy(self, frame: Frame) -> tuple[float, float] | None:
        """ENU position (m) of the frame's latest fix, None without a valid one."""
        fix = frame.gps
        if fix is None or not fix.has_fix:
            return None
        if fix is not self._fix:  # a new epoch: project it once
            x, y = self.frame.to_local(fix.lat_deg, fix.lon_deg)
            self._gps_xy = (float(x), float(y))
            self._fix = fix
        return self._gps_xy

    def observe(self, frame: Frame):
        """The observation of ``frame`` (a dict of float32 arrays, or one flat float32 array)."""
        laser = (
            np.minimum(frame.laser.ranges_m, self.max_range_m, dtype=np.float32)
            if frame.laser is not None
            else np.full(self.num_beams, self.max_range_m, np.float32)
        )
        odo = frame.odometry
        odom = (
            min(max(odo.v_m_s, -ODOM_V_MAX_M_S), ODOM_V_MAX_M_S),
            min(max(odo.omega_rad_s, -ODOM_W_MAX_RAD_S), ODOM_W_MAX_RAD_S),
        )
        xy = self.gps_xy(frame)
        if xy is None:
            gps = (0.0, 0.0, 0.0, 0.0, 0.0)
            if frame.gps is not None:  # a no-fix epoch still has an age
                gps = (0.0, 0.0, 0.0, min(max(frame.t_s - frame.gps.t_s, 0.0), GPS_AGE_MAX_S), 0.0)
        else:
            age = min(max(frame.t_s - frame.gps.t_s, 0.0), GPS_AGE_MAX_S)
            gps = (
                min(max(xy[0], -GPS_XY_MAX_M), GPS_XY_MAX_M),
                min(max(xy[1], -GPS_XY_MAX_M), GPS_XY_MAX_M),
                1.0,
                age,
                min(frame.gps.hdop or 0.0, HDOP_MAX),
            )
        joy = (frame.joystick.forward, frame.joystick.turn)
        if self.flat:
            out = np.empty(self.num_beams + 9, np.float32)
            out[: self.num_beams] = laser
            out[self.num_beams :] = (*odom, *gps, *joy)
            return out
        rest = np.array((*odom, *gps, *joy), np.float32)  # one conversion, three disjoint views
        return {"laser": laser, "odometry": rest[0:2], "gps": rest[2:7], "joystick": rest[7:9]}


class AnchoredFrame:
    """ENU <-> geodetic about the same datum as ``exact``, by an exact affine map about a moving anchor.

    ``to_geodetic`` / ``to_local`` take and return floats. The anchor is re-placed (exactly, with the
    exact frame and a central-difference Jacobian over ±1 m) when a point is farther than ``radius_m``.
    """

    def __init__(self, exact: EnuFrame, radius_m: float = 25.0):
        self.exact = exact
        self.lat0_deg, self.lon0_deg = exact.lat0_deg, exact.lon0_deg
        self.radius_m = radius_m
        self._anchor: tuple[float, float] | None = None

    def _place(self, x: float, y: float) -> None:
        ex = self.exact
        xs = np.array([x, x + 1.0, x - 1.0, x, x])
        ys = np.array([y, y, y, y + 1.0, y - 1.0])
        lat, lon = ex.to_geodetic(xs, ys)
        self._a_ll = (float(lat[0]), float(lon[0]))
        j = np.array([[lat[1] - lat[2], lat[3] - lat[4]], [lon[1] - lon[2], lon[3] - lon[4]]]) / 2.0
        self._j = j  # d(lat, lon)/d(x, y), deg/m
        self._jinv = np.linalg.inv(j)
        self._anchor = (x, y)

    def to_geodetic(self, x_m: float, y_m: float) -> tuple[float, float]:
        x, y = float(x_m), float(y_m)
        if not (math.isfinite(x) and math.isfinite(y)):
            return self.exact.to_geodetic(x, y)  # raises the exact frame's error
        a = self._anchor
        if a is None or math.hypot(x - a[0], y - a[1]) > self.radius_m:
            self._place(x, y)
            a = self._anchor
        dx, dy = x - a[0], y - a[1]
        j = self._j
        return (self._a_ll[0] + j[0, 0] * dx + j[0, 1] * dy, self._a_ll[1] + j[1, 0] * dx + j[1, 1] * dy)

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        if self._anchor is None:
            x, y = self.exact.to_local(lat_deg, lon_deg)
            return float(x), float(y)
        dl, dn = float(lat_deg) - self._a_ll[0], float(lon_deg) - self._a_ll[1]
        ji = self._jinv
        x = self._anchor[0] + ji[0, 0] * dl + ji[0, 1] * dn
        y = self._anchor[1] + ji[1, 0] * dl + ji[1, 1] * dn
        if math.hypot(x - self._anchor[0], y - self._anchor[1]) > 2.0 * self.radius_m:
            x, y = self.exact.to_local(lat_deg, lon_deg)
        return float(x), float(y)
