"""The data that crosses module boundaries: sensor samples, the 10 Hz Frame, the Command.

Conventions (docs/architecture.md): SI units; world frame ENU (x east, y north) or the chair's
start frame; body frame x forward, y left; angles in radians, counter-clockwise positive (REP-103).
Every sample carries its own timestamp ``t_s`` in seconds (simulation or monotonic clock).
Bearings in degrees clockwise from north appear only at the geodesy boundary (``course_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class GpsFix:
    """One GPS epoch, merged from the NMEA sentences that share a UTC time (§2.8).

    ``lat_deg``/``lon_deg`` are ``None`` when the receiver has no fix: never 0.0 for "unknown".
    Optional fields are ``None`` when no sentence of the epoch carried them.
    """

    t_s: float
    """Receive time in seconds (loop clock), not UTC."""
    utc_s: float | None = None
    """UTC seconds since midnight of the epoch (from GGA/RMC/GLL)."""
    date: str | None = None
    """UTC date as ISO ``YYYY-MM-DD`` (from RMC/ZDA), if known."""
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None
    """Altitude above mean sea level (GGA)."""
    geoid_sep_m: float | None = None
    quality: int = 0
    """GGA fix quality: 0 invalid, 1 GPS, 2 DGPS/WAAS, 4 RTK fixed, 5 RTK float, 6 dead reckoning."""
    fix_mode: int | None = None
    """GSA fix type: 1 none, 2 2D, 3 3D."""
    num_sats: int | None = None
    hdop: float | None = None
    pdop: float | None = None
    vdop: float | None = None
    speed_m_s: float | None = None
    course_deg: float | None = None
    """Course over ground, degrees clockwise from true north, [0, 360)."""
    hpe_m: float | None = None
    """Garmin PGRME estimated horizontal position error."""
    vpe_m: float | None = None
    epe_m: float | None = None
    """Garmin PGRME overall estimated position error."""

    @property
    def has_fix(self) -> bool:
        """True when the epoch carries a usable horizontal position."""
        return self.lat_deg is not None and self.lon_deg is not None and self.quality != 0


@dataclass(frozen=True)
class Odometry:
    """Wheel-encoder odometry over one control period (§3.3.1).

    ``v_m_s`` and ``omega_rad_s`` are the measured linear and angular speeds of the chair derived
    from the encoder ticks; the raw cumulative tick counts are kept for logging and replay.
    """

    t_s: float
    v_m_s: float
    omega_rad_s: float
    dt_s: float
    """Length of the period the speeds were measured over."""
    left_ticks: int = 0
    right_ticks: int = 0


@dataclass(frozen=True)
class LaserScan:
    """One sweep of the tilted 2D laser (App. C): SICK convention, beam 0 at the right, 90° ahead.

    ``angles_rad[i]`` is measured counter-clockwise from the chair's right (-y) axis, so 0 is right,
    pi/2 straight ahead and pi left. ``ranges_m[i]`` is ``max_range_m`` (or more, +inf) for no return:
    nothing within range along the beam, which the curb detector reads as the thesis does (a deep drop
    where ground was expected). ``ranges_m[i]`` is NaN for an *invalid* beam (dazzle, a scanner error
    code, a zero range): unknown, never free and never ground; runs of them where ground was expected
    are hazards, and a scan whose ROI is mostly unknown stops the chair
    (:class:`classic.perception.conf.CurbConf` ``max_unknown_roi_fraction``).
    """

    t_s: float
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    max_range_m: float

    def __post_init__(self) -> None:
        if self.angles_rad.shape != self.ranges_m.shape:
            raise ValueError("LaserScan angles and ranges differ in shape")


@dataclass(frozen=True)
class Joystick:
    """The user's joystick, each axis in [-1, 1]: ``forward`` (+ ahead), ``turn`` (+ left, CCW)."""

    t_s: float
    forward: float
    turn: float

    @property
    def deflection(self) -> float:
        """Euclidean deflection of the stick, 0 at neutral, ~1 at full."""
        return math.hypot(self.forward, self.turn)

    def is_neutral(self, deadband: float = 0.05) -> bool:
        """True when the stick sits inside the deadband (the user lets go)."""
        return self.deflection <= deadband


@dataclass(frozen=True)
class Frame:
    """Everything a controller sees at one 10 Hz tick. Built by the simulator or the deploy runtime.

    ``gps`` is the latest fix received (it may be older than the tick: see ``gps.t_s``), or ``None``
    when no fix has arrived since the start; ``laser`` likewise.
    """

    t_s: float
    odometry: Odometry
    joystick: Joystick
    gps: GpsFix | None = None
    laser: LaserScan | None = None
    estop: bool = False
    gps_withheld: GpsFix | None = None
    """The latest fix when the chair's safety supervisor withheld it as implausible (a jump from its
    reference, a high HDOP, off the route): never fused; the kidnap watch counts its distance
    (:mod:`classic.localization.kidnap`), so a transport is seen while the supervisor holds the fixes."""


@dataclass(frozen=True)
class Command:
    """What a controller asks of the motors: linear speed (m/s, + forward), yaw rate (rad/s, + left)."""

    v_m_s: float
    omega_rad_s: float
    source: str = ""
    """Which layer decided it (``joystick``, ``navigator``, ``curb``, ``obstacle``, ``stop`` …)."""

    @staticmethod
    def stop(source: str = "stop") -> Command:
        return Command(0.0, 0.0, source)


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position (m) and heading (rad, CCW from the frame's x axis)."""

    x_m: float
    y_m: float
    theta_rad: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad])

    def rotate_to_body(self, vectors) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame components (x forward, y left) of vectors (N, 2) given in this pose's frame."""
        v = np.asarray(vectors, dtype=float).reshape(-1, 2)
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]

    def to_body(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Body-frame coordinates (x forward, y left; m) of points (N, 2) m given in this pose's frame."""
        return self.rotate_to_body(np.asarray(points, dtype=float).reshape(-1, 2) - [self.x_m, self.y_m])


@dataclass(frozen=True)
class Estimate:
    """A localiser's output: the pose and its 3x3 covariance over (x, y, theta)."""

    t_s: float
    pose: Pose2D
    cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Hazard:
    """An obstacle for the reflexes, in the body frame: the point nearest the chair's axis and the
    lateral extent (m). ``kind`` negative = a drop / hole, positive = a pole, a wall."""

    kind: Literal["negative", "positive"]
    x_m: float
    y_m: float
    lateral_min_m: float
    lateral_max_m: float
    edge: bool = False
    drop_side: int = 0
    """For a drop edge: the body-y side its lower level lies on (-1 right, +1 left, 0 unknown: a drop
    across the whole scan, a hole); see :attr:`classic.perception.curbs.Obstacle.drop_side`."""


class HazardSet(Sequence):
    """Hazards as arrays (one row each, in order): what the controller hands the arbiter and its swept
    guard each tick (the remembered points are hundreds), a read-only sequence of :class:`Hazard`
    (indexing, iteration and ``==`` against a tuple of Hazard build them one at a time).

    ``negative`` (N,) bool (kind negative, else positive), ``x_m``, ``y_m``, ``lateral_min_m``,
    ``lateral_max_m`` (N,) m, body frame, ``edge`` (N,) bool, ``drop_side`` (N,) int."""

    __slots__ = ("drop_side", "edge", "lateral_max_m", "lateral_min_m", "negative", "x_m", "y_m")

    def __init__(self, negative, x_m, y_m, lateral_min_m, lateral_max_m, edge, drop_side):
        self.negative = np.asarray(negative, dtype=bool)
        self.x_m, self.y_m = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        self.lateral_min_m = np.asarray(lateral_min_m, dtype=float)
        self.lateral_max_m = np.asarray(lateral_max_m, dtype=float)
        self.edge = np.asarray(edge, dtype=bool)
        self.drop_side = np.asarray(drop_side, dtype=np.int64)

    @classmethod
    def points(cls, negative: bool, x_m, y_m, edge, drop_side) -> HazardSet:
        """Point hazards of one kind (lateral extent: the point), e.g. a memory's."""
        x_m, y_m = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        return cls(np.full(len(x_m), negative), x_m, y_m, y_m, y_m, np.broadcast_to(edge, len(x_m)), drop_side)

    @classmethod
    def of(cls, hazards) -> HazardSet:
        """A HazardSet as is; any other iterable of :class:`Hazard` as one."""
        if isinstance(hazards, HazardSet):
            return hazards
        hz = tuple(hazards)
        cols = [[h.x_m, h.y_m, h.lateral_min_m, h.lateral_max_m] for h in hz]
        a = np.asarray(cols, dtype=float).reshape(len(hz), 4)
        neg = [h.kind == "negative" for h in hz]
        return cls(neg, a[:, 0], a[:, 1], a[:, 2], a[:, 3], [bool(h.edge) for h in hz], [h.drop_side for h in hz])

    @classmethod
    def concat(cls, *parts) -> HazardSet:
        """The parts (HazardSets or iterables of Hazard) one after the other."""
        sets = [cls.of(p) for p in parts]
        if len(sets) == 1:
            return sets[0]
        return cls(*(np.concatenate([getattr(s, f) for s in sets]) for f in cls._FIELDS))

    _FIELDS = ("negative", "x_m", "y_m", "lateral_min_m", "lateral_max_m", "edge", "drop_side")

    def __len__(self) -> int:
        return len(self.x_m)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return tuple(self)[k]
        k = range(len(self))[k]  # IndexError past the end, negative from it
        return Hazard(
            "negative" if self.negative[k] else "positive",
            float(self.x_m[k]),
            float(self.y_m[k]),
            float(self.lateral_min_m[k]),
            float(self.lateral_max_m[k]),
            bool(self.edge[k]),
            int(self.drop_side[k]),
        )

    def __iter__(self):
        kinds = ["negative" if n else "positive" for n in self.negative.tolist()]
        cols = (getattr(self, f).tolist() for f in self._FIELDS[1:])
        return map(Hazard, kinds, *cols)

    def __eq__(self, other) -> bool:
        if isinstance(other, (HazardSet, tuple, list)):
            return tuple(self) == tuple(other)
        return NotImplemented

    __hash__ = None  # mutable arrays inside: not hashable

    def __repr__(self) -> str:
        return f"HazardSet({list(self)!r})"
