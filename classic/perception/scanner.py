"""The tilted laser's mount on the chair and the geometry of its beams (App. C.2.3-C.2.6).

Pure numpy; shared by curb detection (:mod:`classic.perception.curbs`) and the simulated laser
(``wheelenv.sensors.laser.LaserConf.scanner_geometry``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ScannerGeometry:
    """Mount of the tilted laser on the chair (SI units); defaults are §C.2.6's (h = 0.45 m, sin α = 0.25)."""

    height_m: float = 0.45
    """Mount height above the ground the chair stands on (h = R sin α = 1.80 m x 0.25)."""
    tilt_rad: float = math.asin(0.25)
    """Downward pitch α of the scan plane (14.48°): a 10 cm drop lengthens the 90° ray by 0.40 m."""
    forward_m: float = 0.45
    """Mount position ahead of the chair's axle centre (body x)."""
    first_angle_rad: float = 0.0
    resolution_rad: float = math.radians(1.0)
    num_beams: int = 181
    max_range_m: float = 8.0
    half_width_m: float = 0.35
    """Half of the chair's overall width (0.70 m seat box), for the margins MRDD / MRDG."""

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_rad < math.pi / 2:
            raise ValueError(f"tilt_rad {self.tilt_rad} must be in (0, pi/2)")
        if self.height_m <= 0.0 or self.max_range_m <= 0.0 or self.half_width_m < 0.0:
            raise ValueError("need height_m > 0, max_range_m > 0, half_width_m >= 0")
        if self.num_beams < 2 or self.resolution_rad <= 0.0:
            raise ValueError("need num_beams >= 2 and resolution_rad > 0")

    @property
    def angles_rad(self) -> np.ndarray:
        """SICK beam angles (rad): 0 = right, pi/2 = ahead, pi = left."""
        return self.first_angle_rad + self.resolution_rad * np.arange(self.num_beams)

    @property
    def reference_range_m(self) -> float:
        """§C.2.6's reference ray R: the 90° range on flat ground, h / sin α."""
        return self.height_m / math.sin(self.tilt_rad)

    def directions_body(self, angles_rad) -> np.ndarray:
        """Unit beam directions in the body frame (x forward, y left, z up), shape (N, 3)."""
        beta = np.asarray(angles_rad, dtype=float) - math.pi / 2
        ca, sa = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        return np.stack([np.cos(beta) * ca, np.sin(beta), -np.cos(beta) * sa], axis=-1)

    def expected_range_flat(self, angles_rad, drop_m: float = 0.0) -> np.ndarray:
        """Range (m) to a plane ``drop_m`` below the chair's ground: (h + Δz) / (sin α sin φ); inf if none."""
        down = np.sin(np.asarray(angles_rad, dtype=float)) * math.sin(self.tilt_rad)
        depth = self.height_m + drop_m
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where((down > 1e-12) & (depth > 0.0), depth / down, np.inf)

    def range_jump_for_drop(self, angles_rad, drop_m: float) -> np.ndarray:
        """§C.2.3: the range jump ΔR (m) a level change of ``drop_m`` (> 0 down) causes at each beam."""
        return drop_m / (np.sin(np.asarray(angles_rad, dtype=float)) * math.sin(self.tilt_rad))

    def points_body(self, angles_rad, ranges_m) -> np.ndarray:
        """3D points (N, 3) of ranges: x forward of the axle, y left, z up from the chair's ground."""
        d = self.directions_body(angles_rad) * np.asarray(ranges_m, dtype=float)[..., None]
        return d + np.array([self.forward_m, 0.0, self.height_m])

    def ground_lateral_m(self, angles_rad) -> np.ndarray:
        """Lateral position y (m) where each beam meets flat ground: h tan β / sin α."""
        beta = np.asarray(angles_rad, dtype=float) - math.pi / 2
        return self.reference_range_m * np.tan(beta)

    def line_attitude(self, cos_psi, sin_psi, dist_m):
        """Chair (pitch, roll) relative to the ground (rad, REP-103: + nose down, + left side down) and the
        mount's height H (m) above it, implied by ground line(s) ``u cos ψ + v sin ψ = D`` in the scan
        plane (given as cos ψ, sin ψ, D) for a chair pivoting about its axle on the ground. Arrays allowed.

        The line fixes the ground plane up to a rotation about it; the mount height closes it:
        H = h cos(pitch) cos(roll) - forward sin(pitch), four fixed-point iterations from H = h.
        """
        ca, sa = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        h, f = self.height_m, self.forward_m
        H = np.full(np.shape(dist_m), h)
        for _ in range(4):
            k = np.clip(H / dist_m, -1.0, 1.0)
            b = np.sqrt(1.0 - k * k)
            cu, sv = -k * cos_psi, -k * sin_psi  # the ground normal in (scan-plane u, v, normal) axes
            nx = cu * ca + b * sa  # ... rotated into the body frame
            nz = b * ca - cu * sa
            # cos / sin of pitch = -atan2(nx, nz) and of roll = atan2(sv, nz), without the trigonometry
            rp, rr = np.hypot(nx, nz), np.hypot(sv, nz)
            H = h * (nz / rp) * (nz / rr) + f * (nx / rp)
        return -np.arctan2(nx, nz), np.arctan2(sv, nz), H

    def line_attitude_float(self, psi_rad: float, dist_m: float) -> tuple[float, float, float]:
        """:meth:`line_attitude` of one line (ψ, D), in plain floats (cheap for a single line)."""
        ca, sa = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        h, f = self.height_m, self.forward_m
        cpsi, spsi = math.cos(psi_rad), math.sin(psi_rad)
        H = h
        nx = nz = sv = 0.0
        for _ in range(4):
            k = min(max(H / dist_m, -1.0), 1.0)
            b = math.sqrt(1.0 - k * k)
            cu, sv = -k * cpsi, -k * spsi
            nx = cu * ca + b * sa
            nz = b * ca - cu * sa
            rp, rr = math.hypot(nx, nz), math.hypot(sv, nz)
            H = h * (nz / rp) * (nz / rr) + f * (nx / rp)
        return -math.atan2(nx, nz), math.atan2(sv, nz), H
