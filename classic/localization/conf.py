"""Localiser settings (:class:`LocalizerConf`, thesis defaults: σ_V, σ_Ω of §3.7.4) and the GPS
measurement noise read from a fix (§2.8 PGRME HPE / GGA HDOP, §2.10 error characterisation).

GPS measurement noise (per axis standard deviation σ, metres), first that applies:
``σ = HPE / hpe_sigmas`` (Garmin PGRME HPE, taken as a 2σ radius by default), else
``σ = HDOP × uere_m``, else ``gps_sigma_m``; then floored at ``gps_sigma_min_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from classic.gps.bias import BiasConf
from classic.localization.ekf import SlipModel
from classic.types import GpsFix

Kind = Literal["thesis", "improved", "odometry", "raw_gps", "bias_gps"]


@dataclass(frozen=True)
class LocalizerConf:
    """Localiser settings. Defaults are the thesis' values where it gives them."""

    kind: Kind = "improved"
    sigma_v_m_s: float = 0.0022
    """σ_V (§3.7.4): std of the measured linear speed's white noise, m/s, per odometry period."""
    sigma_omega_rad_s: float = 0.0135
    """σ_Ω (§3.7.4): std of the measured yaw rate's white noise, rad/s, per odometry period."""
    init_sigma_xy_m: float = 0.05
    """Uncertainty of the known start position (the chair is placed on the start point)."""
    init_sigma_theta_rad: float = 0.035
    """Uncertainty of the known start heading (~2°)."""
    gps_sigma_m: float = 1.5
    """Per-axis GPS σ when the fix carries neither HPE nor HDOP."""
    gps_sigma_source: Literal["auto", "conf"] = "auto"
    """``auto``: from HPE/HDOP when given (see module doc); ``conf``: always ``gps_sigma_m``."""
    hpe_sigmas: float = 2.0
    """HPE (PGRME) is read as this many per-axis σ."""
    uere_m: float = 1.0
    """User-equivalent range error for σ = HDOP × UERE."""
    gps_sigma_min_m: float = 0.2
    bias: BiasConf = field(default_factory=BiasConf)
    bias_sigma_m: float = 1.765
    """Improved filter: stationary σ of each GPS-bias axis (first-order Gauss-Markov). The receiver's
    measured error spectrum (§2.10; wheelenv gps18-waas: slow bias 1.62 m / 1 h plus wander 0.35 m /
    15 min) as one state with the same increment variance per second over a test of minutes:
    σ²/τ = 1.62²/3600 + 0.35²/900 with τ = 3600 s."""
    bias_tau_s: float = 3600.0
    """Improved filter: correlation time of the GPS bias."""
    odo_cal: bool = True
    """Improved filter: estimate the wheel calibration (yaw-rate scale, heading drift per metre)."""
    odo_scale_sigma: float = 0.02
    """Improved filter: prior σ of the yaw-rate scale error (track width, slip), relative."""
    odo_drift_sigma_rad_m: float = 0.01
    """Improved filter: prior σ of the heading drift per metre from unequal wheel radii, rad/m."""
    omega_rel_sigma: float = 0.05
    """Improved filter: extra white yaw-rate noise, relative to |Ω| (slip in turns, §3.7.1)."""
    slip: SlipModel = field(default_factory=SlipModel)
    """Improved filter: the speed scale and the spot-turn yaw scale as states, and the drift of a turn on
    the spot (:class:`classic.localization.ekf.SlipModel`; off by default)."""
    white_fraction: float = 0.11
    """Improved filter: R uses this fraction of the fix's σ (0.1 m for the GPS 18's HPE 1.8 m in open
    sky: its white error is ~2-5 cm, §2.10 Fig 2.8); the rest of the receiver's error is slow and lives
    in the bias states (the thesis filter uses the whole σ as white noise)."""
    course_update: bool = True
    """Improved filter: use the fix's course over ground as a heading measurement while moving (the
    receiver's Doppler velocity carries none of the slow position error, §2.8 RMC/VTG)."""
    gps_speed_sigma_m_s: float = 0.05
    """Per-axis σ of the receiver's velocity (Garmin GPS 18 specification: 0.1 knot RMS)."""
    course_min_speed_m_s: float = 0.3
    """Course is used only above this ground speed (its σ is ``gps_speed_sigma_m_s / speed``)."""
    gate_prob: float = 0.999
    """Improved filter: χ² (2 dof) gate on the innovation's Mahalanobis distance; 1.0 disables it."""
    recover_after_s: float = 5.0
    """Improved filter: after this long of consecutive rejections, re-initialise (see ``recover``)."""
    recover: Literal["bias", "pose"] = "bias"
    """``bias``: the GPS error changed, re-take the bias from the fix at the current pose;
    ``pose``: odometry is lost, re-take the position from the fix minus the current bias."""
    max_fix_age_s: float = 1.0
    """A fix older than this behind the filter's clock is stale and not applied."""
    acquire_dist_m: float = 3.0
    """Restart without a heading: distance to drive before the heading is taken from GPS."""
    history_len: int = 3000
    """Entries kept of P, K, innovations, NIS and gating decisions (0: none)."""

    def __post_init__(self) -> None:
        positive = (
            "init_sigma_xy_m",
            "init_sigma_theta_rad",
            "gps_sigma_m",
            "hpe_sigmas",
            "uere_m",
            "bias_sigma_m",
            "bias_tau_s",
            "white_fraction",
            "recover_after_s",
            "max_fix_age_s",
            "acquire_dist_m",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if (
            min(
                self.sigma_v_m_s,
                self.sigma_omega_rad_s,
                self.gps_sigma_min_m,
                self.odo_scale_sigma,
                self.odo_drift_sigma_rad_m,
                self.omega_rel_sigma,
            )
            < 0
        ):
            raise ValueError("noise standard deviations must be >= 0")
        if not 0.0 < self.gate_prob <= 1.0:
            raise ValueError(f"gate_prob must be in (0, 1], got {self.gate_prob}")
        if self.history_len < 0:
            raise ValueError("history_len must be >= 0")


def gps_sigma_m(fix: GpsFix, conf: LocalizerConf) -> float:
    """Per-axis σ (m) of a fix's horizontal position (module doc for the mapping)."""
    sigma = conf.gps_sigma_m
    if conf.gps_sigma_source == "auto":
        if fix.hpe_m is not None and fix.hpe_m > 0:
            sigma = fix.hpe_m / conf.hpe_sigmas
        elif fix.hdop is not None and fix.hdop > 0:
            sigma = fix.hdop * conf.uere_m
    return max(sigma, conf.gps_sigma_min_m)


__all__ = ["Kind", "LocalizerConf", "gps_sigma_m"]
