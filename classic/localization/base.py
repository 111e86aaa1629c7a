"""The one localiser interface the controller sees (:class:`Localizer`): ``reset``, ``predict``,
``update_gps``, ``estimate``, ``anchor`` (§2.18.2) and ``restart_from_gps`` (§3.7.2), with the clock and
the stale / duplicate-fix filtering every kind shares. Subclasses: :mod:`classic.localization.ekf_localizer`
(thesis and improved EKF), :mod:`classic.localization.baselines` (odometry, GPS-only).
"""

from __future__ import annotations

import abc
import logging
import math
from collections.abc import Sequence

import numpy as np

from classic.gps.bias import BiasSubtractor, LocalFrame
from classic.localization.conf import LocalizerConf, gps_sigma_m
from classic.localization.ekf import FilterHistory
from classic.types import Estimate, GpsFix, Odometry, Pose2D, wrap_angle

# The logger keeps its pre-split name so log configuration, filters and log lines stay unchanged.
log = logging.getLogger("classic.localization")


class Localizer(abc.ABC):
    """Base: the clock, stale/duplicate-fix filtering and the common interface the controller uses."""

    def __init__(self, conf: LocalizerConf, frame: LocalFrame) -> None:
        self.conf = conf
        self.frame = frame
        self.bias = BiasSubtractor(frame, conf.bias)
        self.history = FilterHistory(conf.history_len)
        self.t_s = 0.0
        self._last_fix_key: tuple[float, float | None] | None = None
        self._start_xy = np.zeros(2)

    # -- interface ----------------------------------------------------------------------------------
    def reset(self, start_pose: Pose2D, t_s: float) -> None:
        """Start a session at the known pose ``start_pose`` at time ``t_s``; the next fix anchors the bias."""
        self.t_s = float(t_s)
        self._last_fix_key = None
        self._start_xy = np.array([start_pose.x_m, start_pose.y_m])
        self.bias = BiasSubtractor(self.frame, self.conf.bias)
        self._reset(start_pose)

    def predict(self, odometry: Odometry) -> None:
        """Propagate with one odometry period (measured V, Ω over ``dt_s``)."""
        self.t_s = float(odometry.t_s)
        self._predict(odometry)

    def update_gps(self, fix: GpsFix | None) -> bool:
        """Fuse one fix; False when it is absent, has no position, is stale or repeated, or is gated out."""
        if fix is None or not fix.has_fix:
            return False
        key = (fix.t_s, fix.utc_s)
        if self._last_fix_key is not None:
            last_t, last_utc = self._last_fix_key
            if fix.t_s <= last_t or (fix.utc_s is not None and fix.utc_s == last_utc):
                return False
        if self.t_s - fix.t_s > self.conf.max_fix_age_s:
            log.debug("fix at t=%.2f s is stale (filter at %.2f s)", fix.t_s, self.t_s)
            return False
        self._last_fix_key = key
        return self._update(fix)

    @abc.abstractmethod
    def estimate(self) -> Estimate:
        """Current pose and 3x3 covariance of (x, y, θ)."""

    def anchor(self, fix: GpsFix, known_xy) -> bool:
        """The chair stands at the known point ``known_xy`` (m): re-take the GPS bias (§2.18.2)."""
        if not fix.has_fix:
            return False
        self.bias.anchor(fix, known_xy)
        return True

    @abc.abstractmethod
    def restart_from_gps(
        self,
        fix: GpsFix,
        theta_rad: float | None = None,
        sigma_theta_rad: float | None = None,
        at_rest: Sequence[GpsFix] = (),
    ) -> bool:
        """Kidnapping restart (§3.7.2): take the position from GPS, reset odometry; heading ``theta_rad``
        (σ ``sigma_theta_rad``, default the start's) if known. ``at_rest``: fixes taken with the chair at
        rest where it now is (the kidnap watch's confirmation): the position is the median of theirs and
        ``fix``'s (:meth:`_rest_position`)."""

    @staticmethod
    def _rest_position(z: np.ndarray, fix: GpsFix, at_rest: Sequence[GpsFix], project) -> np.ndarray:
        """``z`` (``fix`` projected by ``project``), or with ``at_rest`` fixes the per-axis median of all of
        them projected (m): robust to a GPS error step during less than half of them."""
        pts = [z] + [q for q in (project(f) for f in at_rest if f is not fix and f.has_fix) if q is not None]
        return z if len(pts) == 1 else np.median(np.asarray(pts, dtype=float), axis=0)

    def gps_offset_m(self, fix: GpsFix) -> float | None:
        """Distance (m) from the estimate to where ``fix`` puts the chair; None: this kind cannot say
        (no kidnapping detection)."""
        return None

    # -- helpers ------------------------------------------------------------------------------------
    def _R(self, fix: GpsFix) -> np.ndarray:
        s = gps_sigma_m(fix, self.conf)
        return np.diag([s * s, s * s])

    def _heading_from_fix(self, fix: GpsFix, theta_rad: float | None) -> float | None:
        if theta_rad is not None:
            return float(theta_rad)
        if fix.course_deg is not None and fix.speed_m_s is not None and fix.speed_m_s > 0.5:
            return wrap_angle(math.radians(90.0 - fix.course_deg))  # bearing (CW from N) -> CCW from E
        return None

    @abc.abstractmethod
    def _reset(self, start_pose: Pose2D) -> None:
        """Reset the kind's own state to ``start_pose``."""

    @abc.abstractmethod
    def _predict(self, odometry: Odometry) -> None:
        """Propagate the kind's state with one odometry period."""

    @abc.abstractmethod
    def _update(self, fix: GpsFix) -> bool:
        """Fuse one fresh fix; False when gated out."""


__all__ = ["Localizer"]
