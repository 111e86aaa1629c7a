"""Configuration of ``wheelenv/Sidewalk-v0``: :class:`EnvConf` and the per-episode reset options.

``SidewalkEnv(conf=EnvConf(...))`` fixes the env at construction; ``reset(options=...)`` may override
the chair (mass, torque, frictions; not its command limits) and the GPS preset for one episode
(:func:`apply_reset_options`). SI units throughout.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from classic.config import from_mapping, to_mapping
from classic.errors import ConfigError
from wheelenv.chair import ChairConf
from wheelenv.kidnap import KidnapConf
from wheelenv.last_line import LastLineConf
from wheelenv.render import RenderConf
from wheelenv.reward import RewardConf
from wheelenv.sensors.gps import gps_preset
from wheelenv.sensors.laser import LaserConf
from wheelenv.sensors.odometry import OdometryConf
from wheelenv.world.physics import PhysicsConf

RESET_OPTIONS = ("chair", "gps_preset", "kidnap")
"""Keys of ``SidewalkEnv.reset(options=...)`` (class docstring, Arguments)."""
CHAIR_LIMITS = (
    "max_speed_m_s",
    "max_reverse_m_s",
    "max_accel_m_s2",
    "max_decel_m_s2",
    "max_omega_rad_s",
    "max_alpha_rad_s2",
    "control_dt_s",
)
"""ChairConf fields a reset option may not change: wrappers and policies read them at construction."""


@dataclass(frozen=True)
class EnvConf:
    """Everything of the env that is not the scenario or the user (SI units)."""

    physics: PhysicsConf = field(default_factory=PhysicsConf)
    chair: ChairConf = field(default_factory=ChairConf)
    laser: LaserConf = field(default_factory=LaserConf)
    odometry: OdometryConf = field(default_factory=OdometryConf)
    reward: RewardConf = field(default_factory=RewardConf)
    render: RenderConf = field(default_factory=RenderConf)
    obs_mode: Literal["dict", "flat"] = "dict"
    stick_v_full_m_s: float = 1.0
    """What full forward stick means to the manual controller (users module default)."""
    stick_omega_full_rad_s: float = 1.0
    start_lateral_m: float = 0.0
    """Start offset drawn uniformly in ±this (m), across the path."""
    start_heading_rad: float = 0.0
    """Start heading error drawn uniformly in ±this (rad)."""
    gps_preset: str | None = None
    """Override the scenario's GPS preset."""
    time_limit_s: float | None = None
    """Override the scenario's time limit."""
    fall_drop_m: float = 0.04
    max_tilt_rad: float = 0.35
    last_line: LastLineConf = field(default_factory=LastLineConf)
    """deploy's safety supervisor and final limiter between the controller and the motors (wheelenv.last_line)."""

    def __post_init__(self) -> None:
        if abs(self.chair.control_dt_s - self.physics.control_dt_s) > 1e-9:
            raise ConfigError(
                f"EnvConf: chair.control_dt_s {self.chair.control_dt_s} s differs from the "
                f"physics control period {self.physics.control_dt_s} s"
            )
        if self.obs_mode not in ("dict", "flat"):
            raise ConfigError(f"EnvConf.obs_mode must be dict or flat, got {self.obs_mode!r}")
        if not (self.stick_v_full_m_s > 0.0 and self.stick_omega_full_rad_s > 0.0):
            raise ConfigError("EnvConf stick full scales must be > 0")
        if self.start_lateral_m < 0.0 or self.start_heading_rad < 0.0:
            raise ConfigError("EnvConf start perturbations must be >= 0")
        self.last_line.check_period(self.physics.control_dt_s)


def apply_reset_options(conf: EnvConf, options: dict[str, Any] | None) -> EnvConf:
    """``conf`` with the reset ``options`` (``SidewalkEnv`` docstring, Arguments) applied.

    Raises ConfigError on an unknown key or a bad value, before anything is reset.
    """
    if options is None:
        return conf
    if not isinstance(options, dict):
        raise ConfigError(f"reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown reset option(s) {unknown}; valid: {', '.join(RESET_OPTIONS)}")
    c = conf
    chair = options.get("chair", c.chair)
    if isinstance(chair, dict):  # a mapping overrides fields of conf.chair
        chair = from_mapping(ChairConf, {**to_mapping(c.chair), **chair}, where="reset option chair")
    if not isinstance(chair, ChairConf):
        raise ConfigError(f"reset option chair must be a ChairConf or a mapping, got {chair!r}")
    changed = [n for n in CHAIR_LIMITS if getattr(chair, n) != getattr(c.chair, n)]
    if changed:
        raise ConfigError(
            f"reset option chair may not change the command limits {changed} (set them in "
            "EnvConf.chair at construction)"
        )
    gps = options.get("gps_preset", c.gps_preset)
    if gps is not None:
        if not isinstance(gps, str):
            raise ConfigError(f"reset option gps_preset must be a preset name, got {gps!r}")
        gps_preset(gps)
    return dataclasses.replace(c, chair=chair, gps_preset=gps)


def kidnap_option(options: dict[str, Any] | None, default: KidnapConf | None) -> KidnapConf | None:
    """The episode's kidnapping: the ``kidnap`` reset option (a KidnapConf, a mapping of it, or None for
    none) when given, else the scenario's ``default``."""
    if not options or "kidnap" not in options:
        return default
    value = options["kidnap"]
    if value is None or isinstance(value, KidnapConf):
        return value
    return from_mapping(KidnapConf, value, where="reset option kidnap")
