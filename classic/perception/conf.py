"""CurbConf: the curb and obstacle detector's thresholds (App. C.2, §C.4.6), shared by the detector, the
ground fit, the step test, the tracker and the arbiter's margin command (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CurbConf:
    """Thresholds of the detector, the scenario logic, the margins and the margin command (SI units)."""

    drop_threshold_m: float = 0.04
    """A beam this far below the fitted ground is a negative obstacle (4 cm; curbs are 8-15 cm)."""
    rise_threshold_m: float = 0.04
    ground_tolerance_m: float = 0.02
    """Inlier band of the ground fit (height)."""
    roi_deg: tuple[float, float] = (60.0, 120.0)
    """§C.4.6 region of interest for the Den1 / Den2 decision."""
    den2_extend_deg: float = 30.0
    """§C.4.6 scenario 2: Den2 is searched 30° past (the mirror of) Den1's angle."""
    den1_default_deg: float = 65.0
    """§B.4: the value given to a missing Den1 (the lateral point where the 65° beam meets the ground)."""
    den2_default_deg: float = 120.0
    """§B.4: the value given to a missing Den2."""
    max_pitch_rad: float = math.radians(4.0)
    """Bound of the chair's pitch relative to the ground. A frontal drop of Δz (all beams beyond it) looks
    like a nose-up pitch (~2° for 10 cm) and is absorbed up to this bound (see ``ground.offset_m``)."""
    max_roll_rad: float = math.radians(6.0)
    fit_sigma_m: float = 0.7
    """Lateral scale (m) of the ground fit's beam weights exp(-y² / 2σ²)."""
    attitude_prior: float = 0.25
    """Weight of the attitude prior in the ground fit: at the pitch or roll bound a line pays this
    fraction of the cost of a scan all off the ground."""
    fit_min_points: int = 8
    fit_stride: int = 3
    """Ground-fit candidate search: two-point lines on every ``fit_stride``-th ROI beam, then all pairs
    within ``fit_stride - 1`` beams of the best ``fit_refine_pairs`` of them (0: none). ``fit_stride`` 1
    scores every pair (the exhaustive search; ~6x the cost)."""
    fit_refine_pairs: int = 3
    step_window: int = 4
    """Local step test (§C.2.3 R2 > R at an edge): beams fitted by a line z(y) on each side of a fall
    between neighbours. A fall of >= ``drop_threshold_m`` from sidewalk-level ground, measured between the
    two lines at the edge's lateral position (so a fitted ground tilted along a ramp does not shrink it),
    makes the surface beyond a negative obstacle up to the next rise, whatever the fitted line says there."""
    sunk_threshold_m: float = 0.08
    """A beam the fitted ground puts above it (a "wall") but this far below the chair's own plane (the level
    chair's ground line from the mount's height and tilt) is lower ground, a negative obstacle (m; 8 cm
    curbs; the nominal line errs by ~4.4 cm per degree of pitch at 2.5 m range)."""
    edge_resume_m: float = 1.0
    """A run is an obstacle, not an edge, if sidewalk-level ground resumes within this lateral distance."""
    resume_beams: int = 3
    noreturn_min_beams: int = 2
    """No-return beams where ground was expected form a negative obstacle only in runs this long; the
    same holds for unknown (NaN) beams, which are never ground (classic.types.LaserScan)."""
    max_unknown_roi_fraction: float = 0.5
    """More than this fraction of the ROI's beams unknown (NaN: dazzle, error codes) and the scan says
    nothing about the curbs ahead: the arbiter stops the chair (``no_laser``), as for a stale scan."""
    corridor_margin_m: float = 0.10
    """Obstacles within the chair's half-width plus this count for the nearest distance ahead."""
    margin_min_m: float = 0.05
    margin_max_m: float = 0.30
    margin_fraction: float = 0.4
    """Allowed MRDD/MRDG = fraction x half the free width, clipped to [5, 30] cm (§C.4.6: 5-10 cm narrow)."""
    omega_gain_rad_s_per_m: float = 2.0
    omega_max_rad_s: float = 0.5
    carry_tau_s: float = 2.0
    """CurbTracker: a carried edge relaxes to the §B.4 default with this time constant."""
    width_hold_s: float = 10.0
    """CurbTracker: the last measured sidewalk width is used this long after it was seen."""
    frontal_window_m: float = 0.35
    """FrontalDropDetector: a fall of the fitted ground by more than ``drop_threshold_m`` within this much
    travel of the scan line is a step (a curb ahead), not a slope: a 1:12 curb-cut ramp lowers it by
    only 0.029 m over 0.35 m (slopes steeper than ~1:9 are flagged)."""

    def __post_init__(self) -> None:
        if min(self.drop_threshold_m, self.rise_threshold_m, self.ground_tolerance_m) <= 0.0:
            raise ValueError("thresholds must be > 0")
        if self.ground_tolerance_m >= min(self.drop_threshold_m, self.rise_threshold_m):
            raise ValueError("ground_tolerance_m must be below the obstacle thresholds")
        if not 0.0 <= self.roi_deg[0] < 90.0 < self.roi_deg[1] <= 180.0:
            raise ValueError(f"roi_deg {self.roi_deg} must straddle 90°")
        if self.carry_tau_s <= 0.0 or self.width_hold_s < 0.0 or self.fit_min_points < 2:
            raise ValueError("need carry_tau_s > 0, width_hold_s >= 0, fit_min_points >= 2")
        if not self.frontal_window_m > 0.0:
            raise ValueError("need frontal_window_m > 0")
        if self.fit_stride < 1 or self.fit_refine_pairs < 0:
            raise ValueError("need fit_stride >= 1 and fit_refine_pairs >= 0")
        if not self.sunk_threshold_m > 0.0:
            raise ValueError("need sunk_threshold_m > 0")
        if self.step_window < 2:
            raise ValueError("need step_window >= 2")
        if not 0.0 <= self.max_unknown_roi_fraction <= 1.0:
            raise ValueError(f"max_unknown_roi_fraction {self.max_unknown_roi_fraction} must be in [0, 1]")
