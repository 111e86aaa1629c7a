"""ArbiterConf: Joymanuel's settings (§B.4-B.5, §C.3-C.4.6; SI units), shared by the arbiter and the swept guard."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from classic.errors import ConfigError

Mode = Literal["manual", "semi_autonomous", "autonomous"]
MODES: tuple[str, ...] = ("manual", "semi_autonomous", "autonomous")


@dataclass(frozen=True)
class ArbiterConf:
    """Joymanuel settings (SI units)."""

    deadband: float = 0.05
    """Stick deflection at or below which the user has let go."""
    v_full_m_s: float = 1.0
    """Speed that full forward stick means (the scale of the simulated users, wheelenv/users)."""
    omega_full_rad_s: float = 1.0
    """Yaw rate that full sideways stick means."""
    v_max_m_s: float = 1.0
    """Hard cap of the forward speed of every command."""
    v_reverse_max_m_s: float = 0.3
    """Hard cap of the reverse speed (the tilted laser looks ahead only)."""
    omega_max_rad_s: float = 1.0
    """Hard cap of |ω| of every command."""
    front_overhang_m: float = 0.85
    """How far the chair extends ahead of its axle (the URDF footprint, as PlanConf.chair_length_front_m)."""
    stop_clearance_m: float = 0.15
    """Gap kept between the chair's front and an obstacle when it has stopped."""
    decel_m_s2: float = 0.8
    """Deceleration the speed regulation plans with (below the chair's 1.0 m/s² ramp)."""
    latency_s: float = 0.2
    """Reaction time counted before braking (one 10 Hz period plus the scan's age)."""
    stop_distance_m: float | None = None
    """Obstacle distance from the axle at which the chair must be stopped; None: front_overhang_m +
    stop_clearance_m (1.0 m)."""
    near_distance_m: float | None = None
    """Obstacles closer than this are "near" (§C.4.4); None: the larger of the laser's ground contact
    distance ahead (ScannerGeometry: forward_m + R cos α = 2.19 m) plus 0.25 m (so a drop seen on the
    scan line counts) and the stopping distance from ``v_max_m_s``."""
    near_detour_m: float | None = None
    """Raised obstacles that are not edges (PlanAlgo's) closer than this are near (drops keep
    ``near_distance_m``); None: the
    stopping distance from ``v_max_m_s`` (1.0 + 0.2 + 0.625 = 1.83 m), below the scan's 2.19 m ground
    contact line, so that the planned detour (§C.4.3) has the distance between them to take the obstacle
    out of the corridor."""
    corridor_margin_m: float = 0.10
    """An obstacle is in the chair's path if it lies within its half-width plus this, laterally."""
    reflex_omega_rad_s: float = 0.5
    """Yaw rate of the reactive turn away from a near obstacle (§C.4.4)."""
    near_speed_m_s: float = 0.4
    """Speed cap while a near obstacle is in the corridor (on top of the stopping-distance cap)."""
    curb_speed_m_s: float = 0.5
    """Speed cap while a curb margin is violated (§C.4.6 keeps v fixed: set it to v_max_m_s)."""
    # the swept-footprint guard (project addition, see swept_guard); defaults from wheelenv's URDF
    swept_guard: bool = True
    """Check every moving command's swept footprint against the hazards (False: the thesis' reflexes only)."""
    rear_overhang_m: float = 0.25
    """How far the chair extends behind its axle (URDF chassis box: x from -0.25 to 0.85)."""
    front_half_width_m: float = 0.22
    """Half-width of the chassis' front part, the ``front_overhang_m`` box (URDF chassis box 0.44 m)."""
    half_width_m: float = 0.35
    """Half-width of the wide part: seat / armrests 0.70 m, drive wheels to 0.315 m, castors to 0.30 m."""
    wide_front_m: float = 0.68
    """How far ahead of the axle the full half-width reaches (the castors: 0.60 + 0.08 m radius). Drops
    are checked against this wide box only (the wheels and castors fall, the chassis front overhangs)."""
    sweep_clearance_m: float = 0.05
    """Gap the swept footprint keeps from every hazard point."""
    sweep_min_s: float = 0.5
    """Shortest horizon of the sweep (s): at least the angle a turn in place sweeps in this time."""
    sweep_step_m: float = 0.05
    """Largest motion of a footprint point between two checked poses, and the spacing of the points
    sampled along an obstacle's lateral extent (m)."""
    sweep_max_poses: int = 64
    """Cap on the poses checked per candidate command."""
    round_depth_m: float = 0.0
    """A positive non-edge obstacle (a bin, a tree) is only known by its lateral extent and the x of its
    point nearest the chair's axis; > 0: the guard takes it as the near half of an ellipse across that
    extent, at most this deep toward the chair (a bin of radius 0.3 m reaches 0.2 m nearer than its
    reported x). Default 0 (a flat face at x): 0.3 did not prevent the city seed 27/35 bin contacts (the
    bin is also 5-10 cm nearer than the scan reads) and held seed 0 at a wall until the time limit."""

    def __post_init__(self) -> None:
        positive = (
            "v_full_m_s",
            "omega_full_rad_s",
            "v_max_m_s",
            "omega_max_rad_s",
            "decel_m_s2",
            "reflex_omega_rad_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"ArbiterConf.{name} must be a positive number, got {value!r}")
        non_negative = (
            "deadband",
            "v_reverse_max_m_s",
            "front_overhang_m",
            "stop_clearance_m",
            "latency_s",
            "corridor_margin_m",
            "near_speed_m_s",
            "curb_speed_m_s",
            "rear_overhang_m",
            "front_half_width_m",
            "half_width_m",
            "wide_front_m",
            "sweep_clearance_m",
            "sweep_min_s",
            "round_depth_m",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"ArbiterConf.{name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.sweep_step_m) and self.sweep_step_m > 0.0):
            raise ConfigError(f"ArbiterConf.sweep_step_m must be > 0, got {self.sweep_step_m!r}")
        poses = self.sweep_max_poses
        if isinstance(poses, bool) or not isinstance(poses, int) or poses < 2:
            raise ConfigError(f"ArbiterConf.sweep_max_poses must be an integer >= 2, got {poses!r}")
        if self.deadband >= 1.0:
            raise ConfigError(f"ArbiterConf.deadband must be below 1, got {self.deadband}")
        for name in ("stop_distance_m", "near_distance_m", "near_detour_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"ArbiterConf.{name} must be None or > 0, got {value!r}")
