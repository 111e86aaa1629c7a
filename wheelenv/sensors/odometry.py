"""Simulated wheel encoders of a differential-drive chair (§3.3.1, §3.4): ticks -> V, Omega.

Model (all lengths m, angles rad, times s):

* Geometry: the simulated chair's true wheels have radius ``wheel_radius_m`` and track ``track_width_m``.
  The odometry converts ticks with *calibrated* values that are off by systematic errors drawn once
  per episode: ``r_hat = r (1 + e)`` per wheel (``radius_error_std``) and ``L_hat = L (1 + e_L)``
  (``track_error_std``).
* Encoders: ``ticks_per_rev`` counts per wheel revolution (4096: a 1024-line quadrature encoder on
  the wheel axle, 0.26 mm of travel per count). Cumulative counts are integers,
  ``floor(angle * ticks_per_rev / 2 pi)``; V and Omega come from the count differences over ``dt_s``
  (§3.3.1; the thesis' V formula has a minus sign, a typo: V = (d_r + d_l) / (2 dt)).
* Noise, the thesis' sigma_V = 0.0022 and sigma_Omega = 0.0135 (§3.4, §3.7.4): the std of the white
  errors w_V, w_Omega of the measured linear speed (m/s) and yaw rate (rad/s) per 10 Hz sample (Q =
  diag(sigma_V^2, sigma_Omega^2) with G carrying dt in §3.4: absolute velocity errors, not
  proportional factors). Here they are the *total* per-sample std at ``ref_dt_s`` = 0.1 s, counting the
  quantisation: the model injects the remainder as wheel-travel noise (unmodelled micro-slip, so it
  enters the ticks) while the chair moves (a parked chair's counts stay still). At another period dt
  the std scales as sqrt(ref_dt / dt), which keeps the drift per unit time the same.
* Slip in turns (``measure`` only: in pybullet the physics slips): the wheels over-rotate on the
  differential part by ``1 + turn_slip_gain_s_rad |omega|`` plus a random part of std
  ``turn_slip_noise |omega|`` rad/s (the §3.7.1 remark: the chair turns even when it slips).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.types import Odometry
from wheelenv.sensors.errors import SensorError

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class OdometryConf:
    """Wheel-encoder odometry: thesis noise, encoder resolution, geometry and its errors."""

    sigma_v_m_s: float = 0.0022
    """Per-sample std of the measured V at ``ref_dt_s`` (§3.7.4)."""
    sigma_omega_rad_s: float = 0.0135
    """Per-sample std of the measured Omega at ``ref_dt_s`` (§3.7.4)."""
    ref_dt_s: float = 0.1
    """The period the sigmas refer to: the 10 Hz Acropolis loop (§B.3)."""
    ticks_per_rev: int = 4096
    wheel_radius_m: float = 0.17
    track_width_m: float = 0.55
    radius_error_std: float = 0.003
    """Relative std of each wheel's calibrated radius error (drawn once per episode)."""
    track_error_std: float = 0.01
    """Relative std of the calibrated track-width error (drawn once per episode)."""
    turn_slip_gain_s_rad: float = 0.03
    turn_slip_noise: float = 0.02
    rest_speed_m_s: float = 1e-4
    """Below this wheel speed the wheel is at rest: no noise is injected."""

    def __post_init__(self) -> None:
        for name in ("ref_dt_s", "wheel_radius_m", "track_width_m"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"OdometryConf.{name} must be > 0, got {getattr(self, name)!r}")
        for name in (
            "sigma_v_m_s",
            "sigma_omega_rad_s",
            "radius_error_std",
            "track_error_std",
            "turn_slip_gain_s_rad",
            "turn_slip_noise",
            "rest_speed_m_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"OdometryConf.{name} must be finite and >= 0, got {value!r}")
        if self.ticks_per_rev < 1:
            raise ConfigError(f"OdometryConf.ticks_per_rev must be >= 1, got {self.ticks_per_rev}")

    @classmethod
    def from_mapping(cls, data) -> OdometryConf:
        return from_mapping(cls, data)

    @property
    def tick_m(self) -> float:
        """Nominal wheel travel per count (m)."""
        return TWO_PI * self.wheel_radius_m / self.ticks_per_rev


class WheelEncoders:
    """The chair's two encoders and the odometry computed from them, for one episode.

    ``measure(t, v, omega, dt)`` for kinematic simulation; ``from_wheel_angles(t, left, right, dt)`` for
    the pybullet chair (true cumulative wheel angles). Both go through the same quantisation, noise and
    calibration errors.
    """

    def __init__(self, conf: OdometryConf, rng: np.random.Generator):
        self.conf = conf
        self._rng = rng
        e = rng.standard_normal(3)
        self.radius_error = (conf.radius_error_std * float(e[0]), conf.radius_error_std * float(e[1]))
        """Relative errors (left, right) of the calibrated wheel radii."""
        self.track_error = conf.track_error_std * float(e[2])
        self.r_hat_m = (
            conf.wheel_radius_m * (1.0 + self.radius_error[0]),
            conf.wheel_radius_m * (1.0 + self.radius_error[1]),
        )
        """Calibrated radii (left, right) the odometry uses (m)."""
        self.track_hat_m = conf.track_width_m * (1.0 + self.track_error)
        self._angle = [0.0, 0.0]  # encoder shaft angle (left, right) incl. injected noise, rad
        self.left_ticks = 0
        self.right_ticks = 0
        self._true_angles: tuple[float, float] = (0.0, 0.0)
        self._sigmas: tuple[float, float, float] = (math.nan, 0.0, 0.0)  # (dt_s, sv, sw) last computed

    def injected_sigmas(self, dt_s: float) -> tuple[float, float]:
        """Std (m/s, rad/s) of the injected noise at period ``dt_s``: sigma(dt)^2 minus quantisation."""
        cached = self._sigmas
        if cached[0] == dt_s:
            return cached[1], cached[2]
        c = self.conf
        scale = math.sqrt(c.ref_dt_s / dt_s)
        q = TWO_PI * 0.5 * (self.r_hat_m[0] + self.r_hat_m[1]) / c.ticks_per_rev
        qv2 = q * q / (12.0 * dt_s * dt_s)
        qw2 = q * q / (3.0 * self.track_hat_m**2 * dt_s * dt_s)
        sv = math.sqrt(max((c.sigma_v_m_s * scale) ** 2 - qv2, 0.0))
        sw = math.sqrt(max((c.sigma_omega_rad_s * scale) ** 2 - qw2, 0.0))
        self._sigmas = (dt_s, sv, sw)
        return sv, sw

    def measure(self, t_s: float, v_true: float, omega_true: float, dt_s: float) -> Odometry:
        """Odometry over the last ``dt_s`` for the chair's true speeds (m/s, rad/s) over that period."""
        if not (dt_s > 0.0 and math.isfinite(t_s + dt_s + v_true + omega_true)):
            _check(t_s, dt_s, v_true, omega_true)
        c = self.conf
        n = self._rng.standard_normal(3).tolist()
        moving = abs(v_true) > c.rest_speed_m_s or abs(omega_true) * c.track_width_m > c.rest_speed_m_s
        diff = omega_true * c.track_width_m / 2.0  # true differential wheel speed, m/s
        if moving:
            diff = diff * (1.0 + c.turn_slip_gain_s_rad * abs(omega_true))
            diff += c.turn_slip_noise * abs(omega_true) * n[2] * c.track_width_m / 2.0
        r = c.wheel_radius_m
        dphi_l = (v_true - diff) * dt_s / r
        dphi_r = (v_true + diff) * dt_s / r
        return self._integrate(t_s, dphi_l, dphi_r, dt_s, moving, n)

    def set_wheel_angles(self, left_rad: float, right_rad: float) -> None:
        """Declare the true wheel angles (rad) at the start, for :meth:`from_wheel_angles`."""
        self._true_angles = (float(left_rad), float(right_rad))

    def from_wheel_angles(self, t_s: float, left_rad: float, right_rad: float, dt_s: float) -> Odometry:
        """Odometry from the true cumulative wheel rotation angles (rad, + = rolling forward)."""
        if not (dt_s > 0.0 and math.isfinite(t_s + dt_s + left_rad + right_rad)):
            _check(t_s, dt_s, left_rad, right_rad)
        n = self._rng.standard_normal(3).tolist()
        dphi_l = left_rad - self._true_angles[0]
        dphi_r = right_rad - self._true_angles[1]
        self._true_angles = (float(left_rad), float(right_rad))
        rest = self.conf.rest_speed_m_s * dt_s / self.conf.wheel_radius_m
        moving = abs(dphi_l) > rest or abs(dphi_r) > rest
        return self._integrate(t_s, dphi_l, dphi_r, dt_s, moving, n)

    def _integrate(
        self, t_s: float, dphi_l: float, dphi_r: float, dt_s: float, moving: bool, n: list[float]
    ) -> Odometry:
        """Shared path: add noise to the wheel travel, quantise to counts, convert with r_hat, L_hat."""
        c = self.conf
        if moving:
            sv, sw = self.injected_sigmas(dt_s)
            wv, ww = sv * n[0], sw * n[1]
            dphi_l += (wv - ww * self.track_hat_m / 2.0) * dt_s / self.r_hat_m[0]
            dphi_r += (wv + ww * self.track_hat_m / 2.0) * dt_s / self.r_hat_m[1]
        self._angle[0] += dphi_l
        self._angle[1] += dphi_r
        per = c.ticks_per_rev / TWO_PI
        left = math.floor(self._angle[0] * per)
        right = math.floor(self._angle[1] * per)
        d_l = (left - self.left_ticks) * TWO_PI * self.r_hat_m[0] / c.ticks_per_rev
        d_r = (right - self.right_ticks) * TWO_PI * self.r_hat_m[1] / c.ticks_per_rev
        self.left_ticks, self.right_ticks = left, right
        v = (d_r + d_l) / (2.0 * dt_s)
        omega = (d_r - d_l) / (self.track_hat_m * dt_s)
        return Odometry(t_s=t_s, v_m_s=v, omega_rad_s=omega, dt_s=dt_s, left_ticks=left, right_ticks=right)


def _check(t_s: float, dt_s: float, a: float, b: float) -> None:
    """Raise for a non-finite input or ``dt_s <= 0``; callers test the cheap sum first (a sum that
    overflowed with finite inputs lands here and passes)."""
    if not (math.isfinite(t_s) and math.isfinite(a) and math.isfinite(b)):
        raise SensorError("odometry: non-finite time, speed or angle")
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise SensorError(f"odometry: dt_s must be > 0, got {dt_s!r}")
