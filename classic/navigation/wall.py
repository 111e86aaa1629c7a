"""Wall alignment (§C.4.7, Fig C.9): keep a set distance from a wall, never cross the red line.

§C.4.7: "keep a fixed distance, with a margin that gives the robot more flexibility when it comes near
the wall"; the red line is "the line beyond which no motion is allowed", the danger zone lies between
it and the wall. Interpretation (the thesis gives no formula or values):

* the wall is a straight line fitted to the laser points on the wall side (:func:`fit_wall`: RANSAC
  then total least squares, in the chair's body frame, x forward, y left);
* the set distance ``target_distance_m`` is held within a dead band of ± ``margin_m`` (inside the band
  the chair is only kept parallel to the wall: no steering back and forth), beyond the band the chair
  heads back at an angle ∝ the excess, at most ``max_approach_rad``;
* the red line ``red_line_m`` is a hard floor on the distance: the linear speed is capped so that the
  distance the chair still drifts toward the wall while it turns parallel (bounded from its current
  approach angle, the saturated-then-proportional turn and a reaction lag) fits in the room left
  above the red line; at the red line v = 0 and the chair only turns away, in place.

Distances are from the chair's reference point (the body-frame origin) to the wall line, metres.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from classic.errors import ConfigError, WheelnavError
from classic.types import Command

log = logging.getLogger(__name__)


class WallError(WheelnavError):
    """The laser points do not define a wall (too few, degenerate, non-finite)."""


@dataclass(frozen=True)
class WallConf:
    """Wall alignment settings (m, rad, s)."""

    target_distance_m: float = 1.0
    """Set distance from the chair's reference point to the wall."""
    margin_m: float = 0.15
    """Dead band about the set distance (§C.4.7's margin: flexibility near the wall)."""
    red_line_m: float = 0.55
    """Never closer than this (Fig C.9's red line): half the chair's width (0.35 m) plus 0.2 m."""
    speed_m_s: float = 0.8
    """Nominal forward speed when the caller gives none."""
    lateral_gain_1_s: float = 0.5
    """Wanted rate of distance change per metre outside the dead band."""
    heading_gain_1_s: float = 1.5
    max_approach_rad: float = 0.5
    """Largest angle to the wall the law asks for when correcting the distance."""
    max_omega_rad_s: float = 0.6
    reaction_s: float = 0.4
    """Lag before the chair's turn takes effect (control period + angular acceleration)."""
    min_speed_m_s: float = 0.1
    """Speed used to turn a distance error into an angle when the chair is (nearly) stopped."""
    fit_inlier_m: float = 0.05
    """RANSAC inlier distance to the line."""
    fit_iterations: int = 60
    fit_min_points: int = 5
    fit_seed: int = 0
    """Seed of the RANSAC generator when the caller passes none."""

    def __post_init__(self) -> None:
        for name in (
            "target_distance_m",
            "red_line_m",
            "speed_m_s",
            "lateral_gain_1_s",
            "heading_gain_1_s",
            "max_approach_rad",
            "max_omega_rad_s",
            "min_speed_m_s",
            "fit_inlier_m",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"WallConf.{name} must be a positive number, got {value!r}")
        if not (self.margin_m >= 0.0 and self.reaction_s >= 0.0):
            raise ConfigError("WallConf.margin_m and reaction_s must be >= 0")
        if self.target_distance_m - self.margin_m <= self.red_line_m:
            raise ConfigError("WallConf: target_distance_m - margin_m must stay above red_line_m")
        if not self.max_approach_rad < math.pi / 2:
            raise ConfigError("WallConf.max_approach_rad must be below pi/2")
        if self.fit_iterations < 1 or self.fit_min_points < 2:
            raise ConfigError("WallConf.fit_iterations must be >= 1 and fit_min_points >= 2")


@dataclass(frozen=True)
class WallFit:
    """A wall line in the body frame: ``normal · p = distance_m`` with ``normal`` pointing to the wall."""

    distance_m: float
    """Perpendicular distance from the chair's reference point to the wall."""
    angle_rad: float
    """Direction of the wall in the body frame, CCW from the chair's x axis, in [-pi/2, pi/2)."""
    side: Literal["left", "right"]
    normal: np.ndarray
    inliers: np.ndarray
    """Boolean mask over the input points."""
    rms_m: float
    """RMS distance of the inliers to the line."""

    @property
    def closing_rad(self) -> float:
        """Angle at which the chair heads toward the wall (+) or away from it (−), rad."""
        return -self.angle_rad if self.side == "left" else self.angle_rad


def _tls(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Total least squares line through points: unit normal n and offset c with n·p = c."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    n = vt[-1]
    return n, float(n @ centre)


def fit_wall(points_xy_body, conf: WallConf | None = None, rng: np.random.Generator | None = None) -> WallFit:
    """The wall line through laser points (K, 2) in the body frame (m): RANSAC, then TLS on the inliers.

    ``rng`` draws the RANSAC pairs (default: a generator seeded with ``conf.fit_seed``, so the same
    points give the same fit). Raises :class:`WallError` for too few or degenerate points.
    """
    conf = conf or WallConf()
    pts = np.asarray(points_xy_body, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise WallError(f"wall points must be an array (K, 2), got shape {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < conf.fit_min_points:
        raise WallError(f"{len(pts)} finite wall point(s): need at least {conf.fit_min_points}")
    rng = rng if rng is not None else np.random.default_rng(conf.fit_seed)
    best = np.zeros(len(pts), dtype=bool)
    for _ in range(conf.fit_iterations):
        i, j = rng.choice(len(pts), size=2, replace=False)
        d = pts[j] - pts[i]
        length = math.hypot(d[0], d[1])
        if length < 1e-6:
            continue
        n = np.array([-d[1], d[0]]) / length
        inl = np.abs(pts @ n - n @ pts[i]) <= conf.fit_inlier_m
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < conf.fit_min_points:
        raise WallError(f"no line through {conf.fit_min_points} of the {len(pts)} wall points")
    n, c = _tls(pts[best])
    inl = np.abs(pts @ n - c) <= conf.fit_inlier_m  # one refinement pass
    if inl.sum() >= conf.fit_min_points:
        best = inl
        n, c = _tls(pts[best])
    if c < 0.0:
        n, c = -n, -c
    if c < 1e-6:
        raise WallError("the wall line passes through the chair's reference point")
    direction = np.array([n[1], -n[0]])
    angle = (math.atan2(direction[1], direction[0]) + math.pi / 2) % math.pi - math.pi / 2
    rms = float(np.sqrt(np.mean((pts[best] @ n - c) ** 2)))
    return WallFit(c, angle, "left" if n[1] > 0 else "right", n, _mask(np.asarray(points_xy_body), best), rms)


def _mask(raw: np.ndarray, best_finite: np.ndarray) -> np.ndarray:
    finite = np.all(np.isfinite(raw.astype(float)), axis=1)
    out = np.zeros(len(raw), dtype=bool)
    out[np.nonzero(finite)[0]] = best_finite
    return out


def drift_to_parallel_m(v_m_s: float, closing_rad: float, conf: WallConf) -> float:
    """Upper bound of the distance lost toward the wall while turning parallel from ``closing_rad``.

    The heading law turns at ω = min(ω_max, k·β): saturated from β down to β₁ = ω_max/k, then
    exponential. With sin β <= β, the drift ∫ v sin β dt is at most
    v·((β² − β₁²)/(2 ω_max) + β₁/k) (or v·β/k when β <= β₁), plus v·sin β over the reaction lag.
    """
    beta = max(closing_rad, 0.0)
    if beta == 0.0:
        return 0.0
    k, w_max = conf.heading_gain_1_s, conf.max_omega_rad_s
    b1 = w_max / k
    turn = beta / k if beta <= b1 else (beta**2 - b1**2) / (2.0 * w_max) + b1 / k
    return v_m_s * (turn + conf.reaction_s * math.sin(beta))


def wall_command(fit: WallFit, conf: WallConf | None = None, v_nominal_m_s: float | None = None) -> Command:
    """The (v, ω) that holds the set distance to the fitted wall; Command source "wall"."""
    conf = conf or WallConf()
    v_nom = conf.speed_m_s if v_nominal_m_s is None else float(v_nominal_m_s)
    if not (math.isfinite(v_nom) and v_nom >= 0.0):
        raise WallError(f"nominal speed must be a finite value >= 0, got {v_nominal_m_s!r}")
    d = fit.distance_m
    sigma = 1.0 if fit.side == "left" else -1.0  # turning left (ω > 0) closes on a left wall
    excess = d - conf.target_distance_m
    excess = 0.0 if abs(excess) <= conf.margin_m else excess - math.copysign(conf.margin_m, excess)
    # wanted closing speed −k·excess -> wanted closing angle, saturated
    v_for_angle = max(v_nom, conf.min_speed_m_s)
    s = max(-1.0, min(1.0, conf.lateral_gain_1_s * excess / v_for_angle))
    closing_des = max(-conf.max_approach_rad, min(conf.max_approach_rad, math.asin(s)))
    if d <= conf.red_line_m:
        closing_des = -conf.max_approach_rad  # at the red line: turn away, hard
    closing = fit.closing_rad
    omega = -sigma * conf.heading_gain_1_s * (closing - closing_des)  # d(closing)/dt = σ·ω
    omega = max(-conf.max_omega_rad_s, min(conf.max_omega_rad_s, omega))
    # red line: the drift while turning parallel must fit in the room above it
    room = d - conf.red_line_m
    drift_per_v = drift_to_parallel_m(1.0, closing, conf)
    v = v_nom
    if closing > 0.0:
        v = 0.0 if room <= 0.0 else min(v, room / drift_per_v)
    log.debug("wall %s d=%.2f closing=%.3f -> v=%.2f w=%.3f", fit.side, d, closing, v, omega)
    return Command(v, omega, "wall")
