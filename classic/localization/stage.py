"""The localisation stage of a tick (§3, App. A): the frame's new odometry predicts, its new GPS fix corrects.

:class:`Localization` wraps the configured :class:`classic.localization.base.Localizer`. Each tick it
``predict``-s once per new odometry sample (a sample not newer than the last one is ignored) and
``update_gps``-es once per new fix (one not equal to the last tick's), and it keeps the *odometry pose*:
the localizer's prediction steps alone chained from the start pose, which no GPS correction moves (the
frame the perception stage keeps its memories in). ENU metres about the route's datum, radians CCW.

Re-anchoring (§2.18.2): :meth:`Localization.confirm_known_point` re-takes the GPS bias when the chair is
parked at a known point (the start, or a route point the user confirms): only while the odometry is
still and with a fix no older than ``LocalizerConf.max_fix_age_s``. Nothing re-anchors by itself: the
chair cannot know it stands on a surveyed point; an anchor older than ``BiasConf.refresh_s`` (30 min) is
reported (:attr:`Localization.anchor_age_s`, and the thesis filter's warning).

Kidnapping (§3.7.2, :mod:`classic.localization.kidnap`): a :class:`KidnapWatch` sees every fix's gating
decision; once it declares the chair lost, fixes are no longer fused (only the latest is kept) until
:meth:`Localization.restart` re-takes the position from it; the controller stops the chair meanwhile.

The sidewalk as a landmark (:mod:`classic.localization.sidewalk_landmark`, ``SidewalkLandmarkConf``, off by
default): :meth:`Localization.update_sidewalk` fuses the new scan's measured Den1 / Den2 as lateral
position measurements against the path given to :meth:`Localization.reset`; never while lost.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from classic.errors import ConfigError
from classic.gps.bias import LocalFrame
from classic.localization import LocalizerConf, make_localizer
from classic.localization.base import Localizer
from classic.localization.kidnap import KidnapWatch, KidnapWatchConf
from classic.localization.sidewalk_landmark import SidewalkLandmark, SidewalkLandmarkConf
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

    def __init__(
        self,
        conf: LocalizerConf,
        kidnap: KidnapWatchConf | None = None,
        landmark: SidewalkLandmarkConf | None = None,
        scan_ahead_m: float = 2.19,
    ):
        """``landmark``: the sidewalk as a landmark (None or not enabled: off); ``scan_ahead_m``: where the
        scan line meets the ground ahead of the axle (m, the perception's look-ahead)."""
        self.conf = conf
        self.landmark = None
        if landmark is not None and landmark.enabled:
            if conf.kind != "improved":
                raise ConfigError(f"the sidewalk landmark needs the improved localiser, got kind {conf.kind!r}")
            self.landmark = SidewalkLandmark(landmark, scan_ahead_m)
        self.localizer: Localizer | None = None
        self.fixes = 0
        """GPS fixes the localizer accepted this episode."""
        self.watch = KidnapWatch(kidnap or KidnapWatchConf())
        self.restarts: list[float] = []
        """Times (s) of this episode's kidnapping restarts."""

    def reset(self, frame: LocalFrame, start: Pose2D, t_s: float = 0.0, start_known: bool = True, path_xy=None) -> None:
        """New episode: a new localizer about ``frame`` (the route's datum), at the known ``start`` pose;
        ``path_xy`` (M, 2) m: the path the sidewalk's edges run along (the sidewalk landmark's reference).

        ``start_known=False`` (§B.3 step 2, no start pose given): ``start`` is only provisional; the stage
        starts *lost* and the first fix taken with the chair still places it (:meth:`restart`), with no
        bias anchor (the improved filter's bias states keep their prior, so the position σ is the GPS
        bias' ~1.8 m until a known point is confirmed)."""
        self.localizer = make_localizer(self.conf, frame)
        self.localizer.reset(start, t_s)
        self._odo = (float(start.x_m), float(start.y_m), float(start.theta_rad))
        self._start_xy = (float(start.x_m), float(start.y_m))
        self._last_odo_t: float | None = None
        self._last_fix = None
        self._last_withheld = None
        self.fixes = 0
        self.watch.reset()
        self.watch.false_alarms = 0
        self.watch.lost = not start_known
        self.start_known = start_known
        """False while the start pose is still to be taken from the first fix (§B.3 step 2)."""
        self.restarts = []
        self._latest_fix: GpsFix | None = None
        if self.landmark is not None:
            self.landmark.reset(path_xy, learn=start_known)
        self.estimate: Estimate = self.localizer.estimate()

    def anchor_age_s(self, t_s: float) -> float | None:
        """Seconds since the GPS bias was last anchored (None: not yet)."""
        a = self.localizer.bias.anchor_t_s
        return None if a is None else float(t_s - a)

    def confirm_known_point(self, t_s: float, xy_m=None) -> bool:
        """§2.18.2: the chair is parked at the known point ``xy_m`` (m; None: the start): re-take the bias
        from the latest fix. False (nothing changed) while moving, lost, or without a fresh fix."""
        fix = self._latest_fix
        if fix is None or t_s - fix.t_s > self.conf.max_fix_age_s or self.lost or not self.watch.still_for(t_s, 1.0):
            return False
        xy = self._start_xy if xy_m is None else tuple(float(v) for v in xy_m)
        if not self.localizer.anchor(fix, xy):
            return False
        self.estimate = self.localizer.estimate()
        return True

    @property
    def lost(self) -> bool:
        """The chair was carried off (kidnapping): stop it until :meth:`restart`."""
        return self.watch.lost

    def restart_due(self, t_s: float) -> bool:
        """Lost, the chair still, and a fix to restart from."""
        return self._latest_fix is not None and self.watch.restart_due(t_s)

    def restart(self, t_s: float, heading_at: Callable[[float, float], float | None]) -> bool:
        """§3.7.2 restart from the latest fix: the position from it (with a confirmed transport, the median
        of the confirmation's fixes at rest, :attr:`KidnapWatch.confirmation`), the heading ``heading_at(x, y)`` of that
        position (rad; None: acquired from GPS once driving); the odometry pose is not moved. True when the
        localizer restarted."""
        fix, at_rest = self._latest_fix, self.watch.confirmation
        if not self.localizer.restart_from_gps(fix, at_rest=at_rest):
            return False
        p = self.localizer.estimate().pose
        theta = heading_at(p.x_m, p.y_m)
        if theta is not None:  # the same fixes again, now with the heading
            self.localizer.restart_from_gps(fix, theta, self.watch.conf.restart_sigma_theta_rad, at_rest)
        self.watch.reset()
        if self.landmark is not None:
            self.landmark.forget_lines()  # followed in the odometry frame, which saw nothing of the transport
        if self.start_known:
            self.restarts.append(float(t_s))
        self.start_known = True
        self.estimate = self.localizer.estimate()
        return True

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
            self.watch.odometry(odo)
            if self.landmark is not None:
                self.landmark.travel(self._odo)
        key = _fix_key(frame.gps)
        if key is not None and key != self._last_fix:
            self._last_fix = key
            if frame.gps.has_fix:
                self._latest_fix = frame.gps
            if not self.watch.lost or self.watch.suspected:
                offset = self.localizer.gps_offset_m(frame.gps) if frame.gps.has_fix else None
                if not self.watch.fix(frame.gps.t_s, offset, frame.gps):  # a far fix is held: a kidnapping candidate
                    self.fixes += self.localizer.update_gps(frame.gps)
        self._withheld(frame.gps_withheld)
        self.estimate = self.localizer.estimate()
        return new_odo

    def _withheld(self, fix: GpsFix | None) -> None:
        """A new fix the chair's supervisor withheld: evidence for the kidnap watch only, never fused. While
        a transport is suspected it is also the fix to restart from (the watch confirmed its place)."""
        key = _fix_key(fix)
        if key is None or key == self._last_withheld or not fix.has_fix:
            return
        self._last_withheld = key
        if not self.watch.lost or self.watch.suspected:
            far = self.watch.fix(fix.t_s, self.localizer.gps_offset_m(fix), fix)
            if far and self.watch.suspected:
                self._latest_fix = fix

    def update_sidewalk(self, scan_t_s: float, den_y: dict[str, float | None]) -> int:
        """The scan taken at ``scan_t_s``: its measured Den1 ('right') / Den2 ('left') body y (m; None: not
        measured) fused as lateral position measurements; returns how many were accepted. Nothing while
        the landmark is off, while lost or before the start is placed."""
        if self.landmark is None or self.lost or not self.start_known:
            return 0
        p = self.estimate.pose
        accepted = 0
        found = self.landmark.measurements(scan_t_s, den_y, (p.x_m, p.y_m, p.theta_rad), self._odo)
        for side, row, var in self.landmark.learned:
            self.localizer.add_edge_state(side, row, var)
        self.landmark.learned = []
        for m in found:
            ok = self.localizer.update_edge(m, self.landmark.conf.sigma_m)
            self.landmark.fused(m, ok)
            accepted += ok
        self.estimate = self.localizer.estimate()
        return accepted


__all__ = ["Localization", "compose"]
