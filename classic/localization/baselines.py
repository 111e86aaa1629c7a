"""Baseline localisers for the benchmark: dead reckoning alone (§3.3 eqs 3.16-3.18, with the thesis'
prediction covariance) and GPS-only position, raw or bias-subtracted (§2.18.1-2.18.2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from classic.gps.bias import LocalFrame
from classic.localization.base import Localizer
from classic.localization.conf import LocalizerConf, gps_sigma_m
from classic.localization.ekf import PoseEkf
from classic.types import Estimate, GpsFix, Odometry, Pose2D


class OdometryLocalizer(Localizer):
    """Dead reckoning alone (eqs 3.16-3.18) with the covariance the thesis' prediction gives it."""

    def __init__(self, conf: LocalizerConf, frame: LocalFrame) -> None:
        super().__init__(conf, frame)
        self.ekf = PoseEkf(conf.sigma_v_m_s, conf.sigma_omega_rad_s)

    def _reset(self, start_pose: Pose2D) -> None:
        c = self.conf
        self.ekf.set_state(
            start_pose.as_array(), np.diag([c.init_sigma_xy_m**2, c.init_sigma_xy_m**2, c.init_sigma_theta_rad**2])
        )

    def _predict(self, odometry: Odometry) -> None:
        self.ekf.predict(odometry.v_m_s, odometry.omega_rad_s, odometry.dt_s)
        if self.history.maxlen:
            self.history.step(self.t_s, self.ekf.x, self.ekf.P)

    def _update(self, fix: GpsFix) -> bool:
        return False

    def restart_from_gps(
        self,
        fix: GpsFix,
        theta_rad: float | None = None,
        sigma_theta_rad: float | None = None,
        at_rest: Sequence[GpsFix] = (),
    ) -> bool:
        """Restart dead reckoning at the raw GPS position (there is no bias estimate); with ``at_rest``
        fixes, their median with ``fix``'s."""
        z = self.bias.raw(fix)
        if z is None:
            return False
        z = self._rest_position(z, fix, at_rest, self.bias.raw)
        x = self.ekf.x
        theta = self._heading_from_fix(fix, theta_rad)
        x[0:2] = z
        if theta is not None:
            x[2] = theta
        s = gps_sigma_m(fix, self.conf)
        st = (sigma_theta_rad or self.conf.init_sigma_theta_rad) if theta is not None else math.pi
        self.ekf.set_state(x, np.diag([s * s, s * s, st * st]))
        return True

    def estimate(self) -> Estimate:
        x = self.ekf.kf.x[:, 0]
        return Estimate(self.t_s, Pose2D(float(x[0]), float(x[1]), float(x[2])), self.ekf.kf.P.copy())


class GpsOnlyLocalizer(OdometryLocalizer):
    """Position = the latest projected fix, raw (``raw_gps``) or bias-subtracted (``bias_gps``,
    §2.18.2); heading from dead reckoning. A baseline for the benchmark, not a filter."""

    def _reset(self, start_pose: Pose2D) -> None:
        super()._reset(start_pose)
        self._xy = self._start_xy.copy()
        self._sigma = self.conf.init_sigma_xy_m

    def _update(self, fix: GpsFix) -> bool:
        if self.conf.kind == "bias_gps":
            if self.bias.bias_xy is None:
                self.bias.anchor(fix, self._xy)
            z = self.bias.project(fix)
        else:
            z = self.bias.raw(fix)
        if z is None:
            return False
        self._xy = z
        self._sigma = gps_sigma_m(fix, self.conf)
        return True

    def restart_from_gps(
        self,
        fix: GpsFix,
        theta_rad: float | None = None,
        sigma_theta_rad: float | None = None,
        at_rest: Sequence[GpsFix] = (),
    ) -> bool:
        """The position is the latest fix, as always for this baseline (``at_rest`` unused)."""
        if not super().restart_from_gps(fix, theta_rad, sigma_theta_rad):
            return False
        self._last_fix_key = None
        return self.update_gps(fix)

    def estimate(self) -> Estimate:
        cov = np.diag([self._sigma**2, self._sigma**2, float(self.ekf.kf.P[2, 2])])
        theta = float(self.ekf.kf.x[2, 0])
        return Estimate(self.t_s, Pose2D(float(self._xy[0]), float(self._xy[1]), theta), cov)


__all__ = ["GpsOnlyLocalizer", "OdometryLocalizer"]
