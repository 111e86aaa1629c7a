"""EKF localisers (§3.3-3.7, App. A): the thesis' 3-state filter fed with bias-subtracted GPS
(§2.18.2) and the project's improved 7-state filter (GPS bias states, wheel calibration, χ² gating,
recovery, course-over-ground heading), with the kidnapping restart (§3.7.2). The filter cores live in
:mod:`classic.localization.ekf`.

Frame: ENU metres about the route datum; heading rad CCW from east.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence

import numpy as np

from classic.gps.bias import LocalFrame
from classic.localization.base import Localizer
from classic.localization.conf import LocalizerConf, gps_sigma_m
from classic.localization.ekf import (
    PoseEkf,
    UpdateRecord,
    chi2_1dof,
    chi2_2dof,
    dead_reckon,
    pose_cov_from_fix,
)
from classic.localization.sidewalk import SidewalkLine, normal_row
from classic.localization.sidewalk_landmark import EdgeMeasurement
from classic.types import Estimate, GpsFix, Odometry, Pose2D, wrap_angle

# The logger keeps its pre-split name so log configuration, filters and log lines stay unchanged.
log = logging.getLogger("classic.localization")


class EkfLocalizer(Localizer):
    """``thesis``: 3-state EKF fed with bias-subtracted GPS (§2.18.2, §3.3-3.6), no gating.
    ``improved``: 7-state EKF: the GPS bias as Gauss-Markov states initialised from the first fix at
    the known start, the wheel calibration (yaw-rate scale, heading drift per metre), χ² gating of
    each fix (Ohno et al. 2004, §1.3), recovery after persistent rejections, and the fix's course over
    ground as a heading measurement while moving (``course_update``)."""

    def __init__(self, conf: LocalizerConf, frame: LocalFrame) -> None:
        super().__init__(conf, frame)
        self.improved = conf.kind == "improved"
        self.ekf = self._new_ekf()
        gated = self.improved and conf.gate_prob < 1.0
        self.gate = chi2_2dof(conf.gate_prob) if gated else math.inf
        self.gate_1dof = chi2_1dof(conf.gate_prob) if gated else math.inf
        self.n_rejected = 0
        self.n_recoveries = 0
        self._bias_ready = False
        self._reject_since: float | None = None
        self._acquire: dict | None = None
        self._omega = 0.0
        self._course_t_s: float | None = None
        self.edge_states: dict[str, int] = {}
        """Index of each sidewalk edge's learned-offset error among the states (:meth:`add_edge_state`)."""

    def _new_ekf(self) -> PoseEkf:
        c = self.conf
        return PoseEkf(
            c.sigma_v_m_s,
            c.sigma_omega_rad_s,
            with_bias=self.improved,
            bias_sigma_m=c.bias_sigma_m,
            bias_tau_s=c.bias_tau_s,
            with_odo_cal=self.improved and c.odo_cal,
            cal_sigmas=(c.odo_scale_sigma, c.odo_drift_sigma_rad_m),
            omega_rel_sigma=c.omega_rel_sigma if self.improved else 0.0,
            slip=c.slip if self.improved else None,
        )

    def _reset(self, start_pose: Pose2D) -> None:
        c = self.conf
        if self.edge_states:  # a new episode: the learned edges' states go with the old route
            self.ekf = self._new_ekf()
            self.edge_states = {}
        x = np.zeros(self.ekf.dim)
        x[:3] = start_pose.as_array()
        diag = [c.init_sigma_xy_m**2, c.init_sigma_xy_m**2, c.init_sigma_theta_rad**2]
        if self.improved:
            diag += [c.bias_sigma_m**2, c.bias_sigma_m**2]
        if self.ekf.i_cal is not None:
            diag += [c.odo_scale_sigma**2, c.odo_drift_sigma_rad_m**2]
        if self.ekf.i_speed is not None:
            diag.append(c.slip.speed_scale_sigma**2)
        self.ekf.set_state(x, np.diag(diag))
        self._bias_ready = False
        self._reject_since = None
        self._acquire = None
        self._course_t_s = None
        self.history.step(self.t_s, self.ekf.x, self.ekf.P)

    def _predict(self, odometry: Odometry) -> None:
        self.ekf.predict(odometry.v_m_s, odometry.omega_rad_s, odometry.dt_s)
        self._omega = odometry.omega_rad_s
        if self._acquire is not None:
            self._acquire["odo"] = dead_reckon(self._acquire["odo"], odometry)
        if self.history.maxlen:
            self.history.step(self.t_s, self.ekf.x, self.ekf.P)

    def _R(self, fix: GpsFix) -> np.ndarray:
        s = gps_sigma_m(fix, self.conf) * (self.conf.white_fraction if self.improved else 1.0)
        return np.diag([s * s, s * s])

    def _update(self, fix: GpsFix) -> bool:
        R = self._R(fix)
        x = self.ekf.kf.x
        if not self._bias_ready:
            # §2.18.2: the first fix at the known start holds the bias; it says nothing about the pose.
            self.bias.anchor(fix, x[0:2, 0])
            if self.improved:
                self.ekf.init_bias_from_fix(self.bias.raw(fix), R)
            self._bias_ready = True
            return True
        z = self._measure(fix)
        if z is None:
            return False
        if self._acquire is not None:
            return self._acquire_heading(z, R)
        y, S, nis = self.ekf.innovation(z, R)
        accepted = nis <= self.gate
        K = None
        if accepted:
            K = self.ekf.update(z, R).copy()
            self._reject_since = None
        else:
            self.n_rejected += 1
            if self._reject_since is None:
                self._reject_since = fix.t_s
            elif fix.t_s - self._reject_since >= self.conf.recover_after_s:
                self._recover(z, R)
                accepted = True
        self.history.update(UpdateRecord(fix.t_s, z, y, S, nis, accepted, K, self.ekf.P))
        if self.improved and self.conf.course_update:
            self._update_course(fix)
        return accepted

    def _update_course(self, fix: GpsFix) -> None:
        """Heading from the fix's course over ground (velocity since the previous epoch).

        The course is the direction of the chord since the previous fix: the heading half an epoch
        ago, θ - Ω Δt/2. σ_course = σ_speed / speed (rad); χ² (1 dof) gate at ``gate_prob``.
        """
        c = self.conf
        last, self._course_t_s = self._course_t_s, fix.t_s
        if fix.course_deg is None or fix.speed_m_s is None or fix.speed_m_s < c.course_min_speed_m_s:
            return
        dt = 0.0 if last is None else min(fix.t_s - last, 1.0)
        z = wrap_angle(math.radians(90.0 - fix.course_deg) + 0.5 * self._omega * dt)
        r = (c.gps_speed_sigma_m_s / fix.speed_m_s) ** 2
        self.ekf.update_heading(z, r, self.gate_1dof)

    def _measure(self, fix: GpsFix) -> np.ndarray | None:
        """The fix in the local frame: bias-subtracted (thesis) or raw (the bias is a state)."""
        return self.bias.raw(fix) if self.improved else self.bias.project(fix)

    def _corrected(self, z: np.ndarray) -> np.ndarray:
        """A measurement minus the estimated bias: the position it implies."""
        return z - self.ekf.kf.x[3:5, 0] if self.improved else z

    def _recover(self, z: np.ndarray, R: np.ndarray) -> None:
        """Persistent rejections: re-initialise rather than stay lost (``conf.recover``)."""
        self.n_recoveries += 1
        self._reject_since = None
        x, P = self.ekf.x, self.ekf.P
        if self.conf.recover == "bias" and self.improved:
            log.info("GPS rejected for %.1f s: re-taking the GPS bias at the current pose", self.conf.recover_after_s)
            self.ekf.init_bias_from_fix(z, R)
            return
        log.info("GPS rejected for %.1f s: re-taking the position from GPS", self.conf.recover_after_s)
        x[0:2] = self._corrected(z)
        P_new = pose_cov_from_fix(P, R, math.sqrt(P[2, 2]), self.improved)
        self.ekf.set_state(x, P_new)

    def anchor(self, fix: GpsFix, known_xy) -> bool:
        """At a known point: set the position there and re-take the GPS bias from ``fix`` (§2.18.2)."""
        if not fix.has_fix:
            return False
        c = self.conf
        x, P = self.ekf.x, self.ekf.P
        x[0:2] = np.asarray(known_xy, float)
        P[0:2, :] = 0.0
        P[:, 0:2] = 0.0
        P[0, 0] = P[1, 1] = c.init_sigma_xy_m**2
        self.ekf.set_state(x, P)
        self.bias.anchor(fix, known_xy)
        if self.improved:
            self.ekf.init_bias_from_fix(self.bias.raw(fix), self._R(fix))
        self._bias_ready = True
        self._reject_since = None
        self._last_fix_key = (fix.t_s, fix.utc_s)
        return True

    def gps_offset_m(self, fix: GpsFix) -> float | None:
        """Distance (m) from the estimated position to the position ``fix`` implies (bias-corrected);
        None before the bias is anchored or without a position."""
        if not self._bias_ready or not fix.has_fix:
            return None
        z = self._measure(fix)
        if z is None:
            return None
        return float(np.hypot(*(self._corrected(z) - self.ekf.kf.x[0:2, 0])))

    def restart_from_gps(
        self,
        fix: GpsFix,
        theta_rad: float | None = None,
        sigma_theta_rad: float | None = None,
        at_rest: Sequence[GpsFix] = (),
    ) -> bool:
        """Kidnapping restart (§3.7.2): position from GPS (minus the bias), odometry reset; with
        ``at_rest`` fixes, from their median with ``fix`` (:meth:`Localizer._rest_position`).

        The heading is ``theta_rad`` if given (σ ``sigma_theta_rad``, default ``init_sigma_theta_rad``),
        else the fix's course when moving, else it is taken from GPS once the chair has driven
        ``conf.acquire_dist_m`` (until then its variance is π²).
        """
        if not fix.has_fix:
            return False
        R = self._R(fix)
        project = self.bias.raw if self.improved or self.bias.bias_xy is None else self.bias.project
        z = project(fix)
        if z is None:
            return False
        z = self._rest_position(z, fix, at_rest, project)
        if not self._bias_ready and self.improved:
            # no bias known yet: the restart fix itself is the best position; bias prior stays wide.
            self._bias_ready = True
            self.ekf.kf.x[3:5, 0] = 0.0
        if self.bias.bias_xy is None:
            self.bias.anchor(fix, z)
        self.t_s = max(self.t_s, fix.t_s)
        self._last_fix_key = (fix.t_s, fix.utc_s)
        self._reject_since = None
        theta = self._heading_from_fix(fix, theta_rad)
        x, P = self.ekf.x, self.ekf.P
        x[0:2] = self._corrected(z)
        sigma_theta = (sigma_theta_rad or self.conf.init_sigma_theta_rad) if theta is not None else math.pi
        if theta is not None:
            x[2] = theta
            self._acquire = None
        else:
            self._acquire = {"p0": x[0:2].copy(), "odo": np.zeros(3), "R": R}
        self.ekf.set_state(x, pose_cov_from_fix(P, R, sigma_theta, self.improved))
        log.info(
            "restart from GPS at (%.1f, %.1f) m, heading %s", x[0], x[1], "known" if theta is not None else "to acquire"
        )
        return True

    def _acquire_heading(self, z: np.ndarray, R: np.ndarray) -> bool:
        """After a restart without heading: position from each fix; heading once far enough."""
        acq = self._acquire
        zc = self._corrected(z)
        x, P = self.ekf.x, self.ekf.P
        x[0:2] = zc
        d_gps = zc - acq["p0"]
        d_odo = acq["odo"][0:2]
        dist = float(np.hypot(*d_odo))
        sigma_theta = math.pi
        if dist >= self.conf.acquire_dist_m and float(np.hypot(*d_gps)) > 0.5 * dist:
            theta0 = math.atan2(d_gps[1], d_gps[0]) - math.atan2(d_odo[1], d_odo[0])
            x[2] = wrap_angle(theta0 + acq["odo"][2])
            sigma_theta = math.sqrt(R[0, 0] + acq["R"][0, 0]) / dist
            self._acquire = None
            log.info("heading acquired after restart: %.1f deg", math.degrees(x[2]))
        self.ekf.set_state(x, pose_cov_from_fix(P, R, sigma_theta, self.improved))
        return True

    def update_lateral(self, a_xy: np.ndarray, u_xy: np.ndarray, offset_m: float, sigma_m: float) -> bool:
        """The sidewalk as a landmark (:mod:`classic.localization.sidewalk`): the chair measured ``offset_m``
        (m, left +) from the line through ``a_xy`` along the unit ``u_xy``, σ ``sigma_m``; χ² (1 dof) gate
        at ``gate_prob``. False when gated out, not finite, or during a heading acquisition."""
        if self._acquire is not None or not math.isfinite(offset_m) or not sigma_m > 0.0:
            return False
        x = self.ekf.kf.x[:, 0]
        y = offset_m - SidewalkLine.offset(a_xy, u_xy, float(x[0]), float(x[1]))
        _nis, applied = self.ekf.update_scalar(normal_row(u_xy, self.ekf.dim), y, sigma_m * sigma_m, self.gate_1dof)
        return applied

    def add_edge_state(self, side: str, learned_row: np.ndarray, detect_var_m2: float) -> int:
        """An edge offset learned from the estimate (:mod:`classic.localization.sidewalk_landmark`) errs as
        the estimate it was learned from did, ``learned_row`` (3,) being the offset's derivatives by (x, y,
        θ), plus the detection's ``detect_var_m2`` (m²): that error becomes a state, so that the edges never
        make the filter surer across the path than the start it learned them from. Returns its index."""
        row = np.zeros(self.ekf.dim)
        row[:3] = learned_row
        P = self.ekf.kf.P
        index = self.ekf.add_state(row @ P, float(row @ P @ row) + detect_var_m2)
        self.edge_states[side] = index
        return index

    def update_edge(self, m: EdgeMeasurement, sigma_m: float) -> bool:
        """The sidewalk as a landmark in the closed loop (:mod:`classic.localization.sidewalk_landmark`): an
        edge seen at the body lateral ``m.y_m``, σ ``sigma_m``; the pose's (x, y, θ) row of
        :meth:`EdgeMeasurement.predicted` (and the edge's learned-offset error, when a state), χ² (1 dof)
        gate at ``gate_prob``. False when gated out, not finite, or during a heading acquisition."""
        if self._acquire is not None or not math.isfinite(m.y_m) or not sigma_m > 0.0:
            return False
        x = self.ekf.kf.x[:, 0]
        state = self.edge_states.get(m.side)
        if state is not None:
            m = dataclasses.replace(m, e_m=m.e_m + float(x[state]))
        y_pred, row = m.predicted(float(x[0]), float(x[1]), float(x[2]))
        h = np.zeros(self.ekf.dim)
        h[:3] = row
        if state is not None:  # ∂y/∂e = -∂y/∂d (= 1 / cos φ), d the offset along the normal (-u_y, u_x)
            h[state] = -float(row[0] * -m.u[1] + row[1] * m.u[0])
        _nis, applied = self.ekf.update_scalar(h, m.y_m - y_pred, sigma_m * sigma_m, self.gate_1dof)
        return applied

    def estimate(self) -> Estimate:
        x, P = self.ekf.kf.x[:, 0], self.ekf.kf.P
        return Estimate(self.t_s, Pose2D(float(x[0]), float(x[1]), float(x[2])), P[:3, :3].copy())

    @property
    def bias_xy(self) -> np.ndarray:
        """Current GPS-bias estimate (m): the states (improved) or the anchored bias (thesis)."""
        if self.improved:
            return self.ekf.x[3:5]
        return np.zeros(2) if self.bias.bias_xy is None else self.bias.bias_xy.copy()


__all__ = ["EkfLocalizer"]
