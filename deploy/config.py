"""``ChairConfig``: everything ``wheelnav deploy`` needs, from one ``chair.yaml`` (unknown keys rejected).

Each part is its module's own frozen dataclass: the drivers' ``GpsConf`` / ``SickConf`` /
``RoboteqConf``, ``ControllerConf`` of the classical stack, ``LimiterConf``, ``SafetyConf``; this
module adds the route and start pose, the controller choice and the log settings. A relative GPX path
is resolved against the directory of the YAML file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from classic.config import load_yaml
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from deploy.drivers.gps import GpsConf
from deploy.drivers.roboteq import RoboteqConf
from deploy.drivers.sick import SickConf
from deploy.limiter import LimiterConf, braking_distance_m, continuous_braking_distance_m
from deploy.safety import SafetyConf


@dataclass(frozen=True)
class DevicesConf:
    """The three serial devices (ports, bauds, calibration: see each driver)."""

    gps: GpsConf = field(default_factory=GpsConf)
    laser: SickConf = field(default_factory=SickConf)
    drive: RoboteqConf = field(default_factory=RoboteqConf)


@dataclass(frozen=True)
class StartConf:
    """Where the chair stands at start-up (§2.18.2: the bias is taken from the first fix there).

    Either ``lat_deg``/``lon_deg`` or ``x_m``/``y_m`` (ENU metres about the route's first point);
    neither: the first point of the controller's path. ``theta_rad`` (CCW from east) or
    ``bearing_deg`` (clockwise from north); neither: along the path's first segment.
    ``from_gps: true`` (§B.3 step 2, nothing else given): no start pose; the controller places the chair
    from the first fix taken at rest, headed along the route's nearest segment (no bias anchor).
    """

    x_m: float | None = None
    y_m: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    theta_rad: float | None = None
    bearing_deg: float | None = None
    from_gps: bool = False

    def __post_init__(self) -> None:
        given = (self.x_m, self.lat_deg, self.theta_rad, self.bearing_deg)
        if self.from_gps and any(v is not None for v in given):
            raise ConfigError("start: from_gps takes the pose from the first fix; give no position or heading")
        if (self.x_m is None) != (self.y_m is None) or (self.lat_deg is None) != (self.lon_deg is None):
            raise ConfigError("start: give x_m with y_m, lat_deg with lon_deg")
        if self.x_m is not None and self.lat_deg is not None:
            raise ConfigError("start: give either x_m/y_m or lat_deg/lon_deg, not both")
        if self.theta_rad is not None and self.bearing_deg is not None:
            raise ConfigError("start: give either theta_rad or bearing_deg, not both")


@dataclass(frozen=True)
class RouteConf:
    gpx: str = ""
    """GPX file of the route (relative paths: from the YAML file's directory)."""
    kind: Literal["auto", "route", "track", "waypoints"] = "auto"
    start: StartConf = field(default_factory=StartConf)


@dataclass(frozen=True)
class ControllerChoice:
    """Which controller drives (deploy.runtime.CONTROLLERS) and its configuration."""

    name: str = "classical"
    policy: str | None = None
    """Model file of a learned policy (default: the shipped ONNX export)."""
    policy_sha256: str | None = None
    """SHA-256 the model file must have; required for any model that is not ONNX (deploy.model_check)."""
    classical: ControllerConf = field(default_factory=ControllerConf)
    """The classical stack's conf (also the base of the blend / residual policies)."""
    params: dict[str, Any] = field(default_factory=dict)
    """Free-form settings of other controllers (each validates its own; unknown keys rejected there)."""


@dataclass(frozen=True)
class LogConf:
    directory: str = "logs"
    """Where ``deploy`` writes ``wheelnav-YYYYmmdd-HHMMSS.mcap`` (relative: from the working directory)."""
    flush_s: float = 0.5
    """Close the chunk and write it out at least this often: a crash loses at most this much (< 1 s)."""
    chunk_size: int = 262144
    """MCAP chunk size in bytes (a chunk is also closed when it grows past this)."""
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    fsync: bool = True
    """fsync after each flush so a power cut, not only a crash, loses at most ``flush_s``."""
    laser: bool = True
    """Record the scans in the frames (needed for replay; ~3 kB per frame before compression)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.flush_s) and 0.0 < self.flush_s <= 1.0):
            raise ConfigError(f"log.flush_s must be in (0, 1] s, got {self.flush_s!r}")
        if self.chunk_size < 1024:
            raise ConfigError(f"log.chunk_size must be >= 1024 bytes, got {self.chunk_size}")


@dataclass(frozen=True)
class ChairConfig:
    """The whole deployment: devices, route, controller, limiter, safety, log, loop period."""

    devices: DevicesConf = field(default_factory=DevicesConf)
    route: RouteConf = field(default_factory=RouteConf)
    controller: ControllerChoice = field(default_factory=ControllerChoice)
    limiter: LimiterConf = field(default_factory=LimiterConf)
    safety: SafetyConf = field(default_factory=SafetyConf)
    log: LogConf = field(default_factory=LogConf)
    period_s: float = 0.1
    """Control period: the thesis' 10 Hz."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ConfigError(f"period_s must be > 0, got {self.period_s!r}")
        if not math.isclose(self.limiter.dt_s, self.period_s):
            raise ConfigError(f"limiter.dt_s ({self.limiter.dt_s}) must equal period_s ({self.period_s})")
        d = release_stop_distance_m(self.limiter)
        if d > self.safety.release_stop_distance_m:
            raise ConfigError(
                f"the limiter needs {d:.2f} m to stop from v_max {self.limiter.v_max_m_s} m/s (one tick of "
                f"latency included) > safety.release_stop_distance_m {self.safety.release_stop_distance_m} m:"
                " raise a_max/jerk_max or lower v_max"
            )

    @property
    def mode(self) -> str:
        """The control mode (the classical conf's; other controllers may have their own)."""
        return (
            str(self.controller.params.get("mode", self.controller.classical.mode))
            if self.controller.name != "classical"
            else self.controller.classical.mode
        )


def release_stop_distance_m(limiter: LimiterConf) -> float:
    """Worst stopping distance (m) from ``v_max`` when the stick is released: one tick of detection
    latency, then the larger of the limiter's discrete profile and the continuous jerk-limited one (the
    motor controller tracks the commands continuously)."""
    v = limiter.v_max_m_s
    discrete, _ = braking_distance_m(limiter, v, latency_ticks=1)
    continuous = continuous_braking_distance_m(v, limiter.a_max_m_s2, limiter.jerk_max_m_s3)
    return max(discrete, continuous + v * limiter.dt_s)


def load_chair_config(path: str | Path, **overrides: Any) -> ChairConfig:
    """Load ``chair.yaml``; the GPX path is resolved against the file's directory."""
    path = Path(path)
    config = load_yaml(ChairConfig, path)
    gpx = config.route.gpx
    if not gpx:
        raise ConfigError(f"{path.name}: route.gpx is required")
    if not Path(gpx).is_absolute():
        gpx = str((path.parent / gpx).resolve())
    config = dataclasses.replace(config, route=dataclasses.replace(config.route, gpx=gpx))
    if overrides:
        config = dataclasses.replace(config, controller=dataclasses.replace(config.controller, **overrides))
    return config


__all__ = [
    "ChairConfig",
    "ControllerChoice",
    "DevicesConf",
    "LogConf",
    "RouteConf",
    "StartConf",
    "load_chair_config",
    "release_stop_distance_m",
]
