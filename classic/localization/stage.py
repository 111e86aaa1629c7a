"""The localisation stage of a tick (§3, App. A): the frame's new odometry predicts, its new GPS fix corrects.

:class:`Localization` wraps the configured :class:`classic.localization.base.Localizer`. Each tick it
``predict``-s once per new odometry sample (a sample not newer than the last one is ignored) and
``update_gps``-es once per new fix (one not equal to the last tick's), and it keeps the *odometry pose*:
the localizer's prediction steps alone chained from the start pose, which no GPS correction moves (the
frame the perception stage keeps its memories in). ENU metres about the route's datum, radians CCW.
"""

from __future__ import annotations

import math

from classic.gps.bias import LocalFrame
from classic.localization import LocalizerConf, make_localizer
from classic.localization.base import Localizer
from classic.types import Estimate, Frame, GpsFix, Odometry, Pose2D, wrap_angle


def compose(odo: tuple[float, float, float], before: Pose2D, after: Pose2D) -> tuple[float, float, float]:
    """``odo`` moved by the body-frame motion from ``before`` to ``after`` (one prediction step of the
    localizer: its calibrated odometry model, no GPS correction)."""
    c, s = math.cos(before.theta_rad), math.sin(before.theta_rad)
    dx, dy = after.x_m - before.x_m, after.y_m - before.y_m
    fx, fy = c * dx + s * dy, -s * dx + c * dy  # the step in the body frame of ``before``
    x, y, th = odo
    co, so = math.cos(th), math.sin(th)
    return (x + co * fx - so * fy, y + so * fx + co * fy, wrap_angle(th + after.theta_rad - before.theta_rad))


def _fix_key(fix: GpsFix | None):
    return None if fix is None else (fix.t_s, fix.utc_s, fix.lat_deg, fix.lon_deg)


class Localization:
    """``reset(frame, start)``, then ``update(frame)`` every tick; :attr:`estimate`, :attr:`odometry_pose`."""

    def __init__(self, conf: LocalizerConf):
        self.conf = conf
        self.localizer: Localizer | None = None
        self.fixes = 0
        """GPS fixes the localizer accepted this episode."""

    def reset(self, frame: LocalFrame, start: Pose2D, t_s: float = 0.0) -> None:
        """New episode: a new localizer about ``frame`` (the route's datum), at the known ``start`` pose."""
        self.localizer = make_localizer(self.conf, frame)
        self.localizer.reset(start, t_s)
        self._odo = (float(start.x_m), float(start.y_m), float(start.theta_rad))
        self._last_odo_t: float | None = None
        self._last_fix = None
        self.fixes = 0
        self.estimate: Estimate = self.localizer.estimate()

    @property
    def odometry_pose(self) -> Pose2D:
        """The prediction steps alone chained from the start pose (m, rad; no GPS correction moves it)."""
        return Pose2D(*self._odo)

    def update(self, frame: Frame) -> Odometry | None:
        """Predict with the frame's odometry if new, correct with its fix if new; returns the new odometry
        sample (None when there was none), which the perception and navigation stages integrate."""
        odo = frame.odometry
        new_odo = None
        if odo is not None and (self._last_odo_t is None or odo.t_s > self._last_odo_t):
            before = self.localizer.estimate().pose
            self.localizer.predict(odo)
            self._last_odo_t = odo.t_s
            self._odo = compose(self._odo, before, self.localizer.estimate().pose)
            new_odo = odo
        key = _fix_key(frame.gps)
        if key is not None and key != self._last_fix:
            self._last_fix = key
            if self.localizer.update_gps(frame.gps):
                self.fixes += 1
        self.estimate = self.localizer.estimate()
        return new_odo


__all__ = ["Localization", "compose"]
